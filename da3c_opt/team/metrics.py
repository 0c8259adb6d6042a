"""Metrics of a team run: tracking errors, deviations, force ratios, phase statistics, recovery.

All errors are velocity errors [m/s] on the task axes (x, y) of the planar object.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError


def mean_abs(a: FloatArray, b: FloatArray, mask: Any = None) -> FloatArray:
    """Per-axis mean of |a − b| over the samples (rows) selected by ``mask``; (N, d) → (d,)."""
    diff = np.abs(np.asarray(a) - np.asarray(b))
    if mask is not None:
        diff = diff[np.asarray(mask, dtype=bool)]
    if diff.shape[0] == 0:
        raise InvalidInputError("mask", "at least one selected sample")
    return diff.mean(axis=0)


def max_force_ratio(F_applied: FloatArray, F_max: FloatArray, active: FloatArray) -> float:
    """Largest |F_applied_j| / F_max_j over time, robots and axes (only robots that are on).

    Args:
        F_applied: (N, K, 2) [N]; F_max: (N, K, 2) [N] the limit in force at each step;
        active: (N, K) bool.
    """
    ratio = np.abs(F_applied) / F_max
    ratio = np.where(np.asarray(active, dtype=bool)[:, :, None], ratio, 0.0)
    return float(ratio.max())


def rms(x: FloatArray, axis: int = 0) -> FloatArray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def moving_mean(x: FloatArray, window: int) -> FloatArray:
    """Trailing moving mean over ``window`` samples (shorter at the start); (N,) → (N,)."""
    if window < 1:
        raise InvalidInputError("window", "a positive number of samples", window)
    c = np.cumsum(np.concatenate([[0.0], np.asarray(x, dtype=float)]))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


@dataclass(frozen=True)
class Recovery:
    """Recovery of the tracking error after one event.

    Attributes:
        t_event: [s] event time.
        pre_level: [m/s] the error level before the event: mean of ‖e‖ over the region before
            it (from the previous event, or the start, to the event).
        peak: [m/s] largest 1-s moving mean of ‖e‖ between the event and the end of its region.
        t_peak: [s] when that peak occurs.
        recovery_time: [s] from the event to the first time after the peak at which the 1-s
            moving mean of ‖e‖ is back at or below ``pre_level`` (0 when it never exceeds it;
            ``inf`` when it does not return before the end of the region).
    """

    t_event: float
    pre_level: float
    peak: float
    t_peak: float
    recovery_time: float


def recovery_times(
    t: FloatArray,
    err_norm: FloatArray,  # (N,) ‖e‖ [m/s]
    events: Sequence[float],
    window_s: float = 1.0,
    pre_window_s: float | None = None,
) -> list[Recovery]:
    """Recovery of the tracking error after each event time (see :class:`Recovery`).

    The region of event i runs from it to the next event (or the end of the run); the region
    before it from the previous event (or the start). ``pre_window_s`` [s]: the pre-event level
    is taken over the last ``pre_window_s`` before the event only (a clean window, after the
    previous event's transient), not over the whole region before it.
    """
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    em = moving_mean(err_norm, max(1, int(round(window_s / dt))))
    out = []
    ev = sorted({float(e) for e in events})
    for i, te in enumerate(ev):
        start = ev[i - 1] if i > 0 else float(t[0])
        end = ev[i + 1] if i + 1 < len(ev) else float(t[-1]) + dt
        if pre_window_s is not None:
            start = max(start, te - pre_window_s)
        pre = (t >= start) & (t < te)
        post = (t >= te) & (t < end)
        if not np.any(pre) or not np.any(post):
            raise InvalidInputError("events", f"event times inside the run, got {te}", te)
        level = float(np.mean(np.asarray(err_norm)[pre]))
        tp, ep = t[post], em[post]
        ip = int(np.argmax(ep))
        if ep[ip] <= level:
            rt = 0.0
        else:
            back = np.flatnonzero(ep[ip:] <= level)
            rt = float(tp[ip + back[0]] - te) if back.size else float("inf")
        out.append(
            Recovery(
                t_event=te,
                pre_level=level,
                peak=float(ep[ip]),
                t_peak=float(tp[ip]),
                recovery_time=rt,
            )
        )
    return out


def run_summary(run: object, t_from: float = 0.0) -> dict[str, object]:
    """The per-variant numbers of ``da3c sim e2|e3 --json`` for a team run.

    ``mean_abs_error`` (x, y) [m/s] against the reference the team tracks (mean of the active
    robots' copies of the modified reference; for the agnostic baseline its own, unmodified
    reference), ``mean_abs_deviation`` (x, y) against the desired reference, ``max_force_ratio``
    (largest |F_applied| / F_max over time, robots, axes), ``messages`` and ``bytes`` on the bus.
    Samples with t >= ``t_from`` [s] are used.
    """
    from da3c_opt.team.logs import TeamRun

    assert isinstance(run, TeamRun)
    sel = run.t >= t_from - 1e-12
    err = mean_abs(run.xdot[:, :2], run.xdot_team_ref[:, :2], sel)
    dev = mean_abs(run.xdot[:, :2], run.xdot_des[:, :2], sel)
    return {
        "mean_abs_error": [float(v) for v in err],
        "mean_abs_deviation": [float(v) for v in dev],
        "max_force_ratio": max_force_ratio(run.F_applied, run.F_max, run.active),
        "messages": int(run.messages),
        "bytes": int(run.bytes),
    }
