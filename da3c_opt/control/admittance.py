"""Position-based admittance control (the mobile manipulator of E5, paper Sec. V-C).

The robot receives a desired end-effector force F_des and turns it into motion commands:

    M_a v̇_a + D_a v_a = F_des − F_meas                     (admittance, per task axis)
    v_cmd = v_ff + v_a,   x_cmd ← x_cmd + dt v_cmd            (Cartesian command)
    q̇_cmd = J⁺_λ (v_cmd + k_ik (x_cmd − fk(q_cmd))) + N q̇_null,   q_cmd ← q_cmd + dt q̇_cmd

with J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹ the damped pseudo-inverse, N = I − J⁺_λ J its null-space
projector and q̇_null a secondary joint velocity (default: a pull towards a rest configuration;
the E5 runner passes the null-space manipulability tracking velocity instead). The joint
command (q_cmd, q̇_cmd) goes to PyBullet's position/velocity servo. F_meas is the force the end
effector exerts on the object (measured at the coupling); F_des − F_meas > 0 moves the end effector
further into the push. ``v_ff`` is the feed-forward velocity of the grasp point.

All vectors are in the robot's base frame, rows ``rows`` (default the robot's task rows).
Explicit (semi-implicit Euler) integration with the controller's step dt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from da3c_opt._validate import FloatArray, as_positive_scalar, as_positive_vector, as_vector
from da3c_opt.errors import InvalidInputError
from da3c_opt.linalg import damped_pinv
from da3c_opt.robots.model import RobotModel


@dataclass(frozen=True)
class AdmittanceGains:
    """Admittance and inverse-kinematics parameters.

    Attributes:
        mass: virtual mass M_a per task axis [kg].
        damping: virtual damping D_a per task axis [N·s/m].
        ik_gain: k_ik, closed-loop IK gain on the commanded pose [1/s].
        ik_damping: λ of the damped pseudo-inverse [m] (regularises singularities).
        rest_gain: gain of the default null-space pull towards the rest configuration [1/s].
    """

    mass: float = 2.0
    damping: float = 120.0
    ik_gain: float = 20.0
    ik_damping: float = 0.02
    rest_gain: float = 1.0

    def __post_init__(self) -> None:
        as_positive_scalar(self.mass, "mass")
        as_positive_scalar(self.damping, "damping")
        as_positive_scalar(self.ik_gain, "ik_gain", allow_zero=True)
        as_positive_scalar(self.ik_damping, "ik_damping", allow_zero=True)
        as_positive_scalar(self.rest_gain, "rest_gain", allow_zero=True)


@dataclass(frozen=True)
class AdmittanceCommand:
    """One admittance step's output (base frame).

    Attributes:
        q_cmd: (n,) joint position command [rad] / [m].
        dq_cmd: (n,) joint velocity command.
        x_cmd: (m,) commanded end-effector position [m].
        v_cmd: (m,) commanded end-effector velocity [m/s].
        v_admittance: (m,) the admittance part v_a [m/s].
    """

    q_cmd: FloatArray
    dq_cmd: FloatArray
    x_cmd: FloatArray
    v_cmd: FloatArray
    v_admittance: FloatArray


class AdmittanceController:
    """Position-based admittance controller of one robot.

    Args:
        robot: the robot's model.
        gains: :class:`AdmittanceGains`.
        dt: control step [s].
        q0: (n,) initial joint configuration (the commanded pose starts there).
        rows: task rows (default ``robot.task_rows``).
        q_rest: (n,) rest configuration of the default null-space pull (default q0).
    """

    def __init__(
        self,
        robot: RobotModel,
        gains: AdmittanceGains,
        dt: float,
        q0: Any,
        rows: Sequence[int] | None = None,
        q_rest: Any = None,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", "a RobotModel", robot)
        if not isinstance(gains, AdmittanceGains):
            raise InvalidInputError("gains", "an AdmittanceGains", gains)
        self.robot = robot
        self.gains = gains
        self.dt = as_positive_scalar(dt, "dt")
        self.rows = list(robot.rows(rows))
        m = len(self.rows)
        self._M = as_positive_vector(np.full(m, gains.mass), "mass", m)
        self._D = as_positive_vector(np.full(m, gains.damping), "damping", m)
        self._Ml = self._M.tolist()
        self._Dl = self._D.tolist()
        self.q_cmd = as_vector(q0, "q0", robot.n).copy()
        self.q_rest = self.q_cmd.copy() if q_rest is None else as_vector(q_rest, "q_rest", robot.n)
        self.x_cmd = robot.ee_position(self.q_cmd)[self.rows].copy()
        self.v_a = np.zeros(m)
        self._data = robot.model.createData()
        self._eye = np.eye(robot.n)
        self._lwa = pin.LOCAL_WORLD_ALIGNED
        # task rows as a slice when contiguous (a view instead of a fancy-index copy)
        rr = self.rows
        contiguous = rr == list(range(rr[0], rr[0] + m))
        self._rows_index: Any = slice(rr[0], rr[0] + m) if contiguous else np.array(rr)

    def step(
        self, F_des: Any, F_meas: Any, v_ff: Any = None, dq_null: Any = None
    ) -> AdmittanceCommand:
        """Advance the admittance by one step and return the joint command.

        Args:
            F_des: (m,) desired end-effector force on the object [N].
            F_meas: (m,) measured end-effector force on the object [N].
            v_ff: (m,) feed-forward end-effector velocity [m/s] (default 0).
            dq_null: (n,) secondary joint velocity projected into the null space (default a
                pull towards ``q_rest``).
        """
        m = len(self.rows)
        Fd = as_vector(F_des, "F_des", m)
        Fm = as_vector(F_meas, "F_meas", m)
        vff = np.zeros(m) if v_ff is None else as_vector(v_ff, "v_ff", m)
        sec = None if dq_null is None else as_vector(dq_null, "dq_null", self.robot.n)
        return self._step(Fd, Fm, vff, sec)

    def _step(
        self,
        F_des: FloatArray,
        F_meas: FloatArray,
        v_ff: FloatArray,
        dq_null: FloatArray | None = None,
    ) -> AdmittanceCommand:
        """The kernel of :meth:`step` on validated arrays (the right shapes, finite float64):
        the public method validates and calls it; a simulator's 500 Hz loop calls it directly."""
        r = self.robot
        dt = self.dt
        # the task-space updates on m <= 6 entries, in plain floats (the same operations, in
        # the same order, as the array expressions v_a + dt (F_des − F_meas − D v_a) / M,
        # v_ff + v_a, x_cmd + dt v_cmd, v_cmd + k_ik (x_cmd − x))
        va = [
            v + dt * ((fd - fm) - d * v) / mm
            for v, fd, fm, d, mm in zip(
                self.v_a.tolist(), F_des.tolist(), F_meas.tolist(), self._Dl, self._Ml, strict=True
            )
        ]
        v_cmd_l = [f + v for f, v in zip(v_ff.tolist(), va, strict=True)]
        x_cmd_l = [x + dt * v for x, v in zip(self.x_cmd.tolist(), v_cmd_l, strict=True)]
        self.v_a = np.array(va)
        self.x_cmd = np.array(x_cmd_l)
        v_cmd = np.array(v_cmd_l)
        # one pass: forward kinematics + the end-effector Jacobian (and its placement)
        J6 = pin.computeFrameJacobian(r.model, self._data, self.q_cmd, r._fid, self._lwa)
        J = J6[self._rows_index]
        x_now = self._data.oMf[r._fid].translation[self._rows_index].tolist()
        Jp = damped_pinv(J, self.gains.ik_damping)
        k = self.gains.ik_gain
        xdot = np.array(
            [v + k * (x - xn) for v, x, xn in zip(v_cmd_l, x_cmd_l, x_now, strict=True)]
        )
        if dq_null is None:
            sec = self.gains.rest_gain * (self.q_rest - self.q_cmd)
        else:
            sec = dq_null
        dq = Jp @ (xdot - J @ sec) + sec  # = J⁺ ẋ + (I − J⁺J) sec
        self.q_cmd = self.q_cmd + dt * dq
        return AdmittanceCommand(
            q_cmd=self.q_cmd.copy(),
            dq_cmd=dq,
            x_cmd=np.array(x_cmd_l),
            v_cmd=v_cmd,
            v_admittance=np.array(va),
        )
