"""Computed-torque control of one robot (paper ``eqn:manipulator dynamics``).

    τ_k = H_k (q̈_d + K_p (q_d − q) + K_v (q̇_d − q̇)) + C_k q̇ + G_k + J_kᵀ (F_k + ΔF_k)

from the robot's own pinocchio model (one recursive Newton–Euler call: ``rnea(q, q̇, a)`` =
H a + C q̇ + G). ``F_cmd`` = F_k + ΔF_k is the force the end effector exerts *on the object*,
in the robot's base frame, rows ``rows`` of the world-aligned Jacobian (default: the robot's
``task_rows``, x, y, z for the arms).

Nothing is clipped: when |τ_i| would exceed τmax_i the command says so
(:attr:`TorqueCommand.within_limits`, :attr:`TorqueCommand.limit_ratio`) and the caller logs it.

Gains: the paper's values for the 7-DOF arms (Sec. V-C), ``PAPER_KP`` = diag(16, 16, 16, 12,
12, 12, 12) [1/s²] and ``PAPER_KV`` = diag(0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.1) [1/s]. With the
dynamics cancelled exactly they give each joint the error dynamics ë + K_v ė + K_p e = 0, i.e.
natural frequency 4 / 3.5 rad/s and damping ratio 0.025 / 0.014: stable but barely damped
(an initial error decays with time constant 2/K_v = 10 / 20 s, see
``tests/test_computed_torque.py``). :func:`critically_damped_gains` gives K_v = 2 √K_p.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from da3c_opt._validate import FloatArray, as_positive_vector, as_vector
from da3c_opt.errors import InvalidInputError
from da3c_opt.robots.model import RobotModel

PAPER_KP = (16.0, 16.0, 16.0, 12.0, 12.0, 12.0, 12.0)  # [1/s²] paper Sec. V-C, 7-DOF arms
PAPER_KV = (0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.1)  # [1/s]


@dataclass(frozen=True)
class ComputedTorqueGains:
    """Joint-space feedback gains (acceleration units: they are multiplied by H).

    Attributes:
        kp: (n,) position gains [1/s²].
        kv: (n,) velocity gains [1/s] (zero allowed).
    """

    kp: FloatArray
    kv: FloatArray

    @classmethod
    def create(cls, kp: Any, kv: Any, n: int | None = None) -> ComputedTorqueGains:
        """Validated gains: kp > 0, kv >= 0, both of length n."""
        kpv = as_positive_vector(kp, "kp", n)
        kvv = as_vector(kv, "kv", kpv.size)
        if np.any(kvv < 0):
            raise InvalidInputError("kv", "non-negative velocity gains [1/s]", kv)
        return cls(kp=kpv, kv=kvv)

    @classmethod
    def paper(cls) -> ComputedTorqueGains:
        """The paper's gains for the 7-DOF arms (Sec. V-C)."""
        return cls.create(PAPER_KP, PAPER_KV)


def critically_damped_gains(kp: Any) -> ComputedTorqueGains:
    """Gains with K_v = 2 √K_p (damping ratio 1 per joint) for the given K_p [1/s²]."""
    kpv = as_positive_vector(kp, "kp")
    return ComputedTorqueGains.create(kpv, 2.0 * np.sqrt(kpv))


@dataclass(frozen=True)
class TorqueCommand:
    """One computed-torque command.

    Attributes:
        tau: (n,) joint torques to apply [N·m] (never clipped).
        tau_force: (n,) the part Jᵀ F_cmd [N·m].
        acceleration: (n,) the commanded joint acceleration q̈_d + K_p e + K_v ė [rad/s²].
        limit_ratio: max_i |τ_i| / τmax_i (≤ 1 when within the limits).
    """

    tau: FloatArray
    tau_force: FloatArray
    acceleration: FloatArray
    limit_ratio: float

    @property
    def within_limits(self) -> bool:
        """True when every |τ_i| <= τmax_i."""
        return self.limit_ratio <= 1.0


class ComputedTorqueController:
    """Computed-torque controller of one robot (``eqn:manipulator dynamics``).

    Args:
        robot: the robot's pinocchio model (its own; the plant is simulated elsewhere).
        gains: :class:`ComputedTorqueGains` of length ``robot.n``.
        rows: task rows of the Jacobian the force acts on (default ``robot.task_rows``).
    """

    def __init__(
        self, robot: RobotModel, gains: ComputedTorqueGains, rows: Sequence[int] | None = None
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", "a RobotModel", robot)
        if not isinstance(gains, ComputedTorqueGains):
            raise InvalidInputError("gains", "a ComputedTorqueGains", gains)
        if gains.kp.size != robot.n or gains.kv.size != robot.n:
            raise InvalidInputError(
                "gains", f"{robot.n} gains for robot {robot.name!r}, got {gains.kp.size}"
            )
        self.robot = robot
        self.gains = gains
        self.rows = list(robot.rows(rows))
        self._data = robot.model.createData()
        self._tau_max_l = np.asarray(robot.tau_max, dtype=float).tolist()

    def command(
        self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any, F_cmd: Any = None
    ) -> TorqueCommand:
        """Torque (``eqn:manipulator dynamics``) for the measured state (q, q̇), the desired
        joint trajectory (q_d, q̇_d, q̈_d) and the end-effector force F_cmd (m,) [N] in the
        robot's base frame."""
        r = self.robot
        n = r.n
        m = len(self.rows)
        qv = as_vector(q, "q", n)
        dqv = as_vector(dq, "dq", n)
        args = (as_vector(q_d, "q_d", n), as_vector(dq_d, "dq_d", n), as_vector(ddq_d, "ddq_d", n))
        if F_cmd is None:
            F, J_rows = np.zeros(m), np.zeros((m, n))
        else:
            F = as_vector(F_cmd, "F_cmd", m)
            pin.computeJointJacobians(r.model, self._data, qv)
            pin.updateFramePlacements(r.model, self._data)
            J = pin.getFrameJacobian(r.model, self._data, r._fid, pin.LOCAL_WORLD_ALIGNED)
            J_rows = np.asarray(J)[self.rows, :]
        return self._command(qv, dqv, *args, F, J_rows)

    def _command(
        self,
        q: FloatArray,
        dq: FloatArray,
        q_d: FloatArray,
        dq_d: FloatArray,
        ddq_d: FloatArray,
        F_cmd: FloatArray,
        J_rows: FloatArray,
    ) -> TorqueCommand:
        """The kernel of :meth:`command` on validated arrays, with the task Jacobian J_rows
        (m, n) at q given by the caller: the public method validates and calls it; the 500 Hz
        loop of a simulator that validated its state once calls it directly."""
        r = self.robot
        a = ddq_d + self.gains.kp * (q_d - q) + self.gains.kv * (dq_d - dq)
        tau_f = J_rows.T @ F_cmd
        tau = pin.rnea(r.model, self._data, q, dq, a) + tau_f  # rnea returns a new array
        # max_i |τ_i| / τmax_i in floats (the same IEEE operations as the NumPy expression)
        tl = tau.tolist()
        ratio = max(abs(x) / m for x, m in zip(tl, self._tau_max_l, strict=True))
        if any(x != x for x in tl):  # NaN: reported as NumPy's max would
            ratio = math.nan
        return TorqueCommand(tau=tau, tau_force=tau_f, acceleration=a, limit_ratio=ratio)
