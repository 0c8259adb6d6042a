"""One robot's full stack in the E5 loop (:class:`RobotStack`) and the IK placing it on its
grasp point (:func:`solve_position_ik`).

Per 2 ms step: capability (F_kmax) → DA3C adaptive controller (two-phase: compute and publish,
then advance with the same instant's messages) → motion: computed torque on a desired joint
trajectory with null-space force-manipulability tracking (arms), or admittance (mobile
manipulator).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError
from da3c_opt.sim.e5_config import E5Config, RobotSpec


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


class RobotStack:
    """One robot's full stack in the E5 loop."""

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
