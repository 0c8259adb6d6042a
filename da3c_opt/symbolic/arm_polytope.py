"""Polytope saturation of a planar arm in the generated team step: the arm's force polygon of the
step, built as the Python path builds it, fed to :func:`~da3c_opt.symbolic.polytope_step.
saturate_polygon` (the one expression of the polygon saturation).

The Python path (:func:`da3c_opt.team.loop.run`, :meth:`~da3c_opt.control.AdaptiveController.
_saturate`) gives robot k at every step the torque polytope of its arm's sample
(:func:`da3c_opt.team.force_sets.torque_force_set`, ``eqn:dynamics_constraint``), with the arm's
J (2, n), bias (n,) [N m] of the step, τmax (n,) [N m] and the force-limit scale s:

    A = [Jᵀ; −Jᵀ]  (2n, 2),    b = [s (τmax − bias); s (τmax + bias)]  (2n,) [N],

no normalisation; the controller drops the rows with |A_i0| + |A_i1| = 0 (a joint whose Jᵀ row
is zero), takes δ = fraction · F_lim (F_lim the arm's per-axis limit of the step, the box
capability of :mod:`.arm_capability` times s), b_δ = b − |A| δ (``saturation.erode_polytope``;
raising when some b_δ,i <= 0), b_safe = b − min(SAFETY_MARGIN max b, b / 2)
(``saturation._safe``) and projects with the tolerances of ``saturation._project_polygon``.

Here the polygon has its fixed maximum of 2n rows, and the rows the Python path drops are masked
where they could change a number: in max b (b_safe), in max |b_safe| and max |b_δ| (the
tolerances) and in the erosion test. Everywhere else a zero row is inert, as in the projection
of :mod:`.polytope_step`: its residual −b_i <= 0 never marks it violated, 0 <= b_i + tol holds,
its Gram determinants are 0 (never a vertex candidate) and its candidates come in the Python
path's order among the kept rows. The erosion test (b_δ,i > 0 on the kept rows, robot on, DA3C)
is and-ed into the arm's ``ok`` output: where it fails the engine raises the controller's error
(:meth:`da3c_opt.team.generated_arms.ArmLogs.raise_error`).

The numbers equal the Python path's to rounding: J and the bias are the symbolic kinematics and
RNEA (:mod:`.arm_step`), and |A| δ is summed as |a_i0| δ_0 + |a_i1| δ_1 (NumPy's matrix-vector
product may fuse them); the logs agree to 1e-9.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from da3c_opt.control.saturation import FEAS_TOL, SAFETY_MARGIN
from da3c_opt.symbolic.arm_step import arm_param_slices
from da3c_opt.symbolic.polytope_step import saturate_polygon

Vec = list[Any]


def _max(values: list[Any]) -> Any:
    out = values[0]
    for v in values[1:]:
        out = ca.fmax(out, v)
    return out


def arm_polygon(arm: dict[str, Any], tau_max: Any, scale: Any) -> tuple[list[Vec], Vec, Vec]:
    """(rows (2n) of A, b (2n,) [N], keep (2n,) 0/1) of the arm's torque polytope (module
    docstring): ``arm`` an arm's terms of :func:`~da3c_opt.symbolic.arm_step.arm_terms` (J,
    bias), tau_max (n,) [N m], scale the force-limit scale."""
    J, bias = arm["J"], arm["bias"]
    n = J.shape[1]
    rows = [[J[0, i], J[1, i]] for i in range(n)]
    rows += [[-J[0, i], -J[1, i]] for i in range(n)]
    b = [scale * (tau_max[i] - bias[i]) for i in range(n)]
    b += [scale * (tau_max[i] + bias[i]) for i in range(n)]
    keep = [ca.fabs(a[0]) + ca.fabs(a[1]) > 0.0 for a in rows]
    return rows, b, keep


def saturate_arm_polytope(
    layout: Any, k: int, arm: dict[str, Any], p: Any, Fk: Vec, mu: Any, on: Any
) -> tuple[Vec, Vec]:
    """(F̄, applied) of robot k against its arm's polygon of the step (module docstring), from
    its arm's terms ``arm``, the parameters p, its nominal force Fk (2,) [N], µ and its on flag;
    with DA3C the erosion test is and-ed into ``arm["ok"]``."""
    aps = arm_param_slices(layout, k)
    tau = p[aps["tau_max"]]
    bar, app, ok = arm_saturation(
        arm,
        [tau[i] for i in range(tau.shape[0])],
        p[aps["scale"]][0],
        p[aps["delta_fraction"]][0] if layout.aware else None,
        mu,
        Fk,
    )
    arm["ok"] = ca.logic_and(arm["ok"], ca.logic_or(on == 0.0, ok))
    return bar, app


def arm_saturation(
    arm: dict[str, Any], tau_max: Vec, scale: Any, fraction: Any, mu: Any, Fk: Vec
) -> tuple[Vec, Vec, Any]:
    """(F̄ (2,), applied (2,) [N], eroded) of a robot against its arm's polygon (module
    docstring): ``arm`` with the step's J (2, n), bias (n,) [N m] and (DA3C) F_lim (2,) [N];
    tau_max (n,) [N m]; the force-limit scale; the δ fraction (``None``: the agnostic
    clipping); µ; the nominal force Fk (2,) [N]. ``eroded``: 1 where every kept b_δ,i > 0."""
    rows, b, keep = arm_polygon(arm, tau_max, scale)
    ninf = ca.SX(-float("inf"))
    b_max = _max([ca.if_else(kp, bi, ninf) for kp, bi in zip(keep, b, strict=True)])
    margin = SAFETY_MARGIN * b_max
    b_safe = [bi - ca.fmin(margin, 0.5 * bi) for bi in b]
    a_max = _max([ca.fmax(ca.fabs(a[0]), ca.fabs(a[1])) for a in rows])
    tols: list[Any] = [_tol_b(b_safe, keep), None, 1e-12 * a_max]
    if fraction is None:
        bar, app = saturate_polygon(rows, b_safe, None, tols, mu, Fk)
        return bar, app, ca.SX(1.0)
    delta = [fraction * arm["F_lim"][j] for j in range(2)]
    b_delta = [
        bi - (ca.fabs(a[0]) * delta[0] + ca.fabs(a[1]) * delta[1])
        for a, bi in zip(rows, b, strict=True)
    ]
    tols[1] = _tol_b(b_delta, keep)
    eroded = [ca.logic_or(ca.logic_not(kp), bd > 0.0) for kp, bd in zip(keep, b_delta, strict=True)]
    ok = eroded[0]
    for e in eroded[1:]:
        ok = ca.logic_and(ok, e)
    bar, app = saturate_polygon(rows, b_safe, b_delta, tols, mu, Fk)
    return bar, app, ok


def _tol_b(b: Vec, keep: Vec) -> Any:
    """FEAS_TOL (1 + max |b_i|) over the kept rows (``saturation._project_polygon``)."""
    return FEAS_TOL * (
        1.0 + _max([ca.if_else(kp, ca.fabs(bi), 0.0) for kp, bi in zip(keep, b, strict=True)])
    )


__all__ = ["arm_polygon", "arm_saturation", "saturate_arm_polytope"]
