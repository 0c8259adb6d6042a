"""The arms of E3 on the generated team engine against the Python engine.

Ground truth: the Python path of ``simulate`` (arms.py's PlanarArmTeam with pinocchio's RNEA,
the capability functions and the null-space tracking law, the adaptive controllers, the bus,
the plant) on the same scenario. Every log array, the arms' q and τ included, must agree to 1e-9
(abs + rel), with and without the null-space optimisation, DA3C and the agnostic baseline, both
capability aspects, events, chunks cut off the null-space period; the errors must be the same.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_fast_team import assert_same_run as assert_same_team_run

from da3c_opt.errors import InfeasibleError
from da3c_opt.team.controllers import with_adaptation
from da3c_opt.team.generated import applicable, simulate_generated
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import EventSpec, load_scenario


@pytest.fixture(scope="module")
def e3():
    return load_scenario("e3")


def assert_same_run(a, b, tol=1e-9):
    """Every log of two runs, the arms' q and τ included, equal to ``tol`` (abs + rel)."""
    assert_same_team_run(a, b, tol)
    for f in ("q", "tau"):
        x, y = getattr(a, f), getattr(b, f)
        assert x is not None and x.shape == y.shape, f
        err = float(np.max(np.abs(x - y)))
        assert err <= tol * max(1.0, float(np.max(np.abs(y)))), f"{f}: max |diff| {err:.3e}"
    np.testing.assert_array_equal(a.tau_max, b.tau_max)


def test_e3_is_generated(e3):
    assert applicable(e3) is None
    no_damping = dataclasses.replace(e3, arms=dataclasses.replace(e3.arms, damping=0.0))
    assert "damping" in str(applicable(no_damping))


@pytest.mark.parametrize("optimise", [False, True], ids=["without", "with"])
def test_e3_generated_equals_python(e3, optimise):
    """The chunks equal the Python engine over 1 s (the ramp of the null-space term, 50 of its
    evaluations): compiled with the optimisation (the library test_e3.py uses too),
    interpreted without."""
    py = simulate(e3, "v", optimise=optimise, duration=1.0, engine="python")
    if optimise:
        gen = simulate(e3, "v", optimise=True, duration=1.0, engine="generated")
    else:
        gen = simulate(e3, "v", duration=1.0, engine="casadi")
    assert_same_run(gen, py)
    assert py.messages > 100  # the arms' limits saturate the controllers: the bus is exercised
    assert np.abs(py.deficiency).max() > 0.05
    # the limits follow the arms' configuration and motion
    assert np.ptp(py.F_max[:, 0, 0]) > 0.01
    # the configuration changes with the optimisation (it acts in the null space)
    other = simulate(e3, "v", optimise=not optimise, duration=1.0, engine="casadi")
    assert np.abs(other.q - py.q).max() > 1e-3


def _with_events(sc):
    events = (
        EventSpec(t=0.1013, kind="mass", value=30.0),
        EventSpec(t=0.25, kind="force_scale", value=0.5, robot="B"),
        EventSpec(t=0.331, kind="robot_off", robot="C"),
    )
    return dataclasses.replace(sc, events=events)


@pytest.mark.parametrize("case", ["agnostic", "cube", "robust", "events", "events_opt"])
def test_e3_variants_interpreted_equal_python(e3, case):
    """The agnostic baseline, the cube aspect, the robust adaptation law, and events (chunks cut
    at steps that are not multiples of the null-space period) on the interpreted chunk
    function."""
    sc, aware, optimise = e3, True, False
    if case == "agnostic":
        aware = False
    elif case == "cube":
        sc = dataclasses.replace(e3, arms=dataclasses.replace(e3.arms, capability_aspect="cube"))
    elif case == "robust":  # the tuned preset's adaptation law (team.generated_adaptation)
        sc = with_adaptation(e3, "robust", None)
    else:
        sc = _with_events(e3)
        optimise = case == "events_opt"
    py = simulate(sc, "v", aware=aware, optimise=optimise, duration=0.5, engine="python")
    cas = simulate(sc, "v", aware=aware, optimise=optimise, duration=0.5, engine="casadi")
    assert_same_run(cas, py)
    if case.startswith("events"):
        assert not py.active[-1, 2] and py.active[0, 2]
        i = int(np.searchsorted(py.t, 0.25 - 1e-12))  # B's limit halves at the event
        np.testing.assert_allclose(py.F_max[i, 1] / py.F_max[i - 1, 1], 0.5, rtol=0.01)


def test_short_chunks_off_the_period(e3):
    """Chunks of 7 steps with the null-space period 10: the refresh follows the step count."""
    py = simulate(e3, "v", optimise=True, duration=0.3, engine="python")
    cas = simulate_generated(
        e3, "v", True, None, None, 0.3, engine="casadi", chunk=7, optimise=True
    )
    assert_same_run(cas, py)


def test_infeasible_arm_raises_as_python(e3):
    """A circle too fast for the arms: both engines raise the same error at the same step."""
    sc = dataclasses.replace(e3, reference=dataclasses.replace(e3.reference, rate=5.0, radius=0.2))
    with pytest.raises(InfeasibleError) as py:
        simulate(sc, "v", duration=0.2, engine="python")
    with pytest.raises(InfeasibleError) as cas:
        simulate(sc, "v", duration=0.2, engine="casadi")
    assert str(cas.value) == str(py.value)
    assert "arms at t = 0.002 s" in str(py.value)
