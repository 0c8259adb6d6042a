"""`RobotModel`: one robot's kinematics, dynamics and limits, read from its URDF by pinocchio.

The URDF is the single source of truth: pinocchio reads it for numbers here, the symbolic
(CasADi) kinematics are built from the same file, and PyBullet loads the same file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from da3c_opt._validate import FloatArray, as_positive_vector, as_vector
from da3c_opt.errors import InvalidInputError, UnknownNameError

#: Task-space row names of the 6xn world-aligned Jacobian.
ROW_NAMES = ("x", "y", "z", "rx", "ry", "rz")


class UnknownFrameError(UnknownNameError):
    """An end-effector frame the URDF does not have; the message names the closest frames
    (``known`` still holds all of them)."""

    def __init__(self, value: str, known: list[str]) -> None:
        import difflib

        close = difflib.get_close_matches(value, known, n=5, cutoff=0.3)
        InvalidInputError.__init__(
            self,
            "ee_frame",
            f"a frame of the URDF, got {value!r}; closest: {close} ({len(known)} frames, see "
            "RobotModel.frame_names)",
            value,
        )
        self.known = list(known)


def _frame_id(model: pin.Model, name: str) -> int:
    if not model.existFrame(name):
        raise UnknownFrameError(name, [f.name for f in model.frames])
    return int(model.getFrameId(name))


@dataclass(frozen=True)
class ConfigMap:
    """Map from one coordinate per joint (n,) to pinocchio's configuration (nq,).

    Revolute joints without limits ("continuous") are parameterised by pinocchio as (cos θ, sin θ);
    the API takes θ [rad]. Their velocity coordinate is θ̇, so Jacobians and dynamics in terms of
    (θ, θ̇) need no change.

    Attributes:
        nq: pinocchio configuration size; direct_q, direct_v: index pairs of the 1:1 joints;
        cont_q, cont_v: configuration index of cos θ (sin θ follows) and velocity index of θ.
    """

    nq: int
    direct_q: Any
    direct_v: Any
    cont_q: Any
    cont_v: Any

    def __call__(self, q: FloatArray) -> FloatArray:
        out = np.empty(self.nq)
        out[self.direct_q] = q[self.direct_v]
        out[self.cont_q] = np.cos(q[self.cont_v])
        out[self.cont_q + 1] = np.sin(q[self.cont_v])
        return out


def config_map(model: Any) -> ConfigMap | None:
    """The :class:`ConfigMap` of a pinocchio model (``None`` when nq == nv: the identity).

    Raises:
        InvalidInputError: a joint with another parameterisation (free-flyer, planar, spherical
            joints): model such a base as a chain of prismatic and revolute joints instead.
    """
    if model.nq == model.nv:
        return None
    dq: list[int] = []
    dv: list[int] = []
    cq: list[int] = []
    cv: list[int] = []
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        if j.nq == j.nv:
            dq += range(j.idx_q, j.idx_q + j.nq)
            dv += range(j.idx_v, j.idx_v + j.nv)
        elif j.nq == 2 and j.nv == 1:
            cq.append(j.idx_q)
            cv.append(j.idx_v)
        else:
            raise InvalidInputError(
                "urdf",
                f"revolute, continuous or prismatic joints; joint {model.names[jid]!r} is "
                f"{j.shortname()} (nq {j.nq}, nv {j.nv}): model a mobile or floating base as a "
                "chain of prismatic and revolute joints",
            )
    ix = (np.array(v, dtype=np.intp) for v in (dq, dv, cq, cv))
    return ConfigMap(int(model.nq), *ix)


#: axes a chosen mobile/floating base can have: prismatic x, y, z and revolute roll, pitch, yaw
BASE_AXES = {
    "x": "JointModelPX",
    "y": "JointModelPY",
    "z": "JointModelPZ",
    "roll": "JointModelRX",
    "pitch": "JointModelRY",
    "yaw": "JointModelRZ",
}


def _build_model(text: str, base: Sequence[str] | None) -> tuple[Any, tuple[str, ...]]:
    """pinocchio model of the URDF text, with the chosen base joints (in this order) at its
    root: e.g. ("x", "y", "yaw") for a planar mobile base."""
    axes: tuple[str, ...] = ()
    root = None
    if base is not None:
        axes = tuple(str(a) for a in base)
        if not axes or len(set(axes)) != len(axes) or any(a not in BASE_AXES for a in axes):
            raise InvalidInputError("base", f"distinct axes among {list(BASE_AXES)}", base)
        root = pin.JointModelComposite()
        for a in axes:
            root.addJoint(getattr(pin, BASE_AXES[a])())
    try:
        model = pin.buildModelFromXML(text) if root is None else pin.buildModelFromXML(text, root)
    except Exception as exc:  # pinocchio raises bare RuntimeError / ValueError
        raise InvalidInputError("urdf", f"a URDF that pinocchio can load ({exc})") from None
    return model, axes


@dataclass
class RobotModel:
    """A fixed-base (or holonomic-base) serial robot, evaluated by pinocchio.

    All quantities are SI: joint positions [rad] or [m] (prismatic), torques [N·m] or [N].

    Attributes:
        name: robot name.
        urdf_path: path of the URDF the model was read from (``None`` when built from text).
        urdf_text: the URDF text itself (the single source of truth).
        model: the pinocchio model.
        ee_frame: name of the end-effector frame.
        tau_max: (n,) joint torque limits [N·m] (symmetric, |tau_i| <= tau_max_i).
        q_lower, q_upper: (n,) joint position limits [rad] / [m].
        v_max: (n,) joint velocity limits [rad/s] / [m/s].
        task_rows: default task-space rows of the 6xn Jacobian (x, y for planar arms,
            x, y, z otherwise); the same default everywhere a task space is implied.
        q_home: (n,) a sensible default configuration.
        base: the chosen base joints at the root (``()`` for a fixed base).
    """

    name: str
    urdf_text: str
    model: Any
    ee_frame: str
    tau_max: FloatArray
    q_lower: FloatArray
    q_upper: FloatArray
    v_max: FloatArray
    task_rows: tuple[int, ...]
    q_home: FloatArray
    urdf_path: Path | None = None
    base_position: FloatArray = field(default_factory=lambda: np.zeros(3))
    _data: Any = field(default=None, repr=False)
    _fid: int = field(default=-1, repr=False)
    _cmap: ConfigMap | None = field(default=None, repr=False)
    base: tuple[str, ...] = ()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        ee_frame: str,
        tau_max: Sequence[float] | FloatArray | None = None,
        *,
        name: str | None = None,
        task_rows: Sequence[int] = (0, 1, 2),
        q_home: Sequence[float] | FloatArray | None = None,
        v_max: Sequence[float] | FloatArray | None = None,
        base: Sequence[str] | None = None,
    ) -> RobotModel:
        """Read a robot from a URDF file.

        Args:
            path: URDF file.
            ee_frame: end-effector frame (a link or joint name of the URDF).
            tau_max: (n,) torque limits [N·m]; default: the URDF's ``effort`` limits.
            name: robot name (default: the file stem).
            task_rows: default task-space rows of the 6xn Jacobian.
            q_home: (n,) default configuration (default: middle of the joint range, or 0).
            v_max: (n,) velocity limits (default: the URDF's ``velocity`` limits).
            base: a mobile or floating base as chosen joints at the root, in order, among
                :data:`BASE_AXES` (e.g. ``("x", "y", "yaw")``); their coordinates come first in
                q, and ``tau_max`` must then be given (n values, base first) [N] / [N·m].
        """
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError("path", f"an existing URDF file, got {str(p)!r}", str(p))
        text = p.read_text()
        robot = cls.from_urdf_text(
            text,
            ee_frame,
            tau_max,
            name=name or p.stem,
            task_rows=task_rows,
            q_home=q_home,
            v_max=v_max,
            base=base,
        )
        robot.urdf_path = p.resolve()
        return robot

    @classmethod
    def from_urdf_text(
        cls,
        text: str,
        ee_frame: str,
        tau_max: Sequence[float] | FloatArray | None = None,
        *,
        name: str = "robot",
        task_rows: Sequence[int] = (0, 1, 2),
        q_home: Sequence[float] | FloatArray | None = None,
        v_max: Sequence[float] | FloatArray | None = None,
        base: Sequence[str] | None = None,
    ) -> RobotModel:
        """Like :meth:`from_urdf` but from URDF text."""
        model, axes = _build_model(text, base)
        cmap = config_map(model)
        n = int(model.nv)
        fid = _frame_id(model, ee_frame)
        if tau_max is None and axes:
            raise InvalidInputError(
                "tau_max", f"{n} limits: the URDF has none for the base joints {list(axes)}"
            )
        if tau_max is None:
            tau = np.asarray(model.effortLimit, dtype=float).copy()
            tau = as_positive_vector(tau, "tau_max (URDF effort limits)", n)
        else:
            tau = as_positive_vector(tau_max, "tau_max", n)
        lo = np.asarray(model.lowerPositionLimit, dtype=float).copy()
        hi = np.asarray(model.upperPositionLimit, dtype=float).copy()
        lo[lo <= -1e300], hi[hi >= 1e300] = -np.inf, np.inf  # pinocchio's "no limit"
        if cmap is not None:  # continuous joints: no position limits
            lo_n, hi_n = np.full(n, -np.inf), np.full(n, np.inf)
            lo_n[cmap.direct_v], hi_n[cmap.direct_v] = lo[cmap.direct_q], hi[cmap.direct_q]
            lo, hi = lo_n, hi_n
        if v_max is None:
            vm = np.asarray(model.velocityLimit, dtype=float).copy()
            vm[~(vm > 0) | (vm >= 1e300)] = np.inf
        else:
            vm = as_positive_vector(v_max, "v_max", n)
        try:
            rows = tuple(int(r) for r in task_rows)
        except (TypeError, ValueError):
            raise InvalidInputError("task_rows", "integer row indices in 0..5", task_rows) from None
        if not rows or len(set(rows)) != len(rows) or any(r < 0 or r > 5 for r in rows):
            raise InvalidInputError("task_rows", "distinct row indices in 0..5", task_rows)
        if q_home is None:
            finite = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3)
            qh = np.where(
                finite, 0.5 * (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)), 0.0
            )
        else:
            qh = as_vector(q_home, "q_home", n)
        return cls(
            name=name,
            urdf_text=text,
            model=model,
            ee_frame=ee_frame,
            tau_max=tau,
            q_lower=lo,
            q_upper=hi,
            v_max=vm,
            task_rows=rows,
            q_home=qh,
            _data=model.createData(),
            _fid=fid,
            _cmap=cmap,
            base=axes,
        )

    def with_tau_max(self, tau_max: Sequence[float] | FloatArray) -> RobotModel:
        """A copy of this robot with other torque limits [N·m]."""
        tau = as_positive_vector(tau_max, "tau_max", self.n)
        return RobotModel(
            name=self.name,
            urdf_text=self.urdf_text,
            model=self.model,
            ee_frame=self.ee_frame,
            tau_max=tau,
            q_lower=self.q_lower,
            q_upper=self.q_upper,
            v_max=self.v_max,
            task_rows=self.task_rows,
            q_home=self.q_home,
            urdf_path=self.urdf_path,
            base_position=self.base_position,
            _data=self.model.createData(),
            _fid=self._fid,
            _cmap=self._cmap,
            base=self.base,
        )

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""
        return int(self.model.nv)

    @property
    def m(self) -> int:
        """Dimension of the default task space (``len(task_rows)``)."""
        return len(self.task_rows)

    @property
    def joint_names(self) -> list[str]:
        """Names of the n actuated joints, in order."""
        names = [str(nm) for nm in list(self.model.names)[1:]]
        return [f"base_{a}" for a in self.base] + names[1:] if self.base else names

    # ------------------------------------------------------------------ validation
    def _q(self, q: Any, name: str = "q") -> FloatArray:
        return as_vector(q, name, self.n)

    def _cfg(self, q: Any) -> FloatArray:
        """Validated q (n,) as pinocchio's configuration (cos, sin for continuous joints)."""
        qv = as_vector(q, "q", self.n)
        return qv if self._cmap is None else self._cmap(qv)

    def pinocchio_configuration(self, q: Any) -> FloatArray:
        """pinocchio's configuration vector (nq,) for joint coordinates q (n,) [rad] / [m]."""
        return self._cfg(q)

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model (candidates for ``ee_frame``)."""
        return [str(f.name) for f in self.model.frames]

    def rows(self, rows: Sequence[int] | None = None) -> tuple[int, ...]:
        """Validated task rows (default: :attr:`task_rows`)."""
        if rows is None:
            return self.task_rows
        try:
            r = tuple(int(i) for i in rows)
        except (TypeError, ValueError):
            raise InvalidInputError(
                "rows", "a sequence of integer row indices in 0..5", rows
            ) from None
        if not r or len(set(r)) != len(r) or any(i < 0 or i > 5 for i in r):
            raise InvalidInputError("rows", "distinct row indices in 0..5", rows)
        return r

    # ------------------------------------------------------------------ kinematics
    def frame_pose(self, q: Any) -> tuple[FloatArray, FloatArray]:
        """End-effector position (3,) [m] and rotation (3, 3) in the world frame."""
        qv = self._cfg(q)
        pin.framesForwardKinematics(self.model, self._data, qv)
        oMf = self._data.oMf[self._fid]
        return np.array(oMf.translation, dtype=float), np.array(oMf.rotation, dtype=float)

    def ee_position(self, q: Any) -> FloatArray:
        """End-effector position (3,) [m] in the world frame."""
        return self.frame_pose(q)[0]

    def jacobian(self, q: Any) -> FloatArray:
        """End-effector Jacobian (6, n), world-aligned (``LOCAL_WORLD_ALIGNED``): rows
        (vx, vy, vz, wx, wy, wz) of the end-effector frame's origin."""
        qv = self._cfg(q)
        pin.computeJointJacobians(self.model, self._data, qv)
        pin.updateFramePlacements(self.model, self._data)
        J = pin.getFrameJacobian(self.model, self._data, self._fid, pin.LOCAL_WORLD_ALIGNED)
        return np.array(J, dtype=float)

    def task_jacobian(self, q: Any, rows: Sequence[int] | None = None) -> FloatArray:
        """Rows ``rows`` (default :attr:`task_rows`) of :meth:`jacobian`: shape (m, n)."""
        return self.jacobian(q)[list(self.rows(rows)), :]

    def jacobian_dot(self, q: Any, dq: Any) -> FloatArray:
        """Time derivative dJ/dt (6, n) of the world-aligned Jacobian along joint velocity dq."""
        qv = self._cfg(q)
        dqv = self._q(dq, "dq")
        pin.computeJointJacobiansTimeVariation(self.model, self._data, qv, dqv)
        pin.updateFramePlacements(self.model, self._data)
        Jd = pin.getFrameJacobianTimeVariation(
            self.model, self._data, self._fid, pin.LOCAL_WORLD_ALIGNED
        )
        return np.array(Jd, dtype=float)

    def jacobian_derivatives(self, q: Any) -> FloatArray:
        """Partial derivatives dJ/dq_j of the world-aligned Jacobian: shape (n, 6, n).

        Entry [j] = dJ/dq_j, exact: since dJ/dt = Σ_j (dJ/dq_j) q̇_j, pinocchio's Jacobian time
        variation evaluated at q̇ = e_j is dJ/dq_j.
        """
        qv = self._cfg(q)
        n = self.n
        out = np.empty((n, 6, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1.0
            pin.computeJointJacobiansTimeVariation(self.model, self._data, qv, e)
            pin.updateFramePlacements(self.model, self._data)
            out[j] = pin.getFrameJacobianTimeVariation(
                self.model, self._data, self._fid, pin.LOCAL_WORLD_ALIGNED
            )
        return out

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Any) -> FloatArray:
        """Joint-space inertia matrix H(q) (n, n) [kg·m²]."""
        qv = self._cfg(q)
        H = pin.crba(self.model, self._data, qv)
        H = np.array(H, dtype=float)
        return np.triu(H) + np.triu(H, 1).T

    def bias_torque(self, q: Any, dq: Any, ddq: Any) -> FloatArray:
        """H(q) q̈ + C(q, q̇) q̇ + G(q): shape (n,) [N·m] (recursive Newton–Euler).

        This is the dynamics bias of the force polytope (``eqn:dynamics_constraint``).
        """
        qv = self._cfg(q)
        dqv = self._q(dq, "dq")
        ddqv = self._q(ddq, "ddq")
        return np.array(pin.rnea(self.model, self._data, qv, dqv, ddqv), dtype=float)

    def gravity_torque(self, q: Any) -> FloatArray:
        """G(q): shape (n,) [N·m]."""
        qv = self._cfg(q)
        return np.array(pin.computeGeneralizedGravity(self.model, self._data, qv), dtype=float)

    def nonlinear_effects(self, q: Any, dq: Any) -> FloatArray:
        """C(q, q̇) q̇ + G(q): shape (n,) [N·m]."""
        qv = self._cfg(q)
        dqv = self._q(dq, "dq")
        return np.array(pin.nle(self.model, self._data, qv, dqv), dtype=float)

    def forward_dynamics(self, q: Any, dq: Any, tau: Any) -> FloatArray:
        """q̈ = H⁻¹ (τ − C q̇ − G): shape (n,) [rad/s²] (ABA)."""
        qv = self._cfg(q)
        dqv = self._q(dq, "dq")
        tv = self._q(tau, "tau")
        return np.array(pin.aba(self.model, self._data, qv, dqv, tv), dtype=float)

    def random_configuration(self, rng: np.random.Generator) -> FloatArray:
        """A configuration drawn uniformly within the joint limits (clamped to ±π where wider)."""
        lo = np.maximum(self.q_lower, -np.pi)
        hi = np.minimum(self.q_upper, np.pi)
        return rng.uniform(lo, hi)
