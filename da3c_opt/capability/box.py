"""Largest axis-aligned box inside the force polytope: the per-axis limit F_kmax (Appendix A).

The controller's µ-modification saturates each task axis separately, so it needs a vector
F_kmax such that every force with |F_j| <= F_kmax_j is feasible. For a box {|F_j| <= t w_j} the
worst torque of joint i is b_i ± t Σ_j |J_ji| w_j, hence the exact largest scale

    t* = min_i  min(tau_hi_i − b_i, b_i − tau_lo_i) / Σ_j |J_ji| w_j,    F_kmax = t* w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_vector
from da3c_opt.errors import UnboundedError
from da3c_opt.geometry.polytopes import check_bias_feasible, check_jacobian, torque_bounds


@dataclass(frozen=True)
class BoxResult:
    """Largest box of given aspect inside the force polytope.

    Attributes:
        half_widths: (m,) F_kmax [N] per task axis.
        scale: t* (half_widths = t* · weights).
        limiting_joint: the joint whose limit is reached at a box corner.
    """

    half_widths: FloatArray
    scale: float
    limiting_joint: int


def max_box(
    J: Any, tau_max: Any, bias: Any = None, tau_min: Any = None, *, weights: Any = None
) -> BoxResult:
    """Largest centred box {|F_j| <= t w_j} inside {tau_lo <= Jᵀ F + bias <= tau_hi}.

    Args:
        J: (m, n) task Jacobian.
        tau_max: (n,) [N·m] (an (n, 1) column is accepted); bias: (n,) [N·m];
        tau_min: (n,) [N·m] (default −tau_max).
        weights: (m,) positive box aspect (default all ones: a cube).

    Raises:
        InvalidInputError: bad shapes, non-finite or out-of-range values, non-positive limits.
        InfeasibleError: the bias already exceeds the limits.
        UnboundedError: every torque is independent of F (J = 0).
    """
    Jm = check_jacobian(J)
    m, n = Jm.shape
    lo, hi, b = torque_bounds(n, tau_max, bias, tau_min)
    w = np.ones(m) if weights is None else as_positive_vector(weights, "weights", m)
    return _max_box(Jm, lo, hi, b, w)


def _max_box(
    J: FloatArray, lo: FloatArray, hi: FloatArray, bias: FloatArray, weights: FloatArray
) -> BoxResult:
    """The kernel of :func:`max_box` (Appendix A, F_kmax) on validated inputs: the public
    function validates and calls it; internal callers that built the inputs themselves (the E5
    loop: constant limits, its own Jacobian and RNEA bias) call it directly. Raises the same
    feasibility errors.

    Args:
        J: (m, n) finite float64 task Jacobian, 1 <= m <= 6.
        lo, hi: (n,) torque limits [N·m], lo < hi (e.g. ``-tau_max``, ``tau_max``).
        bias: (n,) finite dynamics bias H q̈ + C q̇ + G [N·m].
        weights: (m,) strictly positive box aspect.

    Raises:
        InfeasibleError: the bias already exceeds the limits.
        UnboundedError: every torque is independent of F (J = 0).
    """
    a = np.abs(J).T @ weights  # (n,)
    slack = np.minimum(hi - bias, bias - lo)
    if slack.min() < 0.0:  # bias > hi or bias < lo somewhere (the sign of hi − b is exact)
        check_bias_feasible(lo, hi, bias)  # raises, naming the joints
    # relative, for any scale of J: joint i limits the box unless slack_i / a_i would exceed
    # 1e300 (a_i = 0 included), so the division never overflows
    t = np.full(a.shape, np.inf)
    np.divide(slack, a, out=t, where=a > 1e-300 * slack)
    i = int(np.argmin(t))
    if not math.isfinite(t[i]):
        raise UnboundedError(
            "J", "J = 0: no joint torque depends on the force, the box is unbounded"
        )
    return BoxResult(half_widths=t[i] * weights, scale=float(t[i]), limiting_joint=i)
