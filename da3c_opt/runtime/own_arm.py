"""The arms of E3 in the runtime: the plant moves the joints, each robot's node commands its own.

Each arm of :class:`~da3c_opt.team.arms.PlanarArmTeam` depends only on its own joints and the
object's state (pose, ẋ_o). Split as on hardware:

- the **plant** holds the joints (the arm's physics: the gripper stays on the grasp point) and
  integrates q ← q + q̇ dt under the latest joint-velocity command of each robot (zero-order
  hold, as the forces); it publishes one snapshot of the same slot, object state and every
  arm's q (``arm_states`` on ``da3c/<team>/plant/state``: the arms' encoders, one publication
  per step), of which each robot reads its own arm's;
- each **robot** computes from its snapshot, with the code of ``da3c sim``
  (:meth:`~da3c_opt.team.arms.PlanarArmTeam.sample` of that one arm), its joint-velocity
  command (the grasp point's velocity through J⁺, plus the null-space term of
  ``eqn:null_space_geometry_tracking`` when optimising), its bias torque
  (``eqn:dynamics_constraint``), its per-axis limit F_kmax (Appendix A) and, after its
  controller, τ = bias + Jᵀ F_applied; it sends q̇ and τ with its force (``force_arm``).

A robot the plant does not hear has its arm moved by the plant with the same law (and its
torque logged as the bias alone), as ``da3c sim`` keeps a switched-off robot's arm on the
object; a restarted robot reads its joints from the plant like any other step.

Per-step cost. With ``compiled`` (the robot nodes' default) a robot's sample is one call of
generated C: the arm's motion as the generated team engine computes it
(:func:`da3c_opt.symbolic.arm_step.arm_motion`: kinematics, J⁺ command, the null-space term
on the schedule of :meth:`~da3c_opt.team.arms.PlanarArmTeam.null_space_term`, evaluated by the
engine's compiled twin (:mod:`da3c_opt.symbolic.arm_nullspace`), q̈ over the time since the
previous snapshot, the bias by RNEA) and F_kmax's closed form
(:func:`da3c_opt.symbolic.arm_capability.box_limits`). Otherwise the sample is
:meth:`~da3c_opt.team.arms.PlanarArmTeam.sample`'s and F_kmax the same closed form called alone
(:func:`~da3c_opt.symbolic.arm_capability.capability_function`) instead of the capability
functions' validating path (≈ 230 µs). Both are equal to the validating path to rounding
(``tests/test_runtime_own_arm.py``); where the closed form says infeasible (the bias beyond
τmax, an unbounded box) the Python path runs and raises its own error.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime.codec import ARM_JOINTS
from da3c_opt.symbolic.arm_capability import capability_function
from da3c_opt.team.arms import ArmSample
from da3c_opt.team.generated import _Evaluator
from da3c_opt.team.setup import TeamSetup


class OwnArm:
    """Robot ``j``'s arm in its node: sampled at each step from the plant's snapshot (its own
    initial posture before the first one). A node that starts at t = 0 uses the sample
    :func:`~da3c_opt.team.setup.build_setup` took at the initial state, as ``da3c sim`` does
    (sampling it again would start the null-space schedule one evaluation later)."""

    def __init__(self, setup: TeamSetup, j: int, compiled: bool = False) -> None:
        arms = setup.arms
        if arms is None or setup.samples is None:
            raise InvalidInputError("scenario", "a team with arms", setup.scenario.name)
        n = arms.robots[j].n
        if n != ARM_JOINTS:
            raise InvalidInputError("arms.models", f"arms of {ARM_JOINTS} joints", n)
        self.arms, self.j = arms, j
        self.sample: Any = setup.samples[j]
        self._capability = capability_function(n, arms.spec.capability_aspect)
        self._tau_max = arms.robots[j].tau_max
        # the closed form called through preallocated buffers: input [vec(J) (column-major),
        # bias, τmax], output [F_kmax (2), feasible]
        self._cap = _Evaluator.of(self._capability)
        (self._cap_in,), (self._cap_out,) = self._cap.ins, self._cap.outs
        self._cap_in[3 * n :] = self._tau_max
        self._cap_eval = self._cap.trigger
        self._fast = _CompiledSample(arms, j) if compiled else None
        self._t: float | None = None
        self._first = True
        self._fresh = True

    def at(
        self, q: FloatArray | None, t: float, pose: FloatArray, xdot: FloatArray, dt: float
    ) -> Any:
        """The arm's :class:`~da3c_opt.team.arms.ArmSample` with joints ``q`` (n,) [rad] (None:
        its own) at object ``pose`` and ``xdot`` (3,) [m, m, rad; m/s, m/s, rad/s] of the
        snapshot of time ``t`` [s]. A snapshot already used gives the same sample (no new
        measurement, the same command); q̈ is the difference of q̇ over the time since the
        previous snapshot, so a robot that missed snapshots (late, starved of CPU) gets the
        mean q̈, not q̇'s jump over one dt."""
        first, self._first = self._first, False
        if first and t == 0.0:  # the initial state: the setup's own first sample
            self._t, self._fresh = t, True
            return self.sample
        self._fresh = first or t != self._t
        if not self._fresh:
            return self.sample
        if q is not None:
            self.arms.q[self.j] = q
        since = None if self._t is None else max(dt, t - self._t)
        self._t = t
        if self._fast is not None:
            self.sample = self._fast.sample(pose, xdot, dt, since)
            return self.sample
        s = self.arms.sample(pose, xdot, dt, only=self.j, capability=False, since=since)[0]
        self.sample = dataclasses.replace(s, F_kmax=self.f_kmax(s.J, s.bias))
        return self.sample

    def f_kmax(self, J: FloatArray, bias: FloatArray) -> FloatArray:
        """(2,) [N] the arm's per-axis limit F_kmax at task Jacobian J (2, n) and bias (n,)
        (Appendix A; module docstring: per-step cost)."""
        v, n = self._cap_in, bias.shape[0]
        v[: 2 * n] = J.ravel(order="F")
        v[2 * n : 3 * n] = bias
        self._cap_eval()
        out = self._cap_out
        if out[2] != 1.0:  # infeasible: the validating path raises its own error
            F: FloatArray = self.arms._capability(J, self._tau_max, bias)
            return F
        return out[:2].copy()

    def torque(self, F_applied: FloatArray) -> FloatArray:
        """(n,) [N m] τ = bias + Jᵀ F_applied of the current sample."""
        s = self.sample
        tau: FloatArray = s.bias + s.J.T @ F_applied
        return tau

    def advance(self, dt: float) -> None:
        """The arm past this step: its q̇ is the previous one of the next q̈ and the null-space
        schedule moves on; q stays what the plant sent (the plant integrates the joints, so
        a robot that has no snapshot yet keeps the initial posture and object state)."""
        if not self._fresh:
            return
        q = self.arms.q[self.j]
        self.arms.advance([self.sample], dt, only=self.j)
        self.arms.q[self.j] = q


class _CompiledSample:
    """Arm j's :class:`~da3c_opt.team.arms.ArmSample` with F_kmax in one call of generated C
    (module docstring: per-step cost). Input [q, q̇_prev, pose, ẋ_o, z, first, since, grasp,
    base, K_p, λ, τmax], output [q̇, q̈, bias, vec(J) (column-major), ee_error, F_kmax,
    feasible]."""

    def __init__(self, arms: Any, j: int) -> None:
        import casadi as ca

        from da3c_opt.symbolic.arm_capability import box_limits
        from da3c_opt.symbolic.arm_step import arm_motion
        from da3c_opt.symbolic.codegen import compile_function

        model, n = arms.spec.models[j], arms.robots[j].n
        v = ca.SX.sym("v", 4 * n + 14)
        q, prev, obj, z = (
            v[0:n],
            v[n : 2 * n],
            [v[2 * n + i] for i in range(6)],
            v[2 * n + 6 : 3 * n + 6],
        )
        o = 3 * n + 6
        first, since, grasp, base = v[o], v[o + 1], v[o + 2 : o + 4], v[o + 4 : o + 6]
        gains, tau = (v[o + 6], v[o + 7]), v[o + 8 : o + 8 + n]
        m = arm_motion(model, q, prev, obj, grasp, base, gains, z, first > 0.5, since)
        bias = m["bias"]
        F, ok = box_limits(
            m["J"],
            [tau[i] for i in range(n)],
            [bias[i] for i in range(n)],
            arms.spec.capability_aspect,
        )
        out = ca.vertcat(m["dq"], m["ddq"], bias, ca.vec(m["J"]), *m["ee_err"], *F, ok)
        f = compile_function(
            ca.Function(f"da3c_own_arm_{model}_{arms.spec.capability_aspect}", [v], [out])
        )
        self._ev = _Evaluator.of(f)
        (self._in,), (self._out,) = self._ev.ins, self._ev.outs
        self._eval = self._ev.trigger
        self._in[o + 2 : o + 4] = arms.grasp[j]
        self._in[o + 4 : o + 6] = arms.bases[j]
        self._in[o + 6], self._in[o + 7] = arms.spec.position_gain, arms.spec.damping
        self._in[o + 8 :] = arms.robots[j].tau_max
        self.arms, self.j, self.n, self._o = arms, j, n, o
        self._ns = None
        if arms.optimise:  # the null-space term's twin (symbolic.arm_nullspace), compiled
            from da3c_opt.symbolic.arm_step import arm_functions

            # (q, τmax, λ, K_M) -> (q̇_N, ok)
            self._ns = _Evaluator.of(compile_function(arm_functions(model)[3]))
            self._ns_in, self._ns_out = self._ns.ins, self._ns.outs
            self._ns_in[1][:] = arms.robots[j].tau_max
            self._ns_in[2][0], self._ns_in[3][0] = arms.spec.damping, arms.spec.manipulability_gain
            self._ns_eval = self._ns.trigger

    def _null_space(self, q: FloatArray) -> FloatArray:
        """The null-space term at q (n,) [rad/s], compiled; where its twin says it is not
        finite, the Python path's (which raises its own error)."""
        self._ns_in[0][:] = q
        self._ns_eval()
        z = self._ns_out[0]
        if self._ns_out[1][0] != 1.0 or not np.isfinite(z).all():
            arms = self.arms
            return arms._null_space(arms.robots[self.j], q, np.zeros(2))
        return z.copy()

    def sample(
        self,
        pose: FloatArray,
        xdot: FloatArray,
        dt: float,
        since: float | None,
        capability: bool = True,
    ) -> Any:
        """The sample at object ``pose``, ``xdot`` (3,) with the arm's current q (the plant's);
        ``capability=False``: F_kmax left zero and never raises (as ``PlanarArmTeam.sample``)."""
        arms, j, n, o, v = self.arms, self.j, self.n, self._o, self._in
        q = arms.q[j]
        z = arms.null_space_term(j, q, dt, None if self._ns is None else self._null_space)
        prev = arms.dq_prev[j]
        v[0:n] = q
        v[n : 2 * n] = 0.0 if prev is None else prev
        v[2 * n : 2 * n + 3] = pose
        v[2 * n + 3 : 2 * n + 6] = xdot
        v[2 * n + 6 : o] = 0.0 if z is None else z
        v[o] = 1.0 if prev is None else 0.0
        v[o + 1] = since or dt
        self._eval()
        out = self._out.copy()
        J = out[3 * n : 5 * n].reshape(n, 2).T
        bias = out[2 * n : 3 * n]
        tau_max = arms.robots[j].tau_max
        F = out[5 * n + 2 : 5 * n + 4] if capability else np.zeros(2)
        if capability and out[5 * n + 4] != 1.0:  # infeasible: the validating path raises
            F = arms._capability(J, tau_max, bias)
        return ArmSample(
            q=q.copy(),
            dq=out[0:n],
            ddq=out[n : 2 * n],
            bias=bias,
            J=J,
            F_kmax=F,
            ee_error=out[5 * n : 5 * n + 2],
            tau_max=tau_max,
        )


class PlantArms:
    """The joints of every arm in the plant node (module docstring)."""

    def __init__(self, setup: TeamSetup, compiled: bool = False) -> None:
        arms = setup.arms
        assert arms is not None and setup.samples is not None
        self.arms = arms
        #: per arm, its sample compiled (``compiled``; :class:`OwnArm`'s), for :meth:`follow`
        self._fast = [_CompiledSample(arms, j) for j in range(len(arms.q))] if compiled else None
        self.dq = np.array([s.dq for s in setup.samples])
        self.tau = np.array([s.bias for s in setup.samples])
        self.t = np.zeros(len(setup.samples))  # [s] of each arm's latest q̇

    def snapshot(self, t: float, pose: FloatArray, xdot: FloatArray) -> list[float]:
        """The ``arm_states`` payload at slot time t [s]: object pose, ẋ_o, every arm's q."""
        return [t, *pose.tolist(), *xdot.tolist(), *(x for q in self.arms.q for x in q.tolist())]

    def command(self, j: int, values: Any) -> None:
        """Robot j's q̇ and τ from its ``force_arm`` payload."""
        self.t[j] = values[0]
        self.dq[j] = values[15 : 15 + ARM_JOINTS]
        self.tau[j] = values[15 + ARM_JOINTS : 15 + 2 * ARM_JOINTS]

    def follow(self, j: int, t: float, pose: FloatArray, xdot: FloatArray, dt: float) -> None:
        """Robot j not heard at slot time t [s]: its arm moved by the plant with the same law
        (no capability: nobody uses it), τ = the bias; q̈ over the time since robot j's last
        command at the first such slot."""
        since = max(dt, t - self.t[j])
        self.t[j] = t
        if self._fast is not None:
            s = self._fast[j].sample(pose, xdot, dt, since, capability=False)
        else:
            s = self.arms.sample(pose, xdot, dt, only=j, capability=False, since=since)[0]
        self.dq[j], self.tau[j] = s.dq, s.bias

    def advance(self, dt: float) -> None:
        """q ← q + q̇ dt of every arm under the latest commands."""
        for j in range(len(self.arms.q)):
            self.arms.q[j] = self.arms.q[j] + self.dq[j] * dt
            self.arms.dq_prev[j] = self.dq[j].copy()


__all__ = ["OwnArm", "PlantArms"]
