"""Per-axis force limit F_kmax of a planar arm (Appendix A) as CasADi SX closed forms.

The symbolic twin of :meth:`da3c_opt.team.arms.PlanarArmTeam._capability` for a 2-D task
(J (2, n), τ_lo = −τmax), with the same numbers:

* the polytope's reach along ±e_j (:func:`da3c_opt.capability.closed_form.max_force_along_batch`
  on the 4 axis directions): the ratio test along +e_x gives, per joint i with J_0i ≠ 0,
  (τmax_i − b_i)/J_0i if J_0i > 0 and (τmax_i + b_i)/|J_0i| if J_0i < 0, and along −e_x the
  other one, so the aspect weight w_0 = min(F_max(+e_x), F_max(−e_x)) is

      w_0 = min_i (τmax_i − |b_i|) / |J_0i|                (i with J_0i ≠ 0)

  identically in floating point (division is monotone, and τmax − b, τmax + b are the two
  candidates of τmax − |b|); w_1 the same with row 1; both floored at 1e-9 (``np.maximum``);
* the largest box of that aspect (:func:`da3c_opt.capability.box._max_box`), slack_i =
  min(τmax_i − b_i, b_i + τmax_i) = τmax_i − |b_i|, a_i = |J_0i| w_0 + |J_1i| w_1:

      t* = min_i slack_i / a_i   (i with a_i > 1e-300 slack_i),   F_kmax = t* w;

* ``"cube"``: the same box with w = (1, 1).

``feasible`` is 1 where the Python path does not raise: every |b_i| <= τmax_i (else its
capability raises :class:`~da3c_opt.errors.InfeasibleError`) and F_kmax finite.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca

from da3c_opt.errors import InvalidInputError

#: the Python path floors the aspect weights at this (``np.maximum(w, 1e-9)``)
WEIGHT_FLOOR = 1e-9
ASPECTS = ("polytope", "cube")


def _min(values: list[Any]) -> Any:
    """min over the list, in index order."""
    out = values[0]
    for v in values[1:]:
        out = ca.fmin(out, v)
    return out


def axis_reach(J: Any, tau_max: list[Any], bias: list[Any], row: int) -> Any:
    """min(F_max along +e_row, along −e_row) [N] of the polytope −τmax <= bias + Jᵀ F <= τmax
    (module docstring; +inf when row ``row`` of J is zero)."""
    n = len(tau_max)
    inf = ca.SX(float("inf"))
    out = []
    for i in range(n):
        g = ca.fabs(J[row, i])
        out.append(ca.if_else(g > 0, (tau_max[i] - ca.fabs(bias[i])) / g, inf))
    return _min(out)


def box_limits(J: Any, tau_max: list[Any], bias: list[Any], aspect: str) -> tuple[list[Any], Any]:
    """(F_kmax (2,) [N], feasible (0/1)) of a planar arm: J (2, n) SX task Jacobian [m/rad],
    tau_max, bias (n,) [N m] lists; ``aspect`` ``"polytope"`` or ``"cube"`` (module docstring).
    """
    if aspect not in ASPECTS:
        raise InvalidInputError("capability_aspect", f"one of {ASPECTS}", aspect)
    n = len(tau_max)
    inf = ca.SX(float("inf"))
    ok = ca.SX(1.0)
    if aspect == "polytope":
        reach = [axis_reach(J, tau_max, bias, r) for r in range(2)]
        ok = ca.logic_and(reach[0] < inf, reach[1] < inf)  # else UnboundedError (J row = 0)
        w = [ca.fmax(r, WEIGHT_FLOOR) for r in reach]
    else:
        w = [ca.SX(1.0), ca.SX(1.0)]
    t = []
    for i in range(n):
        slack = tau_max[i] - ca.fabs(bias[i])
        a = ca.fabs(J[0, i]) * w[0] + ca.fabs(J[1, i]) * w[1]
        t.append(ca.if_else(a > 1e-300 * slack, slack / a, inf))
        ok = ca.logic_and(ok, ca.fabs(bias[i]) <= tau_max[i])
    ts = _min(t)
    ok = ca.logic_and(ok, ts < inf)
    return [ts * w[0], ts * w[1]], ok


@cache
def capability_function(n: int, aspect: str) -> Any:
    """:func:`box_limits` of an n-joint planar arm as a CasADi function (the SX virtual machine,
    no C compiler): ``v -> (F_kmax (2) [N], feasible)``, v = (J (2, n) column-major [m/rad],
    bias (n), τmax (n) [N m]), a 3-vector out."""
    J = ca.SX.sym("J", 2, n)
    bias, tau_max = ca.SX.sym("bias", n), ca.SX.sym("tau_max", n)
    F, ok = box_limits(J, [tau_max[i] for i in range(n)], [bias[i] for i in range(n)], aspect)
    v = ca.vertcat(ca.vec(J), bias, tau_max)
    return ca.Function(f"da3c_arm_capability_{n}_{aspect}", [v], [ca.vertcat(*F, ok)])


__all__ = ["ASPECTS", "WEIGHT_FLOOR", "axis_reach", "box_limits", "capability_function"]
