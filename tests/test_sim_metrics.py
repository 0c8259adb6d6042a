"""Metrics on synthetic signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.team.metrics import max_force_ratio, mean_abs, moving_mean, recovery_times, rms


def test_moving_mean_matches_naive() -> None:
    x = np.random.default_rng(0).normal(size=200)
    w = 7
    naive = np.array([x[max(0, i - w + 1) : i + 1].mean() for i in range(x.size)])
    np.testing.assert_allclose(moving_mean(x, w), naive, atol=1e-12)
    with pytest.raises(InvalidInputError):
        moving_mean(x, 0)


def test_mean_abs_rms_ratio() -> None:
    a = np.array([[1.0, -2.0], [3.0, 0.0]])
    np.testing.assert_allclose(mean_abs(a, np.zeros_like(a)), [2.0, 1.0])
    np.testing.assert_allclose(mean_abs(a, np.zeros_like(a), [False, True]), [3.0, 0.0])
    assert rms(np.array([3.0, 4.0, 0.0, 0.0])) == pytest.approx(2.5)
    F = np.array([[[0.5, -1.0], [2.0, 0.0]]])
    Fm = np.ones((1, 2, 2))
    assert max_force_ratio(F, Fm, np.array([[True, False]])) == pytest.approx(1.0)
    assert max_force_ratio(F, Fm, np.array([[True, True]])) == pytest.approx(2.0)


def test_recovery_time_of_exponential_transient() -> None:
    dt = 0.01
    t = np.arange(0, 40, dt)
    base = 0.001
    e = np.full_like(t, base)
    on = t >= 20.0
    e[on] = base + 0.05 * np.exp(-(t[on] - 20.0) / 1.0)  # decays with τ = 1 s
    (rec,) = recovery_times(t, e, [20.0], window_s=dt)
    assert rec.pre_level == pytest.approx(base)
    assert rec.peak == pytest.approx(base + 0.05)
    assert np.isinf(rec.recovery_time)  # decays towards the level but never reaches it
    # with a small offset below the level it returns: exp(-s) * 0.05 <= 1e-4 -> s = ln 500
    e2 = e.copy()
    e2[on] = base - 1e-4 + 0.05 * np.exp(-(t[on] - 20.0))
    (rec2,) = recovery_times(t, e2, [20.0], window_s=dt)
    assert rec2.recovery_time == pytest.approx(np.log(0.05 / 1e-4), abs=2 * dt)
    (rec3,) = recovery_times(t, np.full_like(t, base), [20.0])
    assert rec3.recovery_time == 0.0


def test_recovery_against_a_clean_pre_event_window() -> None:
    """A previous event's transient inflates the whole-region level; the clean window does not."""
    dt = 0.01
    t = np.arange(0, 40, dt)
    e = np.full_like(t, 0.001)
    first = (t >= 10.0) & (t < 15.0)
    e[first] = 0.02  # the first event's transient, over before the second event at 20 s
    second = t >= 20.0
    e[second] = 0.001 + 0.004 * np.exp(-(t[second] - 20.0))
    whole = recovery_times(t, e, [10.0, 20.0], window_s=dt)[1]
    clean = recovery_times(t, e, [10.0, 20.0], window_s=dt, pre_window_s=5.0)[1]
    assert whole.pre_level == pytest.approx(0.001 + 0.019 * 0.5)  # half the region at 0.02
    assert clean.pre_level == pytest.approx(0.001)
    assert whole.recovery_time == 0.0  # the transient never exceeds the inflated level
    assert np.isinf(clean.recovery_time)  # decays towards the clean level, never below it
