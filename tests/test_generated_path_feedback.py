"""Path feedback (position feedback into the reference input) on the generated team engine,
against the Python engine running the :class:`PathFeedback` hook.

Ground truth: the Python loop with the hook, on the same scenario, bus and seed; every log of
the run compared at 1e-9 (abs + rel). Each case also checks that the feedback changed the run
and, through a recording subclass of the hook (which stays a Python hook), that both branches of
the velocity saturation and the capability bound were exercised. Runs use the interpreted chunk
function (the same expression graph as the C, no compile).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_generated_bus import assert_same_run
from test_generated_bus import scenario as bus_scenario

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.path_feedback import PathFeedback, path_feedback_input
from da3c_opt.team import loop
from da3c_opt.team.generated_path_feedback import split_hooks
from da3c_opt.team.loop import TeamHooks, simulate
from da3c_opt.team.scenario import BusSpec, load_scenario

#: K_p [1/s], v_max [m/s], ρ: the velocity bound binds on part of the steps (E2–E4, 1 s), the
#: capability bound too on E3's arms
STIFF = (20.0, 0.002, 0.9)
#: ... and E2's capability bound at ρ = 0.05 (at 0.9 it does not bind there)
TIGHT = (20.0, 0.002, 0.05)


class Probe(PathFeedback):
    """The hook, recording per step whether |K_p e| > v_max and whether the bound clipped F_r
    (recomputed here without the clip). A subclass: the engine leaves it to the Python loop."""

    def __init__(self, gain: float, v_max: float = 0.05, rho: float = 0.9) -> None:
        super().__init__(gain, v_max, rho)
        self.big: list[bool] = []
        self.clipped: list[bool] = []

    def reference_input(self, k, t, F_ref, setup):
        out = super().reference_input(k, t, F_ref, setup)
        nom = setup.scenario.nominal_object
        w = self.gain * (setup.ref.pos_des[k, :2] - setup.plant.pose[:2])
        n = float(np.linalg.norm(w))
        big = n > self.v_max
        dw = np.zeros(2) if big else self.gain * (setup.ref.xdot_des[k, :2] - setup.plant.xdot[:2])
        w = w * self.v_max / n if big else w
        raw = F_ref[:2] + nom.mass * dw + nom.mu_l * w
        self.big.append(big)
        self.clipped.append(bool(np.any(np.abs(raw - out[:2]) > 1e-12)))
        return out


def _check(sc, gain_vmax, clip=True, **kw):
    """Generated (interpreted) against Python with the hook; the hook's effect and branches."""
    py = simulate(sc, "v", engine="python", hooks=[PathFeedback(*gain_vmax)], **kw)
    gen = simulate(sc, "v", engine="casadi", hooks=[PathFeedback(*gain_vmax)], **kw)
    assert gen.engine == "casadi"
    assert_same_run(gen, py)
    off = simulate(sc, "v", engine="python", **kw)
    assert np.abs(off.F_nominal - py.F_nominal).max() > 1e-3  # the feedback changed the run
    probe = Probe(*gain_vmax)
    rec = simulate(sc, "v", engine="python", hooks=[probe], **kw)
    np.testing.assert_array_equal(rec.F_nominal, py.F_nominal)
    assert 0 < sum(probe.big) < len(probe.big)  # both sides of the velocity bound
    assert any(probe.clipped) == clip  # the capability bound clipped F_r
    return py, gen


def _sc(name, duration):
    return dataclasses.replace(load_scenario(name), duration=duration)


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e2_path_feedback_matches_python(aware):
    _check(_sc("e2", 1.0), TIGHT, aware=aware)


def test_e4_events_with_path_feedback_match_python():
    sc = dataclasses.replace(load_scenario("e4"), duration=1.0)
    events = (
        dataclasses.replace(sc.events[0], t=0.3),
        *(dataclasses.replace(e, t=0.6) for e in sc.events[1:]),
    )
    _check(dataclasses.replace(sc, events=events), STIFF, clip=False)


def test_e2_path_feedback_on_a_lossy_delayed_bus_matches_python():
    """The bus tests' E2 (limits scaled to 0.3 at 0.1 s, C off at 0.6 s): the team talks."""
    sc = dataclasses.replace(bus_scenario(), duration=0.8)
    py, _ = _check(sc, TIGHT, bus=BusSpec(drop=0.3, delay=0.02, seed=3))
    assert py.messages > 100


@pytest.mark.parametrize("optimise", [False, True], ids=["without", "with"])
def test_e3_arms_with_path_feedback_match_python(optimise):
    """E3's arms, the capability C from their initial limits; the preset's K_p = 0.5 and a stiff
    feedback that binds both bounds."""
    sc = _sc("e3", 0.3)
    py, gen = _check(sc, STIFF, optimise=optimise)
    for f in ("q", "tau"):
        a, b = getattr(gen, f), getattr(py, f)
        assert a is not None and np.all(np.abs(a - b) <= 1e-9 * (1.0 + np.abs(b))), f
    if optimise:  # the tuned preset's K_p = 0.5 (no bound binds in 0.3 s)
        hooks = [PathFeedback(0.5)]
        py = simulate(sc, "v", engine="python", hooks=hooks, optimise=True)
        assert_same_run(simulate(sc, "v", engine="casadi", hooks=hooks, optimise=True), py)


def test_auto_runs_path_feedback_on_the_generated_engine(monkeypatch):
    calls = []
    real = loop.run_generated

    def interpreted(setup, compiled, chunk, progress, path_feedback=None):
        calls.append(path_feedback)
        return real(setup, False, chunk, progress, path_feedback=path_feedback)

    monkeypatch.setattr(loop, "run_generated", interpreted)
    pf = PathFeedback(*STIFF)
    sc = _sc("e2", 0.3)
    a = simulate(sc, "v", engine="auto", hooks=[pf])
    assert a.engine == "generated" and a.engine_reason is None and calls == [pf]
    assert_same_run(a, simulate(sc, "v", engine="python", hooks=[pf]))
    # any other hook (or two feedbacks, which compose) keeps the run on the Python loop
    for hooks in ([pf, TeamHooks()], [pf, PathFeedback(1.0)], [Probe(1.0)]):
        r = simulate(sc, "v", engine="auto", hooks=hooks)
        assert r.engine == "python" and "hooks" in r.engine_reason
        with pytest.raises(InvalidInputError) as exc:
            simulate(sc, "v", engine="generated", hooks=hooks)
        assert exc.value.argument == "engine"
    assert len(calls) == 1


def test_split_hooks():
    pf, other = PathFeedback(0.5), TeamHooks()
    assert split_hooks([pf]) == (pf, [])
    assert split_hooks([other, pf]) == (pf, [other])
    assert split_hooks([PathFeedback(0.0)]) == (None, [])  # K_p = 0 is the identity
    two = [pf, PathFeedback(1.0)]
    assert split_hooks(two) == (None, two)
    # K_p = 0 really is the identity of the reference input
    F = np.array([3.0, -4.0, 0.1])
    args = (np.array([0.2, 0.1]), np.array([0.3, 0.0]), 16.0, 31.4)
    np.testing.assert_array_equal(path_feedback_input(F, *args, 0.0, np.array([3.0, 3.0])), F)


@pytest.mark.parametrize("bad", [{"v_max": -1.0}, {"rho": 0.0}, {"rho": 1.5}, {"gain": -0.1}])
def test_bad_bounds_raise_where_they_enter(bad):
    with pytest.raises(InvalidInputError) as exc:
        PathFeedback(**{"gain": 0.5, **bad})
    assert exc.value.argument == "gain"
