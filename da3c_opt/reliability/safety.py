"""The safety check of a perturbed run: every applied force inside its set, every joint torque
within its limits, every logged state and gain finite (:func:`check_safety`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from da3c_opt.reliability.perturbed import (
    PerturbedRun,
)
from da3c_opt.team.logs import TeamRun

#: relative tolerance of the limit checks (floating-point rounding of the projections)
REL_TOL = 1e-9
#: absolute tolerance of the limit checks [N] / [N m]
ABS_TOL = 1e-12


# --------------------------------------------------------------------------- safety check
@dataclass(frozen=True)
class SafetyReport:
    """The safety property on one run (module docstring, item 1).

    Attributes:
        saturation: ``"box"`` or ``"polytope"``.
        max_force_ratio: largest |F_applied_j| / F_max_j (box) or (A F_applied)_i / b_i
            (polytope) over steps, robots that are on, axes / rows; <= 1 inside.
        max_box_ratio: largest |F_applied_j| / F_max_j (whatever the mode; in the polytope mode
            it may exceed 1, the box is then not the limit).
        max_torque_ratio: arms (and virtual arms of fixed polygons): largest
            |bias + Jᵀ F_applied| / τmax; ``None`` for box-limited robots without a polygon.
        finite: every logged state, force, reference and gain is finite.
        violations: number of (step, robot) samples outside the limits (force or torque).
        mean_abs_error: (x, y) mean |ẋ_o − ẋ_o*| over the run [m/s] (team reference).
        max_error: largest ‖ẋ_o − ẋ_o*‖ (x, y) over the run [m/s].
        messages: deficiency messages published.
    """

    saturation: str
    max_force_ratio: float
    max_box_ratio: float
    max_torque_ratio: float | None
    finite: bool
    violations: int
    mean_abs_error: tuple[float, float]
    max_error: float
    messages: int

    @property
    def ok(self) -> bool:
        """No violation and every state finite."""
        return self.finite and self.violations == 0


def _finite(run: TeamRun) -> bool:
    arrays = [run.pose, run.xdot, run.xdot_ref, run.F_nominal, run.F_bar, run.F_applied]
    arrays += [run.deficiency, run.F_max]
    if run.tau is not None and run.q is not None:
        arrays += [run.tau, run.q]
    return all(bool(np.isfinite(a).all()) for a in arrays)


def check_safety(pr: PerturbedRun) -> SafetyReport:
    """Check the safety property on a run (see :class:`SafetyReport`)."""
    run = pr.run
    act = np.asarray(run.active, dtype=bool)
    finite = _finite(run) and pr.gains_finite and bool(np.isfinite(pr.poly_ratio).all())
    with np.errstate(invalid="ignore", divide="ignore"):
        box = np.where(act[:, :, None], np.abs(run.F_applied) / run.F_max, 0.0)
    box_step = box.max(axis=2)  # (N, K)
    force_step = box_step if pr.saturation == "box" else np.where(act, pr.poly_ratio, 0.0)
    bad = force_step > 1.0 + REL_TOL
    torque = None
    if run.tau is not None and run.tau_max is not None:
        tr = np.abs(run.tau) / run.tau_max[None, :, :]  # (N, K, n)
        tr_step = tr.max(axis=2)
        bad |= tr_step > 1.0 + REL_TOL
        torque = float(tr_step.max())
    elif pr.virtual_tau_ratio is not None:
        vt = np.where(act, pr.virtual_tau_ratio, 0.0)
        bad |= vt > 1.0 + REL_TOL
        torque = float(vt.max())
    e = run.xdot[:, :2] - run.xdot_team_ref[:, :2]
    if finite:
        mean_e = np.abs(e).mean(axis=0)
        max_e = float(np.linalg.norm(e, axis=1).max())
    else:  # never NaN in a result: an infinite error marks the broken run
        mean_e = np.array([math.inf, math.inf])
        max_e = math.inf
    return SafetyReport(
        saturation=pr.saturation,
        max_force_ratio=float(np.nan_to_num(force_step, nan=math.inf).max()),
        max_box_ratio=float(np.nan_to_num(box_step, nan=math.inf).max()),
        max_torque_ratio=torque,
        finite=finite,
        violations=int(np.count_nonzero(bad | ~np.isfinite(force_step))),
        mean_abs_error=(float(mean_e[0]), float(mean_e[1])),
        max_error=max_e,
        messages=int(run.messages),
    )
