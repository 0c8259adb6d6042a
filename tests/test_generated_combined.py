"""The generated team engine with several features at once, against the Python engine: the
robust law's leak window opened by late messages on a delayed (and lossy) bus, with box and
polytope saturation and both integrations.

Ground truth: the Python path of ``simulate`` on the same scenario, bus and seed. Each case also
checks that the late messages changed the run (the robust law differs from its projection alone,
which it equals on a zero-delay bus), so the comparison exercises the window. Runs use the
interpreted chunk function (the same expression graph as the C, no compile).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from da3c_opt.team import generated as fast_team
from da3c_opt.team.generated import run_generated
from da3c_opt.team.loop import run, simulate
from da3c_opt.team.scenario import BusSpec, EventSpec, load_scenario
from da3c_opt.team.setup import build_setup

FIELDS = ("pose", "xdot", "xdot_ref", "F_nominal", "F_bar", "F_applied", "deficiency", "F_max")
#: a box that binds within the run (as tests/test_generated_laws.py)
BOUNDS = (("bounds", (("K_x", 0.001), ("K_r", 0.334), ("W_phi", 0.0005), ("K_f", 1.0))),)


def scenario(law: str):
    sc = load_scenario("e2")
    events = tuple(
        EventSpec(t=0.1, kind="force_scale", value=0.3, robot=r) for r in ("A", "B", "C")
    ) + (EventSpec(t=0.5, kind="robot_off", robot="C"),)
    ctrl = dataclasses.replace(sc.controller, adaptation=law, adaptation_params=BOUNDS)
    return dataclasses.replace(sc, events=events, duration=0.7, controller=ctrl)


def assert_same_run(a, b, rtol=1e-9):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        err = np.abs(x - y)
        assert np.all(err <= rtol * (1.0 + np.abs(y))), f"{f}: max |diff| {err.max():.3e}"
    np.testing.assert_array_equal(a.sent, b.sent)
    assert a.messages == b.messages and a.bytes == b.bytes


CASES = {
    "delay20ms": (BusSpec(delay=0.02), "box"),
    "drop0.5_delay50ms": (BusSpec(drop=0.5, delay=0.05, seed=7), "box"),
    "delay20ms_polytope": (BusSpec(delay=0.02), "polytope"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_robust_window_on_a_delayed_bus_matches_python(case):
    bus, saturation = CASES[case]
    sc = scenario("robust")
    assert fast_team.applicable(sc, True, saturation, bus) is None
    py = simulate(sc, "v", saturation=saturation, bus=bus, engine="python")
    gen = simulate(sc, "v", saturation=saturation, bus=bus, engine="casadi")
    assert_same_run(gen, py)
    # the late messages opened the leak window: the run differs from the projection alone
    proj = simulate(scenario("projection"), "v", saturation=saturation, bus=bus, engine="python")
    assert np.abs(proj.F_nominal - py.F_nominal).max() > 1e-6


def _explicit(sc, bus):
    """The scenario's setup on ``bus`` with every controller integrating explicitly."""
    s = build_setup(sc, "v", bus=bus)
    for c in s.controllers:
        c.config = dataclasses.replace(c.config, integration="explicit")
    return s


def test_explicit_robust_window_on_a_delayed_bus_matches_python():
    """Explicit Euler reads the window after this step's messages (AdaptiveController.advance):
    the engine must know their ages before the update."""
    bus = BusSpec(delay=0.02)
    sc = scenario("robust")
    py = run(_explicit(sc, bus))
    gen = run_generated(_explicit(sc, bus), compiled=False, chunk=25)
    assert_same_run(gen, py)
    proj = run(_explicit(scenario("projection"), bus))
    assert np.abs(proj.F_nominal - py.F_nominal).max() > 1e-6


@pytest.mark.parametrize("optimise", [False, True], ids=["without", "with"])
def test_arms_with_robust_law_on_a_lossy_delayed_bus_match_python(optimise):
    """E3's arms (limits from the configuration, with or without the null-space term) with the
    robust law on a delayed, lossy bus: every log, the arm torques included."""
    e3 = load_scenario("e3")
    ctrl = dataclasses.replace(e3.controller, adaptation="robust", adaptation_params=BOUNDS)
    sc = dataclasses.replace(e3, controller=ctrl, duration=0.4)
    bus = BusSpec(drop=0.3, delay=0.02, seed=5)
    assert fast_team.applicable(sc, True, None, bus) is None
    py = simulate(sc, "v", bus=bus, optimise=optimise, engine="python")
    gen = simulate(sc, "v", bus=bus, optimise=optimise, engine="casadi")
    assert_same_run(gen, py)
    assert py.messages > 0
    for f in ("q", "tau"):
        a, b = getattr(gen, f), getattr(py, f)
        assert a is not None and np.all(np.abs(a - b) <= 1e-9 * (1.0 + np.abs(b))), f
