"""Symbolic (CasADi SX) inverse dynamics built from the robot's URDF: the recursive Newton–Euler
algorithm (RNEA).

``pin`` wheels have no ``pinocchio.casadi``, so, as :mod:`da3c_opt.symbolic.kinematics` does for
the forward kinematics, this module reads the chain from pinocchio's model of the same URDF
(:attr:`RobotModel.urdf_text`: joint placements, 1-DoF joint axes, body inertias, gravity) and
writes pinocchio's RNEA in CasADi SX, in each body's own frame (spatial vectors as pairs of
3-vectors: linear, angular):

    forward, i = 1..N (parent λ(i), ⁱX_λ the motion transform of the placement
    ᵖM_i = jointPlacement_i · exp(axis_i q_i), S_i the joint's motion subspace):
        v_i = ⁱX_λ v_λ + S_i q̇_i
        a_i = ⁱX_λ a_λ + S_i q̈_i + v_i × S_i q̇_i            a_0 = −g (gravity as an acceleration)
        f_i = I_i a_i + v_i ×* I_i v_i
    backward, i = N..1:
        τ_i = S_iᵀ f_i,    f_λ += ᵖM_i · f_i

so τ = H(q) q̈ + C(q, q̇) q̇ + G(q) (``eqn:dynamics_constraint``: the dynamics bias of the force
polytope; :meth:`RobotModel.bias_torque` is the numeric twin). Tests check it against
``pinocchio.rnea`` to 1e-10 on random states.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.kinematics import _joint_axis, _rot


def _cross(a: Any, b: Any) -> Any:
    """a × b for (3, 1) SX/DM columns."""
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def _act_inv(R: Any, p: Any, lin: Any, ang: Any) -> tuple[Any, Any]:
    """Motion (lin, ang) of the parent frame expressed in the child frame placed at (R, p) in the
    parent (pinocchio ``SE3.actInv`` on a motion): ω' = Rᵀ ω, v' = Rᵀ (v − p × ω)."""
    return R.T @ (lin - _cross(p, ang)), R.T @ ang


def _act_force(R: Any, p: Any, f: Any, n: Any) -> tuple[Any, Any]:
    """Force (f, n) of the child frame placed at (R, p) expressed in the parent (``SE3.act``):
    f' = R f, n' = R n + p × R f."""
    Rf = R @ f
    return Rf, R @ n + _cross(p, Rf)


def _inertia_times(m: float, c: Any, Ic: Any, lin: Any, ang: Any) -> tuple[Any, Any]:
    """Spatial inertia (mass m [kg], centre of mass c (3,) [m], rotational inertia Ic (3, 3)
    [kg m²] about c, in the body frame) times the motion (lin, ang): the momentum
    h = m (v + ω × c) and the angular momentum about the frame origin Ic ω + c × h."""
    h = m * (lin + _cross(ang, c))
    return h, Ic @ ang + _cross(c, h)


def rnea_expression(urdf_text: str, q: Any, dq: Any, ddq: Any) -> Any:
    """τ = H(q) q̈ + C(q, q̇) q̇ + G(q) (n, 1) as an SX expression of q, q̇, q̈ (each (n, 1) SX)
    for the chain of ``urdf_text`` (revolute and prismatic 1-DoF joints; module docstring).

    Raises:
        InvalidInputError: the URDF does not load, has unsupported joints or q, q̇, q̈ do not
            have n entries.
    """
    try:
        model = pin.buildModelFromXML(urdf_text)
    except Exception as exc:  # pinocchio raises bare RuntimeError / ValueError
        raise InvalidInputError("urdf", f"a URDF that pinocchio can load ({exc})") from None
    n = int(model.nv)
    for name, arg in (("q", q), ("dq", dq), ("ddq", ddq)):
        if arg.shape != (n, 1):
            raise InvalidInputError(name, f"an ({n}, 1) expression", arg.shape)
    zero = ca.DM.zeros(3, 1)
    g = np.asarray(model.gravity.linear, dtype=float).reshape(3, 1)
    place: list[tuple[Any, Any]] = [(None, None)]
    S: list[tuple[Any, Any]] = [(zero, zero)]
    v: list[tuple[Any, Any]] = [(zero, zero)]
    a: list[tuple[Any, Any]] = [(ca.DM(-g), zero)]  # a_0 = −gravity (pinocchio's convention)
    f: list[list[Any]] = [[zero, zero]]
    for i in range(1, model.njoints):
        kind, axis = _joint_axis(model.joints[i])
        iq = int(model.joints[i].idx_q)
        par = int(model.parents[i])
        pl = model.jointPlacements[i]
        R = ca.DM(np.asarray(pl.rotation))
        p = ca.DM(np.asarray(pl.translation).reshape(3, 1))
        ax = ca.DM(axis.reshape(3, 1))
        if kind == "R":  # ᵖM_i = placement · rotation about the axis by q_i
            R = R @ _rot(axis, ca.cos(q[iq]), ca.sin(q[iq]))
            Si = (zero, ax)
        else:  # ... · translation along the axis by q_i
            p = p + R @ (ax * q[iq])
            Si = (ax, zero)
        place.append((R, p))
        S.append(Si)
        vl, va = _act_inv(R, p, *v[par])
        vl, va = vl + Si[0] * dq[iq], va + Si[1] * dq[iq]
        al, aa = _act_inv(R, p, *a[par])
        # v_i × S_i q̇_i (motion cross product: (ω × u + v × w, ω × w) for u, w of S_i q̇_i)
        cl = _cross(va, Si[0] * dq[iq]) + _cross(vl, Si[1] * dq[iq])
        cw = _cross(va, Si[1] * dq[iq])
        al, aa = al + Si[0] * ddq[iq] + cl, aa + Si[1] * ddq[iq] + cw
        v.append((vl, va))
        a.append((al, aa))
        inert = model.inertias[i]
        m = float(inert.mass)
        c = ca.DM(np.asarray(inert.lever).reshape(3, 1))
        Ic = ca.DM(np.asarray(inert.inertia))
        fl, fa = _inertia_times(m, c, Ic, al, aa)
        hl, ha = _inertia_times(m, c, Ic, vl, va)
        # v ×* h = (ω × h_lin, ω × h_ang + v × h_lin)
        f.append([fl + _cross(va, hl), fa + _cross(va, ha) + _cross(vl, hl)])
    tau: list[Any] = [None] * n
    for i in range(model.njoints - 1, 0, -1):
        iq = int(model.joints[i].idx_q)
        Si = S[i]
        fl, fa = f[i]
        tau[iq] = ca.dot(Si[0], fl) + ca.dot(Si[1], fa)
        par = int(model.parents[i])
        if par > 0:
            pl_, pa_ = _act_force(*place[i], fl, fa)
            f[par][0] = f[par][0] + pl_
            f[par][1] = f[par][1] + pa_
    return ca.vertcat(*tau)


def bias_function(robot: Any, name: str = "da3c_rnea") -> Any:
    """CasADi function ``(q, dq, ddq) (n each) -> tau (n)`` of ``robot`` (a :class:`RobotModel`):
    the bias H q̈ + C q̇ + G [N m] (:func:`rnea_expression`)."""
    n = int(robot.n)
    q, dq, ddq = (ca.SX.sym(s, n) for s in ("q", "dq", "ddq"))
    tau = rnea_expression(robot.urdf_text, q, dq, ddq)
    return ca.Function(name, [q, dq, ddq], [ca.densify(tau)], ["q", "dq", "ddq"], ["tau"])


__all__ = ["bias_function", "rnea_expression"]
