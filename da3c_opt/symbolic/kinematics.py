"""Symbolic (CasADi SX) kinematics built from the robot's URDF.

``pin`` wheels have no ``pinocchio.casadi``, so this module is a small chain builder: it parses
the robot's URDF text with pinocchio (the same file, :attr:`RobotModel.urdf_text`), walks the
joint placements (``model.jointPlacements``), the joint axes (``RX/RY/RZ``, ``PX/PY/PZ``,
revolute/prismatic unaligned) and the end-effector frame placement, and composes the forward
kinematics in CasADi SX:

    oM_i = oM_parent(i) · jointPlacement_i · exp(axis_i q_i),   oM_ee = oM_parent(ee) · placement_ee

The world-aligned Jacobian (same convention as :meth:`RobotModel.jacobian`, rows vx vy vz wx wy wz
of the frame origin) is

    linear rows  = ∂p_ee/∂q                         (CasADi AD, ``ca.jacobian``)
    angular rows = column j: oR_j · axis_j if joint j supports the frame and is revolute, else 0.

Tests check position, rotation and Jacobian against pinocchio to 1e-12.

:func:`build_force_manipulability_function` builds, on top of this, the CasADi function of M^f and
its force-manipulability Jacobian (see :mod:`da3c_opt.manipulability.jacobian`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from da3c_opt.errors import InvalidInputError, UnknownNameError

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}


@dataclass(frozen=True)
class SymbolicChain:
    """Forward kinematics of one end-effector frame as CasADi SX expressions.

    Attributes:
        q: (n, 1) SX joint symbols [rad] / [m].
        position: (3, 1) SX end-effector position [m] (world frame).
        rotation: (3, 3) SX end-effector rotation (world frame).
        jacobian: (6, n) SX world-aligned Jacobian (vx, vy, vz, wx, wy, wz).
        n: number of joints.
        ee_frame: end-effector frame name.
    """

    q: Any
    position: Any
    rotation: Any
    jacobian: Any
    n: int
    ee_frame: str


def _rot(axis: np.ndarray, c: Any, s: Any) -> Any:
    """SX rotation matrix about unit ``axis`` by the angle with cosine c and sine s (Rodrigues)."""
    x, y, z = (float(a) for a in axis)
    if (x, y, z) == (1.0, 0.0, 0.0):
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if (x, y, z) == (0.0, 1.0, 0.0):
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    if (x, y, z) == (0.0, 0.0, 1.0):
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    K = ca.DM([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    uu = ca.DM(np.outer(axis, axis))
    return c * ca.DM.eye(3) + (1 - c) * uu + s * K


def _joint_axis(joint: Any) -> tuple[str, np.ndarray]:
    """('R' or 'P', unit axis (3,)) of a 1-DoF pinocchio joint model."""
    nm = joint.shortname()
    if nm in _REVOLUTE:
        return "R", np.eye(3)[_REVOLUTE[nm]]
    if nm in _PRISMATIC:
        return "P", np.eye(3)[_PRISMATIC[nm]]
    if nm in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(joint.extract().axis, dtype=float).reshape(3)
        return ("R" if "Revolute" in nm else "P"), axis / np.linalg.norm(axis)
    raise InvalidInputError(
        "urdf", f"only revolute/prismatic joints for symbolic kinematics, got {nm}", nm
    )


def build_chain(urdf_text: str, ee_frame: str) -> SymbolicChain:
    """Symbolic forward kinematics and world-aligned Jacobian of ``ee_frame`` from URDF text.

    Args:
        urdf_text: the robot's URDF (e.g. :attr:`RobotModel.urdf_text`).
        ee_frame: name of the end-effector frame (a link or joint of the URDF).

    Raises:
        InvalidInputError: the URDF does not load or has unsupported joints.
        UnknownNameError: ``ee_frame`` is not a frame of the URDF.
    """
    try:
        model = pin.buildModelFromXML(urdf_text)
    except Exception as exc:  # pinocchio raises bare RuntimeError / ValueError
        raise InvalidInputError("urdf", f"a URDF that pinocchio can load ({exc})") from None
    if not model.existFrame(ee_frame):
        raise UnknownNameError("ee_frame", ee_frame, [f.name for f in model.frames])
    n = int(model.nv)
    q = ca.SX.sym("q", n)
    R_of: list[Any] = [ca.SX.eye(3)]  # world pose of joint frames (index 0: universe)
    p_of: list[Any] = [ca.SX.zeros(3)]
    kinds: list[tuple[str, np.ndarray]] = [("", np.zeros(3))]
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind, axis = _joint_axis(joint)
        iq = int(joint.idx_q)
        par = int(model.parents[i])
        pl = model.jointPlacements[i]
        R_pl = ca.DM(np.asarray(pl.rotation))
        p_pl = ca.DM(np.asarray(pl.translation).reshape(3, 1))
        R_base = R_of[par] @ R_pl
        p_base = p_of[par] + R_of[par] @ p_pl
        if kind == "R":
            R_i = R_base @ _rot(axis, ca.cos(q[iq]), ca.sin(q[iq]))
            p_i = p_base
        else:
            R_i = R_base
            p_i = p_base + R_base @ (ca.DM(axis.reshape(3, 1)) * q[iq])
        R_of.append(R_i)
        p_of.append(p_i)
        kinds.append((kind, axis))
    frame = model.frames[model.getFrameId(ee_frame)]
    pj = int(frame.parentJoint)
    fp = frame.placement
    R_ee = R_of[pj] @ ca.DM(np.asarray(fp.rotation))
    p_ee = p_of[pj] + R_of[pj] @ ca.DM(np.asarray(fp.translation).reshape(3, 1))
    support = set()
    j = pj
    while j > 0:
        support.add(j)
        j = int(model.parents[j])
    ang_cols = []
    for i in range(1, model.njoints):
        kind, axis = kinds[i]
        if i in support and kind == "R":
            ang_cols.append(R_of[i] @ ca.DM(axis.reshape(3, 1)))
        else:
            ang_cols.append(ca.SX.zeros(3, 1))
    # joints are ordered by idx_q == i - 1 for 1-DoF joints
    J_ang = ca.horzcat(*ang_cols)
    J_lin = ca.jacobian(p_ee, q)
    J = ca.vertcat(J_lin, J_ang)
    return SymbolicChain(q=q, position=p_ee, rotation=R_ee, jacobian=J, n=n, ee_frame=ee_frame)


def kinematics_function(robot: Any, name: str = "da3c_fk") -> Any:
    """CasADi function ``q (n) -> (position (3), rotation (3,3), jacobian (6,n))`` of ``robot``
    (a :class:`RobotModel`), built from its URDF text and end-effector frame."""
    chain = build_chain(robot.urdf_text, robot.ee_frame)
    return ca.Function(
        name,
        [chain.q],
        [ca.densify(chain.position), ca.densify(chain.rotation), ca.densify(chain.jacobian)],
        ["q"],
        ["position", "rotation", "jacobian"],
    )


def _mandel_sx(M: Any, m: int) -> Any:
    from da3c_opt.geometry.spd import mandel_indices

    s2 = float(np.sqrt(2.0))
    return ca.vertcat(*[M[i, j] if i == j else s2 * M[i, j] for i, j in mandel_indices(m)])


def build_force_manipulability_function(
    robot: Any, rows: Sequence[int], name: str = "da3c_fmj"
) -> Any:
    """CasADi SX function of the WFME and its force-manipulability Jacobian.

    ``(q (n), tau_max (n), damping (1)) -> (J (m,n), A (m,m), M (m,m), Jm (k,n))`` with
    J the task rows ``rows`` of the world-aligned Jacobian, A = J W² Jᵀ + λ² I, W = diag(1/τmax),
    M = A⁻¹ (paper ``M^f_k``) and Jm[:, j] = mandel(−M (∂A/∂q_j) M) (the ``\\mathcal{J}^f_{M_k}``
    equation), ∂J/∂q_j by CasADi AD of the symbolic chain.

    The symbolic inverse is the adjugate formula for m <= 3 (cheap and exact in SX) and a
    symbolic solve ``ca.solve(A, I)`` for larger m.
    """
    rows = tuple(int(r) for r in rows)
    chain = build_chain(robot.urdf_text, robot.ee_frame)
    n, m = chain.n, len(rows)
    q = chain.q
    tau = ca.SX.sym("tau_max", n)
    lam = ca.SX.sym("damping")
    J = chain.jacobian[list(rows), :]
    W2 = 1.0 / (tau * tau)  # diag of W²
    JW2 = J @ ca.diag(W2)
    A = JW2 @ J.T + lam * lam * ca.SX.eye(m)
    A = 0.5 * (A + A.T)
    if m <= 3:
        M = ca.inv(A)
    else:
        M = ca.solve(A, ca.SX.eye(m))
    M = 0.5 * (M + M.T)
    dJ = ca.jacobian(ca.vec(J), q)  # (m*n, n), column-major vec
    cols = []
    for j in range(n):
        dJj = ca.reshape(dJ[:, j], m, n)
        dA = dJj @ JW2.T
        dA = dA + dA.T
        cols.append(_mandel_sx(-(M @ dA @ M), m))
    Jm = ca.horzcat(*cols)
    return ca.Function(
        name,
        [q, tau, lam],
        [ca.densify(J), ca.densify(A), ca.densify(M), ca.densify(Jm)],
        ["q", "tau_max", "damping"],
        ["J", "A", "M", "Jm"],
    )


__all__ = [
    "SymbolicChain",
    "build_chain",
    "build_force_manipulability_function",
    "kinematics_function",
]
