"""One robot's full stack in the E5 loop (:class:`RobotStack`) and the IK placing it on its
grasp point (:func:`solve_position_ik`).

Per 2 ms step: capability (F_kmax) → DA3C adaptive controller (two-phase: compute and publish,
then advance with the same instant's messages) → motion: computed torque on a desired joint
trajectory with null-space force-manipulability tracking (arms), or admittance (mobile
manipulator).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_spd
from da3c_opt.bullet.world import point_kinematics
from da3c_opt.capability.box import _max_box, max_box
from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.experiments.e5_config import E5Config, RobotSpec
from da3c_opt.geometry.polytopes import torque_bounds
from da3c_opt.linalg import damped_pinv
from da3c_opt.manipulability.tracking import (
    _tracking_velocity_step,
    gain_vector,
    tracking_velocity_step,
)
from da3c_opt.robots.ik import position_ik


def solve_position_ik(
    robot: Any, target: FloatArray, q0: FloatArray, iters: int = 300, tol: float = 1e-9
) -> FloatArray:
    """Joint configuration placing the end effector at ``target`` (3,) (base frame) [m]:
    damped least squares from q0, null space pulled towards q0.

    Raises:
        InvalidInputError: ``grasp``: the point is out of the robot's reach.
    """
    q, err = position_ik(
        robot, target, q0, rows=(0, 1, 2), tol=tol, max_iter=iters, rest_gain=0.05, clip=True
    )
    if err > 1e-6:
        raise InvalidInputError(
            "grasp",
            f"a grasp point within reach of robot {robot.name!r} (IK residual {err:.3g} m)",
            target.tolist(),
        )
    return q


def _da3c_controller(spec: RobotSpec, cfg: E5Config, grasp: FloatArray, n_team: int) -> Any:
    """The robot's DA3C controller: nominal object, gains, adaptation law, δ and box
    saturation of ``cfg``."""
    from da3c_opt.control.adaptive import AdaptiveConfig, AdaptiveController
    from da3c_opt.control.object_model import ObjectParams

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
        aware=cfg.aware,
        adaptation=cfg.adaptation,
    )
    # the grasp point relative to the object's centre, world frame (the object starts
    # unrotated and the reference keeps ω_z = 0)
    return AdaptiveController(spec.label, grasp[:2], nominal, acfg, n_team)


class RobotStack:
    """One robot's full stack in the E5 loop.

    Built from its :class:`RobotSpec`: the robot's own pinocchio model, its PyBullet body (the
    same URDF), its coupling to the object, its DA3C controller on the bus and its robot
    controller (computed torque or admittance). :meth:`attach_log` allocates its time series;
    per step the runner calls :meth:`step` (capability, controller compute + publish, motion
    command), then :meth:`finish` (the controller's second phase with the same instant's
    messages), then :meth:`couple` (the spring-damper force, measured and applied).

    Hot-path notes: validation happens once, at construction (the spec, the configuration, the
    IK); the loop builds its observations with ``Observation._trusted`` and calls the private
    kernels of the validated public functions (``_max_box``, ``_tracking_velocity_step``, the
    robot controllers' and PyBullet robot's ``_command``, ``_step``, ``_apply_torques``,
    ``_position_control``, the coupling's ``apply_at``), one pinocchio ``computeFrameJacobian``
    per configuration (J and the end-effector placement together), the object state as
    PyBullet's floats (:class:`~da3c_opt.bullet.world.ObjectFloats`), 2-D rotations and
    grasp-point kinematics in plain floats, and writes its log rows straight into preallocated
    arrays. ``validated=True`` calls the public functions instead (``Observation(...)``,
    ``max_box``, ``tracking_velocity_step``, ``command``, ``step``, ``apply_torques``,
    ``position_control``, ``SpringDamperCoupling.apply``, :class:`RobotModel`'s kinematics): the
    reference the fast path is tested against (``tests/test_e5_fast.py``: logs within 1e-9).

    :meth:`step` is :meth:`control` (:meth:`sense`, then the controller), the motion law and
    :meth:`log_row`; the compiled engines (:mod:`da3c_opt.bullet.compiled_step`) call
    :meth:`control` or :meth:`sense` and replace the rest by generated code.

    ``arm``: the robot's joint interface when the stack runs apart from the physics (a robot
    node of :mod:`da3c_opt.runtime.roles_e5`): an object with the :class:`PyBulletRobot`
    methods the loop calls (``base_position``, ``base_rotation``, ``to_base``, ``reset``,
    ``read_state``, ``state``, ``_apply_torques``, ``_position_control``). Then ``world`` only
    gives the object's start (``object_state()``) and the stack has no coupling (``couple``,
    ``switch_off`` and ``hold`` belong to the physics side). Default: a PyBulletRobot in
    ``world``.
    """

    def __init__(
        self,
        spec: RobotSpec,
        cfg: E5Config,
        world: Any,
        bus: Any,
        n_team: int,
        validated: bool = False,
        arm: Any = None,
    ) -> None:
        import pinocchio as pin

        from da3c_opt.bullet.coupling import SpringDamperCoupling
        from da3c_opt.bullet.robot import PyBulletRobot
        from da3c_opt.control.adaptive import Observation
        from da3c_opt.control.admittance import AdmittanceController, AdmittanceGains
        from da3c_opt.control.computed_torque import ComputedTorqueController, ComputedTorqueGains
        from da3c_opt.robots import load

        self.spec = spec
        self.cfg = cfg
        self.model = load(spec.robot)
        # the robots touch the object only through the coupling: no collision geometry at all
        # (same dynamics; cheaper physics step), and collisions disabled for good measure
        self.pb: Any = arm
        self.coupling: Any = None  # a stack with its own ``arm`` is not in the physics
        self.grasp = np.array(spec.grasp, dtype=float)
        if arm is None:
            self.pb = PyBulletRobot(
                world.client, self.model, spec.base_position, spec.base_yaw, collision_shapes=False
            )
            self.pb.disable_collisions()
            self.coupling = SpringDamperCoupling(
                world, self.pb, self.grasp, cfg.stiffness, cfg.damping
            )
        self.R = self.pb.base_rotation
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
        self.ctl = _da3c_controller(spec, cfg, self.grasp, n_team)
        self.validated = bool(validated)
        self._observation = Observation if self.validated else Observation._trusted
        self.bus = bus
        self.active = True
        self.F_meas = np.zeros(3)
        self.M_target = np.eye(3)  # nominal task ellipsoid: a sphere (as in E3)
        # validated once for the loop's tracking kernel call (rows x, y, z of the base frame)
        self._track_rows = self.model.rows((0, 1, 2))
        self._track_target = as_spd(self.M_target, "M_target", 3)
        self._track_gain = gain_vector(cfg.manipulability_gain, 6)
        mdl = self.model.model
        self._mdl = mdl
        self._fid = self.model._fid
        self._lwa = pin.LOCAL_WORLD_ALIGNED
        self._frame_jacobian = pin.computeFrameJacobian
        self._rnea = pin.rnea
        self._max_box = _max_box
        # validated once for the loop's max_box kernel: limits ±τmax, a cube (weights 1)
        self._tau_lo, self._tau_hi, _ = torque_bounds(n, self.model.tau_max)
        self._box_w = np.ones(2)
        self._data_q = mdl.createData()
        self._data_d = mdl.createData()
        # (data, the end-effector placement in it): oMf[fid] is a live reference into the
        # data's placements, fetched once (indexing the vector costs more than the kinematics)
        self._at_q = (self._data_q, self._data_q.oMf[self._fid])
        self._at_d = (self._data_d, self._data_d.oMf[self._fid])
        self._data_cap = mdl.createData()
        self._F_kmax: FloatArray | None = None
        #: capability updates whose bias H q̈_d + C q̇ + G exceeded τmax (no force box left)
        self.bias_beyond_limits = 0
        self._dq_null = np.zeros(n)
        self._dq_null_target = np.zeros(n)
        self._out: Any = None  # this step's ControlOutput, between step() and finish()
        # constants of the loop
        self._RT = np.ascontiguousarray(self.R.T)
        self._c = float(self.R[0, 0])  # base yaw: R = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        self._s = float(self.R[1, 0])
        self._base_t = tuple(float(x) for x in self.pb.base_position)
        self._g = tuple(float(x) for x in self.grasp)
        self._tau_max = self.model.tau_max
        self._tau_max_l = self._tau_max.tolist()
        # this step's grasp point (world), reused by couple()
        self._p_g: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._v_g: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._r_g: tuple[float, float] = (0.0, 0.0)
        self._log: dict[str, FloatArray] = {}

    # ---------------------------------------------------------------- logs
    def attach_log(self, steps: int) -> dict[str, FloatArray]:
        """Allocate this robot's time series for ``steps`` steps (the :class:`RobotLog`
        fields) and return them (filled in place by the loop)."""
        T = steps
        self._log = {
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
        L = self._log
        self._L_Fd, self._L_Fn, self._L_Fm = L["F_desired"], L["F_nominal"], L["F_measured"]
        self._L_Fk, self._L_dF, self._L_tr = L["F_kmax"], L["deficiency"], L["torque_ratio"]
        self._L_xr, self._L_je, self._L_on = L["xdot_ref"], L["joint_error"], L["active"]
        return self._log

    # ---------------------------------------------------------------- kinematics
    def _kin(self, at: tuple[Any, Any], q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(J (3, n) world-aligned translation rows, ee position (3,)) in the base frame: one
        ``computeFrameJacobian`` (forward kinematics + the frame's Jacobian) into ``at`` =
        (pinocchio data, its end-effector placement); the validated path asks the
        :class:`RobotModel`'s public methods."""
        if self.validated:
            return self.model.jacobian(q)[:3], self.model.ee_position(q)
        J = self._frame_jacobian(self._mdl, at[0], q, self._fid, self._lwa)
        return J[:3], at[1].translation

    # ---------------------------------------------------------------- per step
    def capability(self, q: FloatArray, dq: FloatArray, J_b: FloatArray) -> FloatArray:
        """Per-axis world (x, y) limit F_kmax [N]: ``max_box`` of the world (x, y) rows with
        the dynamics bias H q̈_d + C q̇ + G, capped at f_max, floored at the controller's
        smallest limit (1 + 1e-6) δ.

        When the bias alone exceeds τmax (an arm behind its desired motion), no force box
        around 0 is left: the robot's capability is 0 and it cannot help along any direction.
        The DA3C controller saturates from F_max − δ on and needs F_max > δ, so a capability
        at or below the margin δ is passed as (1 + 1e-6) δ: the robot then applies at most δ
        (above what it can do by at most δ), and the rest of its nominal force is its
        deficiency, which the teammates take over (Sec. IV). ``bias_beyond_limits`` counts
        these updates."""
        J_w = self.R @ J_b
        try:
            if self.validated:
                bias = self.model.bias_torque(q, dq, self.ddq_d)
                hw = max_box(J_w[:2], self.model.tau_max, bias, weights=self._box_w).half_widths
            else:
                bias = self._rnea(self._mdl, self._data_cap, q, dq, self.ddq_d)  # a new array
                hw = self._max_box(
                    J_w[:2], self._tau_lo, self._tau_hi, bias, self._box_w
                ).half_widths
        except Da3cError:  # bias beyond the limits: no capability left (never NaN)
            self.bias_beyond_limits += 1
            hw = np.zeros(2)
        floor = (1.0 + 1e-6) * self.spec.delta  # the controller's smallest limit [N]
        return np.asarray(np.maximum(np.minimum(hw, self.spec.f_max), floor))

    def step(self, i: int, t: float, obj: Any, xdot_o: FloatArray, F_ref: FloatArray) -> float:
        """First phase of step i at time t [s]: capability (every ``capability_every`` steps),
        the controller's output (published on the bus when saturated), the motion command sent
        to PyBullet; the log row i is written. ``obj`` is the object's state of this step, an
        :class:`~da3c_opt.bullet.world.ObjectFloats` (an ``ObjectState`` on the validated
        path). Returns the torque ratio max_i |τ_i| / τmax_i of the command (admittance: of
        PyBullet's applied torques)."""
        q, dq, tau_applied, J_b, out = self.control(i, t, obj, xdot_o, F_ref, self.ct is not None)
        Fx, Fy = out.F_applied.tolist()
        c, s = self._c, self._s
        F_b = np.array([c * Fx + s * Fy, c * Fy - s * Fx, 0.0])  # Rᵀ (Fx, Fy, 0)
        xr0, xr1, wz = out.xdot_ref.tolist()
        if self.ct is not None:
            assert J_b is not None
            q_target = self.q_d
            # the grasp point's velocity under the modified reference (x, y, ω_z)
            rx, ry = self._r_g
            v_ref = (xr0 - wz * ry, xr1 + wz * rx)
            ratio = self._torque_step(i, q, dq, J_b, self._p_g, v_ref, F_b)
        else:
            q_target = self.adm.q_cmd
            ratio = self._admittance_step(tau_applied, F_b)
        # max_j |q_target,j − q_j| in floats (the NumPy expression's IEEE operations, NaN kept)
        diffs = [abs(a - b) for a, b in zip(q_target.tolist(), q.tolist(), strict=True)]
        self.log_row(i, out, ratio, math.nan if any(d != d for d in diffs) else max(diffs))
        return ratio

    def control(
        self, i: int, t: float, obj: Any, xdot_o: FloatArray, F_ref: FloatArray, need_J: bool
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None, Any]:
        """The part of :meth:`step` before the motion law: :meth:`sense`, then the controller's
        output (published on the bus when saturated). Returns (q, q̇, τ_applied, J(q) (3, n)
        base frame or None, the ``ControlOutput``)."""
        q, dq, tau_applied, J_b = self.sense(i, obj, need_J)
        # two-phase step: every robot computes and publishes first, then each one integrates its
        # reference with the messages of the same instant (:meth:`finish`); the fast path's
        # observation is built from arrays this loop made (float64, right shapes, finite), so
        # it is not validated again
        obs = self._observation(t, xdot_o, F_ref, (), F_max=self._F_kmax)
        out = self.ctl.compute(obs, self.dt)
        if out.message is not None:
            self.bus.publish(out.message)
        self._out = out
        return q, dq, tau_applied, J_b, out

    def sense(
        self, i: int, obj: Any, need_J: bool
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
        """The joint state read, the capability (every ``capability_every`` steps) and this
        step's grasp point (kept for the motion law and :meth:`couple`). Returns (q, q̇,
        τ_applied, J(q) (3, n) base frame or None); J is computed when ``need_J`` or the
        capability is updated."""
        if self.validated:
            js = self.pb.state()
            q, dq, tau_applied = js.q, js.dq, js.tau
        else:
            q, dq, tau_applied = self.pb.read_state()
        update_cap = self._F_kmax is None or i % self.cfg.capability_every == 0
        J_b = self._kin(self._at_q, q)[0] if (need_J or update_cap) else None
        if update_cap:
            assert J_b is not None
            self._F_kmax = self.capability(q, dq, J_b)
        # grasp point: world position p_g = p + R g, velocity v + ω × (R g), and R g
        self._p_g, self._v_g, (rx, ry, _) = self._grasp_kinematics(obj)
        self._r_g = (rx, ry)
        return q, dq, tau_applied, J_b

    def log_row(self, i: int, out: Any, ratio: float, joint_error: float) -> None:
        """Write row i of the log: the controller's output ``out``, the capability, the torque
        ratio and the joint error max_j |q_target,j − q_j| [rad]."""
        self._L_Fd[i] = out.F_applied
        self._L_Fn[i] = out.F_nominal
        self._L_Fk[i] = self._F_kmax
        self._L_dF[i] = out.deficiency
        self._L_tr[i] = ratio
        self._L_xr[i] = out.xdot_ref
        self._L_je[i] = joint_error
        self._L_on[i] = 1.0

    def _grasp_kinematics(self, obj: Any) -> tuple[tuple[float, ...], ...]:
        """(p_g, v_g, R g) of the grasp point as 3-tuples of floats: the floats kernel
        :func:`~da3c_opt.bullet.world.point_kinematics` on the fast path, the public
        ``ObjectState.world_point`` / ``point_velocity`` on the validated one."""
        if self.validated:
            r = (obj.rotation @ self.grasp).tolist()
            p = obj.world_point(self.grasp).tolist()
            return tuple(p), tuple(obj.point_velocity(self.grasp).tolist()), tuple(r)
        return point_kinematics(obj.position, obj.rotation, obj.velocity, obj.omega, self._g)

    def finish(self, t: float) -> None:
        """Second phase of the step: integrate the modified reference model and the adaptive
        laws with the deficiency messages the bus delivers at t."""
        msgs = self.bus.deliver(t, self.spec.label)
        self.ctl.advance(self._out, msgs, self.dt)

    def couple(self, i: int, obj: Any) -> None:
        """Apply this step's coupling force (on the object at the grasp point, its opposite on
        the end effector), remember it as the measured force and log it (row i). Uses the
        grasp point :meth:`step` computed from the same object state ``obj``; a robot that
        was not stepped (switched off, or not yet) recomputes it from ``obj``."""
        cp = self.coupling
        if not cp.enabled:  # a switched-off robot lets go
            self.F_meas = np.zeros(3)
            return  # the log row stays zero
        if self.validated:
            F = cp.apply(obj).force
        else:
            if not self.active or self._L_on[i] == 0.0:
                self._p_g, self._v_g, _ = self._grasp_kinematics(obj)
            F = cp.apply_at(self._p_g, self._v_g)
        self.F_meas = F
        self._L_Fm[i] = F

    def _torque_step(
        self,
        i: int,
        q: FloatArray,
        dq: FloatArray,
        J_b: FloatArray,
        p_g: tuple[float, ...],
        v_ref: tuple[float, float],
        F_b: FloatArray,
    ) -> float:
        """Desired joint trajectory (damped IK on the grasp point + null-space tracking) and
        the computed torque sent to PyBullet; returns the torque ratio."""
        cfg = self.cfg
        J_d, x_d = self._kin(self._at_d, self.q_d)
        # ẋ = Rᵀ v_ref + k (Rᵀ (p_g − base) − x_d), base yaw R: plain floats
        c, s = self._c, self._s
        k = cfg.ik_gain
        vx, vy = v_ref
        b0, b1, b2 = self._base_t
        ex, ey, ez = p_g[0] - b0, p_g[1] - b1, p_g[2] - b2
        d0, d1, d2 = x_d.tolist()
        xdot_task = np.array(
            [
                (c * vx + s * vy) + k * ((c * ex + s * ey) - d0),
                (c * vy - s * vx) + k * ((c * ey - s * ex) - d1),
                0.0 + k * (ez - d2),
            ]
        )
        Jp = damped_pinv(J_d, 1e-3)
        if cfg.manipulability_gain > 0 and i % cfg.manipulability_every == 0:
            self._dq_null_target = self._null_velocity(xdot_task)
        # blend towards the latest null-space velocity over one update period (a jump would
        # put a spike into q̈_d and hence into the computed torque)
        dq_null = self._dq_null
        dq_null += (self._dq_null_target - dq_null) / cfg.manipulability_every
        # J⁺ ẋ + (I − J⁺J) q̇_N = J⁺ (ẋ − J q̇_N) + q̇_N
        dq_new = Jp @ (xdot_task - J_d @ dq_null) + dq_null
        self.ddq_d = (dq_new - self.dq_d) / self.dt
        if self.validated:
            cmd = self.ct.command(q, dq, self.q_d, self.dq_d, self.ddq_d, F_b)
            self.pb.apply_torques(cmd.tau)
        else:
            cmd = self.ct._command(q, dq, self.q_d, self.dq_d, self.ddq_d, F_b, J_b)
            self.pb._apply_torques(cmd.tau)
        self.q_d = self.q_d + self.dt * dq_new
        self.dq_d = dq_new
        return float(cmd.limit_ratio)

    def _null_velocity(self, xdot_task: FloatArray) -> FloatArray:
        """The null-space force-manipulability tracking velocity (n,) at q_d."""
        if self.validated:
            return tracking_velocity_step(
                self.model,
                self.q_d,
                xdot_task,
                self.M_target,
                self.cfg.manipulability_gain,
                1e-3,
                (0, 1, 2),
            ).dq_null
        return _tracking_velocity_step(
            self.model,
            self.q_d,
            xdot_task,
            self._track_target,
            self._track_gain,
            1e-3,
            self._track_rows,
        ).dq_null

    def _admittance_step(self, tau_applied: FloatArray, F_b: FloatArray) -> float:
        RT = self._RT
        if self.validated:
            cmd = self.adm.step(F_b, RT @ self.F_meas, RT @ np.array(self._v_g))
            self.pb.position_control(cmd.q_cmd, cmd.dq_cmd)
            return float((np.abs(tau_applied) / self.model.tau_max).max())
        cmd = self.adm._step(F_b, RT @ self.F_meas, RT @ np.array(self._v_g))
        self.pb._position_control(cmd.q_cmd, cmd.dq_cmd)
        # max_i |τ_i| / τmax_i in floats (same IEEE operations as the NumPy expression)
        return max(abs(a) / b for a, b in zip(tau_applied.tolist(), self._tau_max_l, strict=True))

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
