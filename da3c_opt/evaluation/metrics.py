"""The same metrics for every controller, computed from a team run's logs.

Every controller (DA3C "aware", the ability-agnostic baseline, the optimal-control oracle of
:mod:`da3c_opt.evaluation.oracle`) is scored with the same functions on the same signals, so a
table compares one quantity. The run is read through its attributes only (a
:class:`~da3c_opt.team.logs.TeamRun` or anything with the same fields):

* ``t`` (N,) [s]; ``pose`` (N, 3) [m, m, rad]; ``xdot`` (N, 3) true object velocity;
* ``xdot_des`` (N, 3) desired velocity; ``xdot_team_ref`` (N, 3) the reference the team tracks
  (DA3C: its modified reference; baseline: its own unmodified one);
* ``F_nominal`` (N, K, 2) [N] the command *before* saturation; ``F_applied`` (N, K, 2) [N];
  ``F_max`` (N, K, 2) [N] the per-axis limit at each step; ``active`` (N, K) bool;
* ``messages``, ``bytes``; optional ``tau`` (N, K, n) [N m] and ``tau_max`` (K, n).

All velocity metrics are on the task axes x, y [m/s]; forces in N, wind-up in N·s, path in m.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError

#: relative tolerance of "at the limit" in :func:`saturated_fraction`
AT_LIMIT_RTOL = 1e-9
#: [m/s] oracle deviations below this are "exact tracking": no optimality ratio
ORACLE_FLOOR = 1e-6


def _window(t: FloatArray, t_from: float, t_to: float | None) -> Any:
    sel = t >= t_from - 1e-12
    if t_to is not None:
        sel &= t < t_to - 1e-12
    if not np.any(sel):
        raise InvalidInputError("t_from", f"a window [t_from, t_to) inside the run, got {t_from}")
    return sel


def velocity_stats(xdot: FloatArray, target: FloatArray) -> dict[str, list[float]]:
    """``{"mean_abs": [x, y], "rms": [x, y]}`` [m/s] of xdot − target over the rows (N, ≥2)."""
    e = np.asarray(xdot, dtype=float)[:, :2] - np.asarray(target, dtype=float)[:, :2]
    return {
        "mean_abs": [float(v) for v in np.abs(e).mean(axis=0)],
        "rms": [float(v) for v in np.sqrt(np.mean(e * e, axis=0))],
    }


def _ratio(F: FloatArray, F_max: FloatArray, active: Any) -> FloatArray:
    r = np.abs(F) / np.maximum(F_max, 1e-300)
    return np.where(np.asarray(active, dtype=bool)[:, :, None], r, 0.0)


def force_ratio_max(F: FloatArray, F_max: FloatArray, active: Any) -> float:
    """max |F| / F_max over steps, active robots and axes (F, F_max (N, K, 2), active (N, K))."""
    return float(_ratio(F, F_max, active).max())


def saturated_fraction(F_applied: FloatArray, F_max: FloatArray, active: Any) -> float:
    """Share of the active robot-steps at which at least one axis is at its limit.

    "At the limit": |F_applied| ≥ (1 − 1e-9) F_max. Robots that are off are not counted.
    """
    act = np.asarray(active, dtype=bool)
    if not act.any():
        return 0.0
    at = (np.abs(F_applied) >= (1.0 - AT_LIMIT_RTOL) * F_max).any(axis=2)
    return float(np.count_nonzero(at & act) / np.count_nonzero(act))


def windup(F_nominal: FloatArray, F_max: FloatArray, active: Any, dt: float) -> float:
    """Time integral [N s] of the command beyond the limit, Σ_k Σ_j,axes max(|F_k| − F_max, 0) dt.

    Summed over the active robots and both axes (rectangle rule on the sample grid): how much the
    controllers asked for that no robot could apply.
    """
    excess = np.maximum(np.abs(F_nominal) - F_max, 0.0)
    excess = np.where(np.asarray(active, dtype=bool)[:, :, None], excess, 0.0)
    return float(excess.sum() * dt)


def desired_path(t: FloatArray, xdot_des: FloatArray, pose0: FloatArray) -> FloatArray:
    """(N, 2) [m] desired position: pose0 + trapezoidal integral of the desired velocity."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(xdot_des, dtype=float)[:, :2]
    p = np.zeros((t.size, 2))
    if t.size > 1:
        p[1:] = np.cumsum(0.5 * np.diff(t)[:, None] * (v[1:] + v[:-1]), axis=0)
    return p + np.asarray(pose0, dtype=float)[:2]


def path_error(
    t: FloatArray, pose: FloatArray, xdot_des: FloatArray, sel: Any = None
) -> dict[str, float]:
    """Position offset ‖p − p_des‖ [m] from the desired path: ``{"mean", "max", "final"}``.

    The desired path starts at the run's initial position (``pose[0]``) and integrates the desired
    velocity (:func:`desired_path`); a velocity-tracking controller keeps every transient as a
    permanent offset here. ``sel`` (N,) bool selects the samples summarised (the path itself is
    always integrated from t = 0).
    """
    p_des = desired_path(t, xdot_des, np.asarray(pose)[0])
    d = np.linalg.norm(np.asarray(pose, dtype=float)[:, :2] - p_des, axis=1)
    if sel is not None:
        d = d[np.asarray(sel, dtype=bool)]
    return {"mean": float(d.mean()), "max": float(d.max()), "final": float(d[-1])}


def controller_metrics(run: Any, t_from: float = 0.0, t_to: float | None = None) -> dict[str, Any]:
    """Every metric of one run over the samples t_from <= t < t_to [s] (default: all).

    Returns a JSON-ready dict: ``deviation_from_desired`` and ``error_vs_own_reference``
    (``mean_abs``/``rms`` per axis [m/s]), ``commanded_force_ratio_max`` (pre-saturation command
    over the limit), ``applied_force_ratio_max``, ``saturated_fraction``, ``windup`` [N s],
    ``torque_ratio_max`` (arms only, else ``None``), ``messages``, ``bytes`` (whole run) and
    ``path_error`` (``mean``/``max``/``final`` [m]).
    """
    t = np.asarray(run.t, dtype=float)
    if t.size < 2:
        raise InvalidInputError("run", "a run with at least two samples")
    sel = _window(t, t_from, t_to)
    dt = float(t[1] - t[0])
    act = np.asarray(run.active, dtype=bool)[sel]
    Fm = np.asarray(run.F_max)[sel]
    out: dict[str, Any] = {
        "deviation_from_desired": velocity_stats(run.xdot[sel], run.xdot_des[sel]),
        "error_vs_own_reference": velocity_stats(run.xdot[sel], run.xdot_team_ref[sel]),
        "commanded_force_ratio_max": force_ratio_max(run.F_nominal[sel], Fm, act),
        "applied_force_ratio_max": force_ratio_max(run.F_applied[sel], Fm, act),
        "saturated_fraction": saturated_fraction(run.F_applied[sel], Fm, act),
        "windup": windup(run.F_nominal[sel], Fm, act, dt),
        "torque_ratio_max": None,
        "messages": int(run.messages),
        "bytes": int(run.bytes),
        "path_error": path_error(t, run.pose, run.xdot_des, sel),
    }
    tau = getattr(run, "tau", None)
    tau_max = getattr(run, "tau_max", None)
    if tau is not None and tau_max is not None:
        r = np.abs(np.asarray(tau)[sel]) / np.asarray(tau_max)[None]
        out["torque_ratio_max"] = float(r.max())
    return out


def optimality_ratio(
    metrics: dict[str, Any], oracle: dict[str, Any]
) -> dict[str, list[float | None]]:
    """Controller deviation / oracle deviation per axis, for ``mean_abs`` and ``rms`` [-].

    Both arguments are :func:`controller_metrics` dicts (the oracle's from its own run). A ratio
    of 1 is the physical limit. Where the oracle's deviation is below :data:`ORACLE_FLOOR` (the
    limits never bind, so the oracle tracks exactly up to the solver's tolerance) the ratio is
    ``None`` (JSON ``null``): compare the absolute deviations there.
    """
    out: dict[str, list[float | None]] = {}
    for key in ("mean_abs", "rms"):
        c = metrics["deviation_from_desired"][key]
        o = oracle["deviation_from_desired"][key]
        out[key] = [
            None if oi < ORACLE_FLOOR else float(ci) / float(oi)
            for ci, oi in zip(c, o, strict=True)
        ]
    return out
