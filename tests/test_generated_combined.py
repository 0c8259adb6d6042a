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
from test_generated_bus import assert_same_run
from test_generated_bus import scenario as bus_scenario

from da3c_opt.team import generated as fast_team
from da3c_opt.team.generated import run_generated
from da3c_opt.team.loop import run, simulate
from da3c_opt.team.scenario import BusSpec, load_scenario
from da3c_opt.team.setup import build_setup

#: a box that binds within the run (as tests/test_generated_laws.py)
BOUNDS = (("bounds", (("K_x", 0.001), ("K_r", 0.334), ("W_phi", 0.0005), ("K_f", 1.0))),)


def scenario(law: str):
    """The bus tests' E2 (every limit scaled to 0.3 at 0.1 s, C off at 0.6 s) with ``law``."""
    sc = bus_scenario()
    ctrl = dataclasses.replace(sc.controller, adaptation=law, adaptation_params=BOUNDS)
    return dataclasses.replace(sc, controller=ctrl)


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
