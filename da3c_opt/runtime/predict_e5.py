"""Lag compensation of an E5 robot node: its measured sample predicted forward to the slot at
which the command computed from it will act (a Smith predictor: the controller runs on the
model's undelayed state).

A robot node's command acts on the plant ``age`` slots after the sample it was computed from
(``command_age_steps``: at least 1 over the runtime, where the in-process loop has 0); the node
steps its stack for the slot its command will act at (:class:`RobotE5Role`, ``command_age``)
on the sample predicted to that slot:

- an arm under joint torque control (:class:`ArmPredictor`): the robot's own rigid-body model
  integrated with the torques its node commanded for the slots in flight and the force of its
  gripper's coupling, the object moving at constant velocity;
- the admittance robot (its position servo is not modelled) and the object
  (:func:`kinematic`): constant velocity, p + h v, exp([h ω]×) R, velocities held.

The object's velocity is held, not extrapolated: the robot does not know its teammates'
forces, and extrapolating the measured velocity with finite-difference accelerations (over 1
or 5 slots) made the E5 controllers diverge within 0.6 s at a lag of 4 slots
(``benchmarks/e5_command_lag.py``); extrapolating the wrist force likewise doubled the
admittance robot's error at 1 slot.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.runtime.codec_e5 import JointsMsg


def _rotate(rotation: tuple[float, ...], phi: tuple[float, float, float]) -> tuple[float, ...]:
    """exp([φ]×) R for R 9 floats row-major, φ (3,) [rad] (Rodrigues), 9 floats row-major."""
    x, y, z = phi
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-300:
        return tuple(rotation)
    kx, ky, kz = x / th, y / th, z / th
    s, c = math.sin(th), math.cos(th)
    v = 1.0 - c
    E = (
        (c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s),
        (ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s),
        (kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v),
    )
    R = rotation
    return tuple(
        E[i][0] * R[j] + E[i][1] * R[3 + j] + E[i][2] * R[6 + j] for i in range(3) for j in range(3)
    )


def kinematic(js: JointsMsg, h: float, joints: bool = True) -> JointsMsg:
    """``js`` at constant velocity for h [s]: the object's position p + h v and orientation
    exp([h ω]×) R, velocities held; with ``joints`` also q + h q̇ (no differences of samples)."""
    if h <= 0.0:
        return js
    out = replace(
        js,
        t=js.t + h,
        position=tuple(p + h * v for p, v in zip(js.position, js.velocity, strict=True)),
        rotation=_rotate(js.rotation, tuple(h * w for w in js.omega)),  # type: ignore[arg-type]
    )
    return replace(out, q=js.q + h * js.dq) if joints else out


class KinematicPredictor:
    """The predictor of a robot whose drive the node does not model (the admittance robot's
    position servo): :func:`kinematic` over the horizon."""

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)

    def record(self, k: int, tau: FloatArray) -> None:
        """Nothing to remember."""

    def predict(self, js: JointsMsg, k_s: int, i: int) -> JointsMsg:
        """``js`` (the sample of slot k_s) at constant velocity to slot i."""
        return kinematic(js, max(0, i - k_s) * self.dt)


class ArmPredictor:
    """The Smith predictor of an arm under joint torque control (module docstring): the
    robot's own rigid-body model (pinocchio, the URDF the plant simulates) integrated slot by
    slot over the horizon with the torques its node commanded for those slots (:meth:`record`)
    and the force of its gripper's coupling (stiffness K, damping D, between the end effector
    and the grasp point of the object moving as :func:`kinematic`), semi-implicit Euler with
    the plant's dt as PyBullet. Without couplings the model reproduces PyBullet's joint
    accelerations to 1e-13 (the same URDF).

    Args:
        model: the robot's :class:`~da3c_opt.robots.RobotModel`.
        base_position: (3,) [m]; base_rotation: (3, 3) world-from-base rotation.
        grasp: (3,) the grasp point in the object frame [m].
        stiffness, damping: the coupling's K [N/m] and D [N·s/m].
        dt: the slot [s].
    """

    #: commands kept per slot (older ones are dropped)
    KEEP = 256

    def __init__(
        self,
        model: Any,
        base_position: FloatArray,
        base_rotation: FloatArray,
        grasp: FloatArray,
        stiffness: float,
        damping: float,
        dt: float,
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self._mdl = model.model
        self._data = self._mdl.createData()
        self._fid = model._fid
        self._base = np.asarray(base_position, dtype=float)
        self._RT = np.ascontiguousarray(np.asarray(base_rotation, dtype=float).T)
        self._g = np.asarray(grasp, dtype=float)
        self.K, self.D, self.dt = float(stiffness), float(damping), float(dt)
        self._tau: dict[int, FloatArray] = {}
        self._cache: tuple[Any, int, Any, Any] = (None, 0, None, None)

    def record(self, k: int, tau: FloatArray) -> None:
        """The torque (n,) [N·m] commanded for slot k."""
        self._tau[k] = tau
        self._tau.pop(k - self.KEEP, None)

    def command_at(self, j: int) -> FloatArray | None:
        """The torque acting at slot j: the newest command for a slot ≤ j (None: none yet)."""
        for i in range(j, j - self.KEEP, -1):
            tau = self._tau.get(i)
            if tau is not None:
                return tau
        return None

    def _grasp_point(self, js: JointsMsg, h: float) -> tuple[FloatArray, FloatArray]:
        """(position, velocity) (3,) of the grasp point in the base frame, the object moved
        h [s] at constant velocity."""
        o = kinematic(js, h, joints=False)
        R = np.array(o.rotation).reshape(3, 3)
        r = R @ self._g
        v = np.array(o.velocity) + np.cross(np.array(o.omega), r)
        return self._RT @ (np.array(o.position) + r - self._base), self._RT @ v

    def predict(self, js: JointsMsg, k_s: int, i: int) -> JointsMsg:
        """``js`` (the sample of slot k_s) predicted to slot i (i ≤ k_s: ``js``); before any
        command for slot k_s: :func:`kinematic`."""
        if i <= k_s:
            return js
        pin, mdl, data, fid, dt = self._pin, self._mdl, self._data, self._fid, self.dt
        # successive slots on one sample continue the last prediction (linear in the horizon)
        c_js, c_i, q, dq = self._cache
        start = c_i if c_js is js and c_i <= i else k_s
        if start == k_s:
            q, dq = js.q, js.dq
        for j in range(start, i):
            tau = self.command_at(j)
            if tau is None:
                return kinematic(js, (i - k_s) * dt)
            J = pin.computeFrameJacobian(mdl, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            p_g, v_g = self._grasp_point(js, (j - k_s) * dt)
            # the coupling's force on the object, K (x_ee − p_g) + D (v_ee − v_g); −that on
            # the end effector
            F = self.K * (data.oMf[fid].translation - p_g) + self.D * (J @ dq - v_g)
            dq = dq + dt * pin.aba(mdl, data, q, dq, tau - J.T @ F)
            q = q + dt * dq
        self._cache = (js, i, q, dq)
        return replace(kinematic(js, (i - k_s) * dt, joints=False), q=q, dq=dq)


__all__ = ["ArmPredictor", "KinematicPredictor", "kinematic"]
