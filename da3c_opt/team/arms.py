"""Planar arms holding the object (E3, E4): kinematics following the grasp points and capability.

Each arm k has its base at b_k (world, [m]) and its end effector rigidly on the object's grasp
point p_k = p_o + R(θ) r_k. Its motion is kinematic (the paper's arms are ideal torque sources
under computed torque, ``eqn:manipulator dynamics``): every step

    ẋ_k = v_o + ω × R r_k + K_p (p_k − x_ee)            (grasp-point velocity + drift feedback)
    q̇ = J⁺ ẋ_k                                            without optimisation
    q̇ = nullspace_tracking_velocity(robot, q, ẋ_k, M_t)   with optimisation
                                 (``eqn:null_space_geometry_tracking``)
    q̈ = (q̇ − q̇_prev) / dt,   bias = H q̈ + C q̇ + G       (``eqn:dynamics_constraint``)

The null-space term (the second term of ``eqn:null_space_geometry_tracking``, from
:func:`~da3c_opt.manipulability.tracking.nullspace_tracking_velocity` with zero task velocity) is
recomputed every ``null_space_period`` steps and interpolated linearly between the last two
evaluations (a first-order hold one period late, so q̈ has no jumps), re-projected onto the
current null space (I − J⁺J) at every step, and ramped in over the first second. The ellipsoid
changes slowly (K_M ≈ 0.1 1/s) while one evaluation costs ≈ 0.6 ms, so this multi-rate scheme
keeps the task exact at every step and the run fast.

The hold needs the term to be slow in q as well, and the damping of (𝒥N)^† decides that. Where
𝒥N (the force-manipulability Jacobian on the null space) is nearly rank-deficient and the
spherical target is out of reach, the pseudo-inverse's gain σ/(σ² + λ²) and its sensitivity
~1/λ² give the law a local rate L = ‖∂z/∂q‖ of 100–400 1/s with the tracking module's default
relative damping 0.05. Held for P dt = 20 ms and applied one period late such a mode is
unstable: the term chattered at up to 5 rad/s, q̈ and the bias followed, and E3 (tuned, with
optimisation) stopped at t = 216 s with the bias beyond τmax. Evaluating the stiff term at
every step would not help: its q̈ ≈ L q̇ is large too (``docs/evaluation.md``). The arms
therefore use the relative damping ``MANIP_DAMPING`` = 0.2: on the postures of that run it
keeps L below 14 1/s (L P dt < 0.3; 0.1 leaves 10–18 % of them above 25 1/s), so the held term
stays on the exact law.

The per-axis force limit F_kmax (Appendix A) is the largest box inside the arm's force polytope
in its current configuration and motion (:func:`da3c_opt.capability.max_box` with the bias). The
box's aspect: ``"polytope"`` (default) uses the polytope's own per-axis reach
w_j = min(F_max along +e_j, along −e_j) (:func:`max_force_along_batch`), so an arm that is weak
along y gets a smaller y limit; ``"cube"`` uses equal half-widths. Any force in the box is
feasible: τ = bias + Jᵀ F stays within ±τ_max, which the simulator logs and the tests check.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.capability import max_box
from da3c_opt.capability.closed_form import max_force_along_batch
from da3c_opt.errors import InvalidInputError
from da3c_opt.linalg import damped_pinv
from da3c_opt.robots import RobotModel, load
from da3c_opt.robots.ik import position_ik
from da3c_opt.team.scenario import ArmsSpec

_DIRS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


@dataclass(frozen=True)
class ArmSample:
    """One arm at one step: q, q̇, q̈ (n,) [rad, rad/s, rad/s²], bias (n,) [N m], task
    Jacobian (2, n), F_kmax (2,) [N], end-effector position error (2,) [m], τmax (n,) [N m]."""

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    bias: FloatArray
    J: FloatArray
    F_kmax: FloatArray
    ee_error: FloatArray
    tau_max: FloatArray


class PlanarArmTeam:
    """The arms of an E3/E4 scenario, following the object kinematically."""

    #: [s] the null-space term is ramped in linearly over this time (no torque jump at t = 0)
    RAMP = 1.0
    #: [-] relative damping of (𝒥N)^† in the null-space term (module docstring: keeps its local
    #: rate well below 1 / (null_space_period dt))
    MANIP_DAMPING = 0.2

    def __init__(
        self,
        spec: ArmsSpec,
        grasp_points: FloatArray,  # (K, 2) [m] object frame
        pose0: FloatArray,  # (3,) object pose [m, m, rad]
        optimise: bool,
    ) -> None:
        self.spec = spec
        self.optimise = bool(optimise)
        self.robots: list[RobotModel] = [load(m) for m in spec.models]
        self.grasp = np.asarray(grasp_points, dtype=float)
        self.bases = np.asarray(spec.bases, dtype=float)
        for k, (r, q0) in enumerate(zip(self.robots, spec.q0, strict=True)):
            if q0.shape != (r.n,):
                raise InvalidInputError(f"arms.q0[{k}]", f"shape ({r.n},), got {q0.shape}")
        self.q = [self._ik(k, q0.copy(), pose0) for k, q0 in enumerate(spec.q0)]
        self.dq_prev: list[FloatArray | None] = [None] * len(self.robots)
        self.M_target = np.eye(2)  # nominal task ellipsoid: a sphere (paper Sec. V-A-3)
        self._z_from = [np.zeros(r.n) for r in self.robots]
        self._z_to = [np.zeros(r.n) for r in self.robots]
        self._steps = 0

    @property
    def tau_max(self) -> list[FloatArray]:
        return [r.tau_max for r in self.robots]

    def _targets(self, pose: FloatArray, xdot: FloatArray) -> tuple[FloatArray, FloatArray]:
        c, s = np.cos(pose[2]), np.sin(pose[2])
        g = self.grasp
        r = np.stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]], axis=1)
        p = pose[None, :2] + r
        v = xdot[None, :2] + xdot[2] * np.stack([-r[:, 1], r[:, 0]], axis=1)
        return p, v

    def ee_world(self, k: int, q: FloatArray | None = None) -> FloatArray:
        """(2,) [m] end effector of arm k in the world frame."""
        qq = self.q[k] if q is None else q
        return self.bases[k] + self.robots[k].ee_position(qq)[:2]

    def _ik(self, k: int, q: FloatArray, pose: FloatArray) -> FloatArray:
        p, _ = self._targets(pose, np.zeros(3))
        q, residual = position_ik(
            self.robots[k], p[k], q, rows=(0, 1), offset=self.bases[k], max_iter=200
        )
        if residual > 1e-8:
            raise InvalidInputError(
                f"arms.bases[{k}]", f"a base from which arm {k} reaches its grasp point", residual
            )
        return q

    def sample(
        self,
        pose: FloatArray,
        xdot: FloatArray,
        dt: float,
        only: int | None = None,
        capability: bool = True,
        since: float | None = None,
    ) -> list[ArmSample]:
        """Arm motions and capabilities at the current object state (does not move the arms);
        ``only``: just that arm's (a robot's node that runs its own arm); ``capability=False``:
        the motion and bias only (F_kmax left zero, never raises); ``since``: [s] since the
        previous sample, for q̈ (default dt)."""
        p, v = self._targets(pose, xdot)
        out = []
        for k in range(len(self.robots)) if only is None else (only,):
            robot = self.robots[k]
            q = self.q[k]
            J = robot.task_jacobian(q)
            ee_err = p[k] - self.ee_world(k, q)
            xt = v[k] + self.spec.position_gain * ee_err
            Jp = damped_pinv(J, self.spec.damping)
            dq = Jp @ xt
            z = self.null_space_term(k, q, dt)
            if z is not None:
                dq = dq + z - Jp @ (J @ z)  # re-projected on the current null space
            prev = self.dq_prev[k]
            ddq = np.zeros_like(dq) if prev is None else (dq - prev) / (since or dt)
            bias = robot.bias_torque(q, dq, ddq)
            out.append(
                ArmSample(
                    q=q.copy(),
                    dq=dq,
                    ddq=ddq,
                    bias=bias,
                    J=J,
                    F_kmax=self._capability(J, robot.tau_max, bias) if capability else np.zeros(2),
                    ee_error=ee_err,
                    tau_max=robot.tau_max,
                )
            )
        return out

    def null_space_term(
        self,
        k: int,
        q: FloatArray,
        dt: float,
        evaluate: Callable[[FloatArray], FloatArray] | None = None,
    ) -> FloatArray | None:
        """Arm k's null-space velocity (n,) [rad/s] of this sample with optimisation (None
        without): the term of ``eqn:null_space_geometry_tracking`` (zero task velocity),
        recomputed every ``null_space_period`` samples and blended linearly between two
        evaluations, ramped in over :data:`RAMP` (dt [s], the step). Part of :meth:`sample`
        (it advances the schedule's state on the samples that refresh it). ``evaluate``: q ->
        the term at q, in place of :meth:`_null_space` (a compiled twin)."""
        if not (self.optimise and self.spec.manipulability_gain > 0.0):
            return None
        P = self.spec.null_space_period
        i = self._steps % P
        if i == 0:
            self._z_from[k] = self._z_to[k]
            if evaluate is None:
                self._z_to[k] = self._null_space(self.robots[k], q, np.zeros(2))
            else:
                self._z_to[k] = evaluate(q)
        ramp = min(1.0, self._steps * dt / self.RAMP)  # soft start of the optimisation
        z: FloatArray = ramp * (self._z_from[k] + (i + 1) / P * (self._z_to[k] - self._z_from[k]))
        return z

    def advance(self, samples: list[ArmSample], dt: float, only: int | None = None) -> None:
        """Integrate q ← q + q̇ dt for every arm (explicit Euler); ``only``: ``samples`` is
        that arm's alone (:meth:`sample` with ``only``)."""
        for k, s in zip(range(len(self.robots)) if only is None else (only,), samples, strict=True):
            self.q[k] = s.q + s.dq * dt
            self.dq_prev[k] = s.dq
        self._steps += 1

    def _null_space(self, robot: RobotModel, q: FloatArray, xt: FloatArray) -> FloatArray:
        from da3c_opt.manipulability.tracking import nullspace_tracking_velocity

        return np.asarray(
            nullspace_tracking_velocity(
                robot,
                q,
                xt,
                self.M_target,
                gain=self.spec.manipulability_gain,
                damping=self.spec.damping,
                manip_damping=self.MANIP_DAMPING,
            ),
            dtype=float,
        )

    def _capability(self, J: FloatArray, tau_max: FloatArray, bias: FloatArray) -> FloatArray:
        if self.spec.capability_aspect == "cube":
            return max_box(J, tau_max, bias).half_widths
        mags, _ = max_force_along_batch(np.broadcast_to(J, (4, *J.shape)), tau_max, _DIRS, bias)
        w = np.array([min(mags[0], mags[1]), min(mags[2], mags[3])])
        return max_box(J, tau_max, bias, weights=np.maximum(w, 1e-9)).half_widths
