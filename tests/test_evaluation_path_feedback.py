"""Position feedback into the reference: returns a displaced object to its path, within bounds."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.path_feedback import path_feedback_input


def _closed_loop(gain: float, cap: float, T: float = 20.0, dt: float = 0.002):
    """An object that follows the nominal reference model exactly under F_r (ideal tracking)."""
    m, mu, r, w = 16.0, 31.4, 0.1, np.pi / 6
    x = np.array([0.0, 0.03])  # 3 cm off the circle at t = 0
    v = np.array([0.0, r * w])
    worst = 0.0
    for k in range(int(T / dt)):
        t = k * dt
        xd = np.array([r * (np.cos(w * t) - 1), r * np.sin(w * t)])
        vd = r * w * np.array([-np.sin(w * t), np.cos(w * t)])
        ad = -r * w * w * np.array([np.cos(w * t), np.sin(w * t)])
        F = np.r_[m * ad + mu * vd, 0.0]
        Fr = path_feedback_input(F, xd - x, vd - v, m, mu, gain, np.full(2, cap))
        lim = np.maximum(np.abs(F[:2]), 0.9 * cap)
        worst = max(worst, float(np.max(np.abs(Fr[:2]) / lim)))
        v = v + dt * (Fr[:2] - mu * v) / m
        x = x + dt * v
    return float(np.linalg.norm(x - xd)), worst


def test_returns_to_path_and_respects_capability() -> None:
    off0, _ = _closed_loop(0.0, 10.0)
    assert off0 == pytest.approx(0.03, rel=0.02)  # velocity tracking keeps the offset
    off, worst = _closed_loop(1.0, 10.0)
    assert off < 1e-3  # K_p = 1/s: e^-20 of 3 cm plus the Euler discretisation
    assert worst <= 1.0 + 1e-12
    # with little capability to spare the correction is bounded and slower, still converging
    off_fast5, _ = _closed_loop(1.0, 10.0, T=5.0)
    off_slow5, worst_slow = _closed_loop(1.0, 0.3, T=5.0)
    assert worst_slow <= 1.0 + 1e-12
    assert 2 * off_fast5 < off_slow5 < 0.03


def test_zero_gain_and_bad_args() -> None:
    F = np.array([1.0, -2.0, 0.1])
    out = path_feedback_input(F, np.ones(2), np.ones(2), 16.0, 30.0, 0.0, np.ones(2))
    np.testing.assert_array_equal(out, F)
    with pytest.raises(InvalidInputError, match="gain"):
        path_feedback_input(F, np.ones(2), np.ones(2), 16.0, 30.0, -1.0, np.ones(2))
    with pytest.raises(InvalidInputError, match="capability"):
        path_feedback_input(F, np.ones(2), np.ones(2), 16.0, 30.0, 1.0, np.ones(3))


def _e4_short():
    import dataclasses

    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario("e4")
    ev = tuple(dataclasses.replace(e, t=e.t / 10) for e in sc.events)  # 3, 5, 7 s
    return dataclasses.replace(sc, events=ev, duration=12.0)


def test_hook_in_the_team_loop_brings_da3c_back_towards_the_path() -> None:
    """E4 with the events at 3, 5, 7 s: DA3C's final offset from the desired path, measured
    0.037 m without and 0.016 m with K_p = 2 1/s (the team is saturated after 7 s, so it cannot
    fully catch up by 12 s); a zero gain leaves every log unchanged."""
    from da3c_opt.evaluation.metrics import controller_metrics
    from da3c_opt.evaluation.path_feedback import PathFeedback
    from da3c_opt.team.loop import TeamHooks, simulate

    sc = _e4_short()
    off = simulate(sc, "aware", aware=True, engine="python")
    zero = simulate(sc, "aware", aware=True, engine="python", hooks=[PathFeedback(0.0)])
    np.testing.assert_array_equal(off.xdot, zero.xdot)
    on = simulate(sc, "aware", aware=True, engine="python", hooks=[PathFeedback(2.0)])
    p_off = controller_metrics(off)["path_error"]["final"]
    p_on = controller_metrics(on)["path_error"]["final"]
    assert p_on <= 0.6 * p_off
    # the generated engine runs one path feedback (tests/test_generated_path_feedback.py), not
    # other hooks
    with pytest.raises(InvalidInputError, match="engine"):
        simulate(sc, "aware", engine="generated", hooks=[PathFeedback(2.0), TeamHooks()])
