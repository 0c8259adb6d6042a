"""Experiment E5's results: per-robot time series (:class:`RobotLog`), the run's logs and
metrics (:class:`E5Result`: mean errors, largest measured forces, summary, ``.npz`` / ``.csv``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import UnknownNameError
from da3c_opt.experiments.e5_config import E5Config


@dataclass(frozen=True)
class RobotLog:
    """Time series of one robot (T samples, world frame).

    Attributes:
        label, robot, control: as in :class:`RobotSpec`.
        F_desired: (T, 2) F_k + ΔF_k the controller asks for [N].
        F_nominal: (T, 2) F_k before saturation [N].
        F_measured: (T, 3) force measured at the coupling [N].
        F_kmax: (T, 2) per-axis limit used (capability capped at F_max) [N].
        delta: δ [N]; f_max: F_max [N].
        deficiency: (T, 2) ΔF_k [N].
        torque_ratio: (T,) max_i |τ_i| / τmax_i of the command (admittance: of PyBullet's
            applied motor torques).
        xdot_ref: (T, 3) this robot's copy of the modified reference.
        joint_error: (T,) max_i |q_d,i − q_i| of the joint tracking (arms: desired joint
            trajectory of the computed torque; admittance: PyBullet servo command) [rad] / [m].
        active: (T,) whether the robot was on.
    """

    label: str
    robot: str
    control: str
    F_desired: FloatArray
    F_nominal: FloatArray
    F_measured: FloatArray
    F_kmax: FloatArray
    delta: float
    f_max: float
    deficiency: FloatArray
    torque_ratio: FloatArray
    xdot_ref: FloatArray
    joint_error: FloatArray
    active: FloatArray


@dataclass(frozen=True)
class E5Result:
    """Logs and metrics of one E5 run.

    Attributes:
        config: the :class:`E5Config`.
        t: (T,) time [s].
        position: (T, 3) object (x, y, yaw) [m, m, rad].
        velocity: (T, 3) measured object (vx, vy, ωz).
        xdot_des: (T, 3) desired velocity; xdot_ref: (T, 3) modified reference (mean of the
            active robots' copies).
        pos_des, pos_ref: (T, 2) desired / modified-reference positions (integrated from the
            start).
        robots: one :class:`RobotLog` per robot.
        messages: deficiency messages published; bytes: their size.
        wall_time: [s]; real_time_factor: simulated / wall-clock time of the loop.
        cpu_time: CPU time of the loop [s] (this process; unaffected by other jobs waiting
            for the cores, so duration / cpu_time is the factor an idle machine would give).
        torque_violations: steps where a commanded torque exceeded τmax (logged, never clipped).
        notes: log lines (torque-limit excesses, shutdown events).
    """

    config: E5Config
    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    xdot_des: FloatArray
    xdot_ref: FloatArray
    pos_des: FloatArray
    pos_ref: FloatArray
    robots: tuple[RobotLog, ...]
    messages: int
    bytes: int
    wall_time: float
    real_time_factor: float
    cpu_time: float
    torque_violations: int
    notes: tuple[str, ...]

    # ------------------------------------------------------------------ metrics
    def mean_abs_error(self, t_from: float = 0.0) -> FloatArray:
        """Mean |ẋ_o − ẋ_o*| per axis (vx, vy) [m/s] against the modified reference."""
        m = self.t >= t_from
        return np.asarray(np.mean(np.abs(self.velocity[m, :2] - self.xdot_ref[m, :2]), axis=0))

    def mean_abs_deviation(self, t_from: float = 0.0) -> FloatArray:
        """Mean |ẋ_o − ẋ_des| per axis (vx, vy) [m/s] against the desired trajectory."""
        m = self.t >= t_from
        return np.asarray(np.mean(np.abs(self.velocity[m, :2] - self.xdot_des[m, :2]), axis=0))

    def max_force(self, label: str, t_from: float = 3.0) -> float:
        """Largest measured per-axis force max(|F_x|, |F_y|) of robot ``label`` after t_from
        [N] while it is on."""
        r = self._robot(label)
        m = (self.t >= t_from) & (r.active > 0)
        if not np.any(m):
            return 0.0
        return float(np.max(np.abs(r.F_measured[m, :2])))

    def max_force_norm(self, label: str, t_from: float = 3.0) -> float:
        """Largest measured ‖F‖ (x, y, z) of robot ``label`` after t_from [N]."""
        r = self._robot(label)
        m = (self.t >= t_from) & (r.active > 0)
        if not np.any(m):
            return 0.0
        return float(np.max(np.linalg.norm(r.F_measured[m], axis=1)))

    def _robot(self, label: str) -> RobotLog:
        for r in self.robots:
            if r.label == label:
                return r
        raise UnknownNameError("label", label, [r.label for r in self.robots])

    def finite(self) -> bool:
        """True when no logged array holds NaN or inf."""
        arrays = [self.position, self.velocity, self.xdot_des, self.xdot_ref]
        for r in self.robots:
            arrays += [r.F_desired, r.F_measured, r.F_kmax, r.deficiency, r.torque_ratio]
        return all(bool(np.all(np.isfinite(a))) for a in arrays)

    def summary(self) -> dict[str, Any]:
        """The ``da3c demo --json`` object (plus a few extra fields)."""
        return {
            "robots": {
                r.label: {
                    "robot": r.robot,
                    "control": r.control,
                    "max_force": self.max_force(r.label),
                    "max_force_norm": self.max_force_norm(r.label),
                    "force_limit": r.f_max,
                    "delta": r.delta,
                    "max_torque_ratio": float(np.max(r.torque_ratio)),
                    "max_joint_error": float(np.max(r.joint_error[self.t >= 3.0], initial=0.0)),
                }
                for r in self.robots
            },
            "mean_abs_error": self.mean_abs_error().tolist(),
            "mean_abs_deviation": self.mean_abs_deviation().tolist(),
            "real_time_factor": self.real_time_factor,
            "cpu_real_time_factor": float(self.config.duration / max(self.cpu_time, 1e-9)),
            "messages": self.messages,
            "duration": float(self.config.duration),
            "torque_violations": self.torque_violations,
            "finite": self.finite(),
        }

    def save_npz(self, path: str | Path) -> Path:
        """Write every time series to an ``.npz`` file."""
        p = Path(path)
        data: dict[str, Any] = {
            "t": self.t,
            "position": self.position,
            "velocity": self.velocity,
            "xdot_des": self.xdot_des,
            "xdot_ref": self.xdot_ref,
            "pos_des": self.pos_des,
            "pos_ref": self.pos_ref,
        }
        for r in self.robots:
            for key, val in asdict(r).items():
                if isinstance(val, np.ndarray):
                    data[f"{r.label}_{key}"] = val
        np.savez_compressed(p, **data)
        return p

    def save_csv(self, path: str | Path) -> Path:
        """Write the main time series to one CSV file (one row per step)."""
        p = Path(path)
        cols = [self.t[:, None], self.position, self.velocity, self.xdot_des, self.xdot_ref]
        head = ["t", "x", "y", "yaw", "vx", "vy", "wz"]
        head += ["vx_des", "vy_des", "wz_des", "vx_ref", "vy_ref", "wz_ref"]
        for r in self.robots:
            cols += [r.F_desired, r.F_measured, r.F_kmax, r.deficiency, r.torque_ratio[:, None]]
            L = r.label
            head += [f"{L}_Fx_des", f"{L}_Fy_des", f"{L}_Fx", f"{L}_Fy", f"{L}_Fz"]
            head += [f"{L}_Fx_max", f"{L}_Fy_max", f"{L}_dFx", f"{L}_dFy", f"{L}_tau_ratio"]
        np.savetxt(p, np.hstack(cols), delimiter=",", header=",".join(head), comments="")
        return p
