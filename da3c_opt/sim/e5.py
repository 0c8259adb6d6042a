"""Experiment E5 (paper Sec. V-C): a heterogeneous team pushes an object in PyBullet.

Robots (defaults): A = KUKA iiwa 14 (torque control), B = Franka Panda (torque control),
C = mobile manipulator (position-based admittance control). Each end effector is tied to its
grasp point on the object by a spring-damper (5000 N/m, 500 N·s/m, :mod:`da3c_opt.sim.coupling`)
so the force each robot exerts is measured. The object's mass and friction are unknown to the
controllers, which start from wrong estimates. Per robot and per 2 ms step (500 Hz):

1. capability: ``max_box`` of the robot's world-aligned (x, y) Jacobian with its torque limits and
   dynamics bias H q̈_d + C q̇ + G → per-axis F_kmax, capped at F_max = 10 N;
2. DA3C adaptive controller (:class:`~da3c_opt.control.adaptive.AdaptiveController`, δ = 1, 2, 3 N)
   with the deficiency bus → the force F_k + ΔF_k to apply (x, y);
3. motion: for the arms, the desired joint trajectory follows the grasp point with the (modified)
   reference velocity, redundancy resolved by null-space force-manipulability tracking
   (:func:`~da3c_opt.manipulability.tracking.nullspace_tracking_velocity`, target a sphere, like
   E3) → computed torque (``eqn:manipulator dynamics``) with the force as feed-forward; for the
   mobile manipulator, the force goes to the admittance controller → joint position/velocity
   commands.

The controllers see only the measured object velocity (vx, vy, ωz), the reference input F_t*
(from the desired circle and the *nominal* model), their own grasp point, state and limits and the
bus messages. ``run_e5(config)`` returns an :class:`E5Result` (logs, metrics); :func:`run` is the
``da3c sim e5`` / ``da3c demo`` entry point.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_vector
from da3c_opt.errors import InvalidInputError, ScenarioError, UnknownNameError

#: control modes of the E5 robots
CONTROL_MODES = ("torque", "admittance")


@dataclass(frozen=True)
class RobotSpec:
    """One team member.

    Attributes:
        label: short name (``"A"``) used on the bus and in logs.
        robot: built-in robot name (:func:`da3c_opt.robots.load`).
        control: ``"torque"`` (computed torque) or ``"admittance"``.
        base_position: (3,) world position of the robot's base [m].
        base_yaw: base rotation about z [rad].
        grasp: (3,) grasp point in the object's frame [m] (inside or on the box).
        delta: safety margin δ [N] (both axes).
        f_max: force limit F_max [N] per axis.
    """

    label: str
    robot: str
    control: str
    base_position: tuple[float, float, float]
    base_yaw: float
    grasp: tuple[float, float, float]
    delta: float
    f_max: float = 10.0

    def __post_init__(self) -> None:
        from da3c_opt.robots import builtin_names

        if not isinstance(self.label, str) or not self.label:
            raise InvalidInputError("label", "a non-empty robot label", self.label)
        if self.robot not in builtin_names():
            raise UnknownNameError("robot", str(self.robot), builtin_names())
        if self.control not in CONTROL_MODES:
            raise UnknownNameError("control", str(self.control), CONTROL_MODES)
        as_vector(self.base_position, "base_position", 3)
        as_vector(self.grasp, "grasp", 3)
        f_max = as_positive_scalar(self.f_max, "f_max")
        d = as_positive_scalar(self.delta, "delta")
        if d >= f_max:
            raise InvalidInputError("delta", f"0 < delta < f_max = {f_max} N", self.delta)


def default_robots() -> tuple[RobotSpec, ...]:
    """The paper's team: iiwa (A, δ = 1 N), Panda (B, δ = 2 N), mobile manipulator (C, δ = 3 N)."""
    return (
        RobotSpec("A", "iiwa14", "torque", (-0.8, 0.0, 0.0), 0.0, (-0.2, 0.0, 0.0), 1.0),
        RobotSpec("B", "panda", "torque", (-0.1, 0.75, 0.0), -np.pi / 2, (0.0, 0.2, 0.0), 2.0),
        RobotSpec(
            "C", "mobile_manipulator", "admittance", (0.85, 0.0, 0.0), np.pi, (0.2, 0.0, 0.0), 3.0
        ),
    )


@dataclass(frozen=True)
class E5Config:
    """Every number of E5 (SI). Defaults are the built-in scenario (``scenarios/e5.toml``).

    The paper gives: 500 Hz, F_max = 10 N, δ = 1, 2, 3 N, K_p, K_v of the arms, the coupling
    5000 N/m / 500 N·s/m, a circular task. Everything else is our choice, written here.

    Attributes:
        duration: simulated time [s].
        world: :class:`~da3c_opt.sim.pybullet_world.WorldConfig` (true object: 8 kg, Coulomb
            0.02 + viscous 400 N·s/m, 6 N·m·s/rad).
        robots: the team.
        circle_radius, circle_period: desired circle [m], [s]
            (v_x = −r ω sin ωt, v_y = r ω cos ωt, ω_z = 0; ω = 2π / period).
        nominal_mass, nominal_inertia, nominal_mu_l, nominal_mu_r: the controllers' (wrong)
            estimates [kg], [kg·m²], [N·s/m], [N·m·s/rad].
        gamma_x, gamma_r, gamma_n, gamma_phi, gamma_f, Q, mu: adaptive controller parameters.
        kp, kv: computed-torque gains of the arms [1/s²], [1/s] (7 each).
        ik_gain: gain pulling the arms' desired joint trajectory onto the grasp point [1/s].
        manipulability_gain: null-space ellipsoid-tracking gain [1/s] (0: plain damped IK).
        manipulability_every: the null-space tracking velocity is recomputed every this many
            steps (default 50: 10 Hz) and held in between (re-projected on the current null
            space every step); it is slow (0.5 /s) and costs ~1.5 ms per evaluation.
        capability_every: F_kmax is recomputed every this many steps (default 10: 50 Hz).
        admittance_mass, admittance_damping: M_a [kg], D_a [N·s/m] of robot C.
        stiffness, damping: coupling [N/m], [N·s/m].
        shutdown: (label, time [s]) of a robot switched off mid-run, or None.
        bus_drop, bus_delay: communication loss probability and delay [s].
        seed: seed of the bus.
    """

    duration: float = 20.0
    world: Any = None
    robots: tuple[RobotSpec, ...] = field(default_factory=default_robots)
    circle_radius: float = 0.1
    circle_period: float = 12.0
    nominal_mass: float = 5.0
    nominal_inertia: float = 0.15
    nominal_mu_l: float = 200.0
    nominal_mu_r: float = 4.0
    gamma_x: float = 6000.0
    gamma_r: float = 15.0
    gamma_n: float = 1.0
    gamma_phi: float = 1.0
    gamma_f: float = 1.0
    Q: float = 100.0
    mu: float = 1.0
    kp: tuple[float, ...] = (16.0, 16.0, 16.0, 12.0, 12.0, 12.0, 12.0)
    kv: tuple[float, ...] = (0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.1)
    ik_gain: float = 10.0
    manipulability_gain: float = 0.5
    manipulability_every: int = 50
    capability_every: int = 10
    admittance_mass: float = 2.0
    admittance_damping: float = 120.0
    stiffness: float = 5000.0
    damping: float = 500.0
    shutdown: tuple[str, float] | None = None
    bus_drop: float = 0.0
    bus_delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        from da3c_opt.sim.pybullet_world import WorldConfig

        if self.world is None:
            object.__setattr__(self, "world", default_world())
        elif not isinstance(self.world, WorldConfig):
            raise InvalidInputError("world", "a WorldConfig", self.world)
        as_positive_scalar(self.duration, "duration")
        if not self.robots:
            raise InvalidInputError("robots", "at least one robot", self.robots)
        labels = [r.label for r in self.robots]
        if len(set(labels)) != len(labels):
            raise InvalidInputError("robots", "distinct labels", labels)
        for nm in (
            "circle_radius",
            "circle_period",
            "nominal_mass",
            "nominal_inertia",
            "nominal_mu_l",
            "nominal_mu_r",
            "stiffness",
            "admittance_mass",
            "admittance_damping",
        ):
            as_positive_scalar(getattr(self, nm), nm)
        for nm in ("manipulability_every", "capability_every"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInputError(nm, "a positive integer (steps)", v)
        for nm in ("ik_gain", "manipulability_gain", "damping", "bus_delay"):
            as_positive_scalar(getattr(self, nm), nm, allow_zero=True)
        if self.shutdown is not None:
            lab, ts = self.shutdown
            if lab not in labels:
                raise UnknownNameError("shutdown", str(lab), labels)
            as_positive_scalar(ts, "shutdown time")


def default_world() -> Any:
    """The built-in world of E5 (true object parameters, unknown to the controllers)."""
    from da3c_opt.sim.pybullet_world import WorldConfig

    return WorldConfig(
        object_mass=8.0, lateral_friction=0.02, viscous_linear=400.0, viscous_angular=6.0
    )


# ---------------------------------------------------------------------------------- results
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


# ---------------------------------------------------------------------------------- helpers
def desired_velocity(t: float, radius: float, period: float) -> tuple[FloatArray, FloatArray]:
    """Desired (vx, vy, ωz) and its derivative on the circle (paper E3's form)."""
    w = 2.0 * np.pi / period
    v = np.array([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), 0.0])
    a = np.array([-radius * w * w * np.cos(w * t), -radius * w * w * np.sin(w * t), 0.0])
    return v, a


def reference_inputs(
    ref: Any, t: FloatArray, radius: float, period: float
) -> tuple[FloatArray, FloatArray]:
    """Desired velocities (T, 3) and reference inputs F_t* (T, 3) on the circle for all times t
    (T,) at once: F_t* = B*⁻¹ (ẍ_des − A* ẋ_des) + N_cg, N_cg = 0 for the planar object
    (``eqn:reference_model`` solved for F_t*; the same as ``ReferenceModel.reference_input``
    sample by sample, vectorized because it is public, time-only knowledge)."""
    w = 2.0 * np.pi / period
    z = np.zeros_like(t)
    V = np.column_stack([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), z])
    A = np.column_stack([-radius * w * w * np.cos(w * t), -radius * w * w * np.sin(w * t), z])
    M = np.linalg.inv(ref.B_star)
    F = (A - V @ ref.A_star.T) @ M.T
    return V, F


def solve_position_ik(
    robot: Any, target: FloatArray, q0: FloatArray, iters: int = 300, tol: float = 1e-9
) -> FloatArray:
    """Joint configuration placing the end effector at ``target`` (3,) (base frame) [m]:
    damped least squares from q0, null space pulled towards q0.

    Raises:
        InvalidInputError: ``grasp``: the point is out of the robot's reach.
    """
    from da3c_opt.control.admittance import damped_pinv

    q = np.array(q0, dtype=float)
    for _ in range(iters):
        err = target - robot.ee_position(q)
        if float(np.linalg.norm(err)) < tol:
            return q
        J = robot.jacobian(q)[:3]
        Jp = damped_pinv(J, 1e-3)
        q = q + Jp @ err + 0.05 * (np.eye(robot.n) - Jp @ J) @ (q0 - q)
        q = np.clip(q, robot.q_lower, robot.q_upper)
    err = float(np.linalg.norm(target - robot.ee_position(q)))
    if err > 1e-6:
        raise InvalidInputError(
            "grasp",
            f"a grasp point within reach of robot {robot.name!r} (IK residual {err:.3g} m)",
            target.tolist(),
        )
    return q


def _rot2(yaw: float) -> FloatArray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


# ---------------------------------------------------------------------------------- members
class _Member:
    """One robot's full stack in the E5 loop (not public)."""

    def __init__(self, spec: RobotSpec, cfg: E5Config, world: Any, bus: Any, n_team: int) -> None:
        from da3c_opt.control.adaptive import AdaptiveConfig, AdaptiveController
        from da3c_opt.control.admittance import AdmittanceController, AdmittanceGains
        from da3c_opt.control.computed_torque import ComputedTorqueController, ComputedTorqueGains
        from da3c_opt.control.object_model import ObjectParams
        from da3c_opt.robots import load
        from da3c_opt.sim.coupling import SpringDamperCoupling
        from da3c_opt.sim.pybullet_robot import PyBulletRobot

        self.spec = spec
        self.cfg = cfg
        self.model = load(spec.robot)
        self.pb = PyBulletRobot(world.client, self.model, spec.base_position, spec.base_yaw)
        self.pb.disable_collisions()
        self.R = self.pb.base_rotation
        self.grasp = np.array(spec.grasp, dtype=float)
        self.coupling = SpringDamperCoupling(world, self.pb, self.grasp, cfg.stiffness, cfg.damping)
        obj = world.object_state()
        target_b = self.pb.to_base(obj.world_point(self.grasp))
        self.q0 = solve_position_ik(self.model, target_b, self.model.q_home)
        self.pb.reset(self.q0)
        self.dt = cfg.world.dt
        n = self.model.n
        self.q_d = self.q0.copy()
        self.dq_d = np.zeros(n)
        self.ddq_d = np.zeros(n)
        self.ct: Any = None
        self.adm: Any = None
        if spec.control == "torque":
            if n != len(cfg.kp):
                raise InvalidInputError(
                    "kp", f"{n} gains for robot {spec.label} ({spec.robot})", cfg.kp
                )
            self.ct = ComputedTorqueController(
                self.model, ComputedTorqueGains.create(cfg.kp, cfg.kv, n)
            )
        else:
            self.adm = AdmittanceController(
                self.model,
                AdmittanceGains(mass=cfg.admittance_mass, damping=cfg.admittance_damping),
                self.dt,
                self.q0,
            )
        nominal = ObjectParams(
            mass=cfg.nominal_mass,
            inertia=cfg.nominal_inertia,
            mu_l=cfg.nominal_mu_l,
            mu_r=cfg.nominal_mu_r,
        )
        acfg = AdaptiveConfig(
            gamma_x=cfg.gamma_x,
            gamma_r=cfg.gamma_r,
            gamma_n=cfg.gamma_n,
            gamma_phi=cfg.gamma_phi,
            gamma_f=cfg.gamma_f,
            Q=cfg.Q,
            mu=cfg.mu,
            delta=np.full(2, spec.delta),
            saturation="box",
            aware=True,
        )
        # the grasp point relative to the object's centre, world frame (the object starts
        # unrotated and the reference keeps ω_z = 0)
        self.ctl = AdaptiveController(spec.label, self.grasp[:2], nominal, acfg, n_team)
        self.bus = bus
        self.active = True
        self.F_meas = np.zeros(3)
        self.M_target = np.eye(3)  # nominal task ellipsoid: a sphere (as in E3)
        self._data_q = self.model.model.createData()
        self._data_d = self.model.model.createData()
        self._data_cap = self.model.model.createData()
        self._F_kmax: FloatArray | None = None
        self._dq_null = np.zeros(n)
        self._dq_null_target = np.zeros(n)
        self._out: Any = None  # this step's ControlOutput, between step() and finish()

    # ---------------------------------------------------------------- kinematics (fast)
    def _kin(self, data: Any, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(J (3, n) world-aligned translation rows, ee position (3,)) in the base frame."""
        import pinocchio as pin

        mdl = self.model.model
        pin.computeJointJacobians(mdl, data, q)
        pin.updateFramePlacements(mdl, data)
        J = pin.getFrameJacobian(mdl, data, self.model._fid, pin.LOCAL_WORLD_ALIGNED)
        return np.asarray(J[:3]), np.array(data.oMf[self.model._fid].translation)

    # ---------------------------------------------------------------- per step
    def capability(self, q: FloatArray, dq: FloatArray, J_b: FloatArray) -> FloatArray:
        """Per-axis world (x, y) limit F_kmax: ``max_box`` of the world (x, y) rows with the
        dynamics bias H q̈_d + C q̇ + G, capped at f_max."""
        import pinocchio as pin

        from da3c_opt.capability import max_box
        from da3c_opt.errors import Da3cError

        J_w = self.R @ J_b
        bias = np.array(pin.rnea(self.model.model, self._data_cap, q, dq, self.ddq_d))
        try:
            hw = max_box(J_w[:2], self.model.tau_max, bias).half_widths
        except Da3cError:  # bias beyond the limits: no capability left (never NaN)
            hw = np.full(2, 1e-6)
        return np.asarray(np.minimum(hw, self.spec.f_max))

    def step(
        self, i: int, t: float, obj: Any, xdot_o: FloatArray, F_ref: FloatArray
    ) -> dict[str, Any]:
        from da3c_opt.control.adaptive import Observation

        st = self.pb.state()
        update_cap = self._F_kmax is None or i % self.cfg.capability_every == 0
        # the arms need J for Jᵀ F every step; the admittance robot only for its capability
        J_b = self._kin(self._data_q, st.q)[0] if (self.ct is not None or update_cap) else None
        if update_cap:
            assert J_b is not None
            self._F_kmax = self.capability(st.q, st.dq, J_b)
        F_kmax = self._F_kmax
        # two-phase step: every robot computes and publishes first, then each one integrates its
        # reference with the messages of the same instant (:meth:`finish`)
        out = self.ctl.compute(Observation(t, xdot_o, F_ref, (), F_max=F_kmax), self.dt)
        if out.message is not None:
            self.bus.publish(out.message)
        self._out = out
        F_w = np.array([out.F_applied[0], out.F_applied[1], 0.0])
        F_b = self.R.T @ F_w
        r_w = obj.rotation @ self.grasp
        wz = out.xdot_ref[2]
        v_ref = np.array([out.xdot_ref[0] - wz * r_w[1], out.xdot_ref[1] + wz * r_w[0], 0.0])
        p_g = obj.world_point(self.grasp)
        if self.ct is not None:
            assert J_b is not None
            q_target = self.q_d
            ratio = self._torque_step(i, st, J_b, p_g, v_ref, F_b)
        else:
            q_target = self.adm.q_cmd
            ratio = self._admittance_step(st, obj, F_b)
        jerr = float(np.max(np.abs(q_target - st.q)))
        return {"out": out, "F_kmax": F_kmax, "ratio": ratio, "joint_error": jerr}

    def finish(self, t: float) -> None:
        """Second phase of the step: integrate the modified reference model and the adaptive
        laws with the deficiency messages the bus delivers at t."""
        msgs = self.bus.deliver(t, self.spec.label)
        self.ctl.advance(self._out, msgs, self.dt)

    def _torque_step(
        self,
        i: int,
        st: Any,
        J_b: FloatArray,
        p_g: FloatArray,
        v_ref: FloatArray,
        F_b: FloatArray,
    ) -> float:
        from da3c_opt.control.admittance import damped_pinv

        cfg = self.cfg
        J_d, x_d = self._kin(self._data_d, self.q_d)
        xdot_task = self.R.T @ v_ref + cfg.ik_gain * (self.pb.to_base(p_g) - x_d)
        Jp = damped_pinv(J_d, 1e-3)
        if cfg.manipulability_gain > 0 and i % cfg.manipulability_every == 0:
            from da3c_opt.manipulability.tracking import tracking_velocity_step

            self._dq_null_target = tracking_velocity_step(
                self.model,
                self.q_d,
                xdot_task,
                self.M_target,
                cfg.manipulability_gain,
                1e-3,
                (0, 1, 2),
            ).dq_null
        # blend towards the latest null-space velocity over one update period (a jump would
        # put a spike into q̈_d and hence into the computed torque)
        self._dq_null += (self._dq_null_target - self._dq_null) / cfg.manipulability_every
        dq_new = Jp @ xdot_task + self._dq_null - Jp @ (J_d @ self._dq_null)
        self.ddq_d = (dq_new - self.dq_d) / self.dt
        cmd = self.ct.command_unchecked(st.q, st.dq, self.q_d, self.dq_d, self.ddq_d, F_b, J_b)
        self.pb.apply_torques(cmd.tau, check=False)
        self.q_d = self.q_d + self.dt * dq_new
        self.dq_d = dq_new
        return float(cmd.limit_ratio)

    def _admittance_step(self, st: Any, obj: Any, F_b: FloatArray) -> float:
        v_g = obj.point_velocity(self.grasp)
        cmd = self.adm.step_unchecked(F_b, self.R.T @ self.F_meas, self.R.T @ v_g)
        self.pb.position_control(cmd.q_cmd, cmd.dq_cmd, check=False)
        return float(np.max(np.abs(st.tau) / self.model.tau_max))

    def switch_off(self) -> None:
        """The robot lets go: no more coupling force, no more control output (it holds its
        current pose)."""
        self.active = False
        self.coupling.enabled = False
        st = self.pb.state()
        if self.ct is not None:
            self.pb.apply_torques(self.model.gravity_torque(st.q))
        else:
            self.pb.position_control(st.q, np.zeros(self.model.n))

    def hold(self) -> None:
        """Keep a switched-off robot in place."""
        if self.ct is not None:
            st = self.pb.state()
            z = np.zeros(self.model.n)
            cmd = self.ct.command(st.q, st.dq, self.q_d, z, z, None)
            self.pb.apply_torques(cmd.tau)


# ---------------------------------------------------------------------------------- runner
def run_e5(
    config: E5Config | None = None,
    progress: bool = False,
    frame_callback: Callable[[Any, int], None] | None = None,
) -> E5Result:
    """Run experiment E5 and return its logs and metrics.

    Args:
        config: the scenario (default: the built-in :class:`E5Config`).
        progress: show a progress bar on stderr.
        frame_callback: called as ``frame_callback(world, step)`` after every step (used to
            render an animation).

    Raises:
        InvalidInputError / UnknownNameError: bad configuration (names the field);
        PyBulletMissingError: PyBullet is not installed (says how to install it).
    """
    from da3c_opt.control.bus import CommunicationBus
    from da3c_opt.control.object_model import ObjectParams
    from da3c_opt.control.reference import ReferenceModel
    from da3c_opt.sim.pybullet_world import PyBulletWorld

    cfg = E5Config() if config is None else config
    if not isinstance(cfg, E5Config):
        raise InvalidInputError("config", "an E5Config", cfg)
    dt = cfg.world.dt
    steps = int(round(cfg.duration / dt))
    labels = [s.label for s in cfg.robots]
    bus = CommunicationBus(cfg.bus_drop, cfg.bus_delay, cfg.seed, receivers=labels)
    ref = ReferenceModel.from_params(
        ObjectParams(
            mass=cfg.nominal_mass,
            inertia=cfg.nominal_inertia,
            mu_l=cfg.nominal_mu_l,
            mu_r=cfg.nominal_mu_r,
        ),
        planar=True,
    )
    K = len(cfg.robots)
    T = steps
    pos = np.zeros((T, 3))
    vel = np.zeros((T, 3))
    vdes = np.zeros((T, 3))
    vref = np.zeros((T, 3))
    logs = {
        s.label: {
            "F_desired": np.zeros((T, 2)),
            "F_nominal": np.zeros((T, 2)),
            "F_measured": np.zeros((T, 3)),
            "F_kmax": np.zeros((T, 2)),
            "deficiency": np.zeros((T, 2)),
            "torque_ratio": np.zeros(T),
            "xdot_ref": np.zeros((T, 3)),
            "joint_error": np.zeros(T),
            "active": np.zeros(T),
        }
        for s in cfg.robots
    }
    notes: list[str] = []
    violations = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=T, desc="E5 PyBullet", unit="step", file=sys.stderr, mininterval=0.5)
    V_des, F_refs = reference_inputs(ref, np.arange(T) * dt, cfg.circle_radius, cfg.circle_period)
    with PyBulletWorld(cfg.world) as world:
        members = [_Member(s, cfg, world, bus, K) for s in cfg.robots]
        world.robots = [m.pb for m in members]
        t0 = time.perf_counter()
        c0 = time.process_time()
        for i in range(T):
            t = i * dt
            obj = world.object_state()
            xdot_o = obj.planar_velocity
            v_d = V_des[i]
            F_ref = F_refs[i]
            pos[i] = (obj.position[0], obj.position[1], obj.yaw)
            vel[i] = xdot_o
            vdes[i] = v_d
            refs = []
            for m in members:
                L = logs[m.spec.label]
                if m.active and cfg.shutdown is not None:
                    lab, ts = cfg.shutdown
                    if m.spec.label == lab and t >= ts:
                        m.switch_off()
                        notes.append(f"t={t:.3f} s: robot {lab} switched off")
                if not m.active:
                    m.hold()
                    continue
                res = m.step(i, t, obj, xdot_o, F_ref)
                out = res["out"]
                L["F_desired"][i] = out.F_applied
                L["F_nominal"][i] = out.F_nominal
                L["F_kmax"][i] = res["F_kmax"]
                L["deficiency"][i] = out.deficiency
                L["torque_ratio"][i] = res["ratio"]
                L["xdot_ref"][i] = out.xdot_ref
                L["joint_error"][i] = res["joint_error"]
                L["active"][i] = 1.0
                refs.append(out.xdot_ref)
                if res["ratio"] > 1.0 and m.ct is not None:
                    violations += 1
                    if len(notes) < 50:
                        notes.append(
                            f"t={t:.3f} s: robot {m.spec.label} torque at "
                            f"{res['ratio']:.3f} x tau_max (not clipped)"
                        )
            for m in members:
                if m.active:
                    m.finish(t)
            vref[i] = sum(refs) / len(refs) if refs else v_d
            for m in members:
                cf = m.coupling.apply(obj)
                m.F_meas = cf.force
                logs[m.spec.label]["F_measured"][i] = cf.force
            world.apply_viscous_friction(obj)
            world.step()
            if frame_callback is not None:
                frame_callback(world, i)
            if bar is not None:
                bar.update(1)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
    if bar is not None:
        bar.close()
    tt = np.arange(T) * dt
    p0 = pos[0, :2]
    pos_des = p0 + np.vstack([np.zeros(2), np.cumsum(vdes[:-1, :2] * dt, axis=0)])
    pos_ref = p0 + np.vstack([np.zeros(2), np.cumsum(vref[:-1, :2] * dt, axis=0)])
    robots = tuple(
        RobotLog(
            label=s.label,
            robot=s.robot,
            control=s.control,
            delta=float(s.delta),
            f_max=float(s.f_max),
            **logs[s.label],
        )
        for s in cfg.robots
    )
    return E5Result(
        config=cfg,
        t=tt,
        position=pos,
        velocity=vel,
        xdot_des=vdes,
        xdot_ref=vref,
        pos_des=pos_des,
        pos_ref=pos_ref,
        robots=robots,
        messages=int(bus.messages),
        bytes=int(bus.bytes),
        wall_time=float(wall),
        real_time_factor=float(cfg.duration / max(wall, 1e-9)),
        cpu_time=float(cpu),
        torque_violations=violations,
        notes=tuple(notes),
    )


# ---------------------------------------------------------------------------------- scenario file
#: TOML section -> {key: E5Config field}
_SECTIONS: dict[str, dict[str, str]] = {
    "simulation": {"duration": "duration"},
    "task": {"circle_radius": "circle_radius", "circle_period": "circle_period"},
    "nominal": {
        "mass": "nominal_mass",
        "inertia": "nominal_inertia",
        "mu_l": "nominal_mu_l",
        "mu_r": "nominal_mu_r",
    },
    "controller": {
        "gamma_x": "gamma_x",
        "gamma_r": "gamma_r",
        "gamma_n": "gamma_n",
        "gamma_phi": "gamma_phi",
        "gamma_f": "gamma_f",
        "Q": "Q",
        "mu": "mu",
    },
    "arms": {
        "kp": "kp",
        "kv": "kv",
        "ik_gain": "ik_gain",
        "manipulability_gain": "manipulability_gain",
        "manipulability_every": "manipulability_every",
        "capability_every": "capability_every",
    },
    "admittance": {"mass": "admittance_mass", "damping": "admittance_damping"},
    "coupling": {"stiffness": "stiffness", "damping": "damping"},
    "bus": {"drop": "bus_drop", "delay": "bus_delay", "seed": "seed"},
}
_WORLD_KEYS = (
    "dt",
    "gravity",
    "surface_size",
    "surface_height",
    "object_size",
    "object_mass",
    "object_start",
    "lateral_friction",
    "viscous_linear",
    "viscous_angular",
)
_ROBOT_KEYS = ("label", "robot", "control", "base_position", "base_yaw", "grasp", "delta", "f_max")


def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def config_from_dict(data: Mapping[str, Any]) -> E5Config:
    """An :class:`E5Config` from the parsed TOML tables (strict: unknown keys are errors).

    Raises:
        ScenarioError: unknown section or key (names it).
        InvalidInputError: a bad value (names the field).
    """
    from da3c_opt.sim.pybullet_world import WorldConfig

    known = set(_SECTIONS) | {"world", "robots", "shutdown"}
    for sec in data:
        if sec not in known:
            raise ScenarioError(sec, f"a section among {sorted(known)}", sec)
    kw: dict[str, Any] = {}
    for sec, keys in _SECTIONS.items():
        table = data.get(sec, {})
        if not isinstance(table, Mapping):
            raise ScenarioError(sec, "a table", table)
        for k, v in table.items():
            if k not in keys:
                raise ScenarioError(f"{sec}.{k}", f"a key among {sorted(keys)}", k)
            kw[keys[k]] = _tuple(v)
    if "world" in data:
        wt = data["world"]
        for k in wt:
            if k not in _WORLD_KEYS:
                raise ScenarioError(f"world.{k}", f"a key among {sorted(_WORLD_KEYS)}", k)
        kw["world"] = WorldConfig(**{k: _tuple(v) for k, v in wt.items()})
    if "robots" in data:
        specs = []
        for i, rt in enumerate(data["robots"]):
            for k in rt:
                if k not in _ROBOT_KEYS:
                    raise ScenarioError(f"robots[{i}].{k}", f"a key among {list(_ROBOT_KEYS)}", k)
            missing = [k for k in _ROBOT_KEYS if k not in rt and k != "f_max"]
            if missing:
                raise ScenarioError(f"robots[{i}].{missing[0]}", "a value (missing)")
            specs.append(RobotSpec(**{k: _tuple(v) for k, v in rt.items()}))
        kw["robots"] = tuple(specs)
    if "shutdown" in data:
        sd = data["shutdown"]
        if set(sd) != {"robot", "time"}:
            raise ScenarioError("shutdown", "a table with exactly 'robot' and 'time'", sd)
        kw["shutdown"] = (str(sd["robot"]), float(sd["time"]))
    return E5Config(**kw)


def load_config(path: str | Path | None = None) -> E5Config:
    """The E5 scenario from a TOML file (default: the built-in ``scenarios/e5.toml``)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    if path is None:
        from importlib import resources

        text = resources.files("da3c_opt").joinpath("scenarios/e5.toml").read_text()
    else:
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError("scenario", f"an existing TOML file, got {str(p)!r}", str(p))
        text = p.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", f"valid TOML ({exc})") from None
    return config_from_dict(data)


# ---------------------------------------------------------------------------------- outputs
def write_outputs(
    result: E5Result, out_dir: str | Path, frames: list[Any] | None = None
) -> dict[str, str]:
    """Figure (``e5.png``), logs (``e5.npz``, ``e5.csv``), summary (``e5_summary.json``) and,
    when frames are given, ``e5.gif`` in ``out_dir``. Returns {kind: path}."""
    from da3c_opt.sim.plots_e5 import plot_e5, save_gif

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "figure": str(plot_e5(result, out / "e5.png")),
        "npz": str(result.save_npz(out / "e5.npz")),
        "csv": str(result.save_csv(out / "e5.csv")),
    }
    summ = out / "e5_summary.json"
    summ.write_text(json.dumps(result.summary(), indent=2))
    paths["summary"] = str(summ)
    if frames:
        paths["gif"] = str(save_gif(frames, out / "e5.gif"))
    return paths


def format_summary(result: E5Result) -> str:
    """A human-readable summary table."""
    s = result.summary()
    lines = [
        f"E5 PyBullet team: {s['duration']:.1f} s simulated at 500 Hz, "
        f"real-time factor {s['real_time_factor']:.2f}x wall-clock, "
        f"{s['cpu_real_time_factor']:.2f}x CPU time (DIRECT mode)",
        f"{'robot':<6}{'model':<20}{'control':<12}{'max |F| after 3 s [N]':>24}{'limit [N]':>11}"
        f"{'delta [N]':>11}{'max tau/tau_max':>17}",
    ]
    for lab, r in s["robots"].items():
        lines.append(
            f"{lab:<6}{r['robot']:<20}{r['control']:<12}{r['max_force']:>24.3f}"
            f"{r['force_limit']:>11.1f}{r['delta']:>11.1f}{r['max_torque_ratio']:>17.3f}"
        )
    e = s["mean_abs_error"]
    dv = s["mean_abs_deviation"]
    lines.append(f"mean |velocity error| vs modified reference: x {e[0]:.4f}, y {e[1]:.4f} m/s")
    lines.append(f"mean |velocity deviation| vs desired:        x {dv[0]:.4f}, y {dv[1]:.4f} m/s")
    lines.append(
        f"deficiency messages: {s['messages']}; torque-limit excesses: {s['torque_violations']}; "
        f"logs finite: {s['finite']}"
    )
    lines += [f"note: {n}" for n in result.notes[:10]]
    return "\n".join(lines)


def run_with_outputs(
    config: E5Config,
    out_dir: str | Path,
    progress: bool = True,
    gif: bool = False,
    gif_fps: float = 10.0,
) -> tuple[E5Result, dict[str, str]]:
    """Run E5, render a GIF when asked (one frame per 1/gif_fps s of simulated time, headless
    TinyRenderer; slows the run), and write every output to ``out_dir``."""
    frames: list[Any] = []
    callback = None
    if gif:
        every = max(1, int(round(1.0 / (gif_fps * config.world.dt))))
        robots: list[Any] = []

        def callback(world: Any, i: int) -> None:
            if i % every:
                return
            if not robots:  # the robots of this world, drawn with proxies where needed
                robots.extend(world.robots)
                for r in robots:
                    if not r.has_visuals():
                        r.add_proxy_visuals()
            for r in robots:
                r.update_proxy_visuals()
            frames.append(world.render(320, 240))

    result = run_e5(config, progress=progress, frame_callback=callback)
    return result, write_outputs(result, out_dir, frames or None)


# ---------------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``da3c sim e5`` / ``da3c demo`` (besides ``--json`` and ``--out``)."""
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--scenario", default=None, help="E5 scenario TOML (default built-in)")
    parser.add_argument(
        "--gui", action="store_true", help="open the PyBullet GUI (needs a display)"
    )
    parser.add_argument("--gif", action="store_true", help="render a headless animation e5.gif")
    parser.add_argument(
        "--shutdown",
        default=None,
        metavar="LABEL@T",
        help="switch robot LABEL off at time T [s], e.g. C@10",
    )


def config_from_args(args: argparse.Namespace, default_duration: float | None = None) -> E5Config:
    """The scenario the CLI options describe."""
    cfg = load_config(args.scenario) if getattr(args, "scenario", None) else E5Config()
    changes: dict[str, Any] = {}
    dur = args.duration if args.duration is not None else default_duration
    if dur is not None:
        if not (isinstance(dur, (int, float)) and np.isfinite(dur) and dur > 0):
            raise InvalidInputError("duration", "a positive simulated time [s]", dur)
        changes["duration"] = float(dur)
    if getattr(args, "gui", False):
        changes["world"] = replace(cfg.world, gui=True)
    sd = getattr(args, "shutdown", None)
    if sd:
        lab, _, ts = str(sd).partition("@")
        try:
            changes["shutdown"] = (lab, float(ts))
        except ValueError:
            raise InvalidInputError("shutdown", "LABEL@TIME, e.g. C@10", sd) from None
    return replace(cfg, **changes) if changes else cfg


def run(args: argparse.Namespace) -> int:
    """``da3c sim e5``: run, print the summary (or JSON), write outputs to ``--out``."""
    cfg = config_from_args(args)
    result, paths = run_with_outputs(
        cfg, args.out, progress=not args.json, gif=bool(getattr(args, "gif", False))
    )
    if args.json:
        print(json.dumps(result.summary()))
    else:
        print(format_summary(result))
        for kind, p in paths.items():
            print(f"{kind}: {p}")
    return 0
