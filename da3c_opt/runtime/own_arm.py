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

Per-step cost. A robot's F_kmax is the closed form of the generated engine
(:func:`da3c_opt.symbolic.arm_capability.capability_function`, evaluated by CasADi, ≈ 30 µs)
instead of the capability functions' validating path (≈ 230 µs), equal to it to rounding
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
from da3c_opt.team.setup import TeamSetup


class OwnArm:
    """Robot ``j``'s arm in its node: sampled at each step from the plant's snapshot (its own
    initial posture before the first one). A node that starts at t = 0 uses the sample
    :func:`~da3c_opt.team.setup.build_setup` took at the initial state, as ``da3c sim`` does
    (sampling it again would start the null-space schedule one evaluation later)."""

    def __init__(self, setup: TeamSetup, j: int) -> None:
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
        self._cap_in = np.zeros(self._capability.nnz_in(0))
        self._cap_in[3 * n :] = self._tau_max
        self._cap_out = np.zeros(self._capability.nnz_out(0))
        buf, self._cap_eval = self._capability.buffer()
        buf.set_arg(0, self._cap_in.data)
        buf.set_res(0, self._cap_out.data)
        self._cap_buf = buf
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


class PlantArms:
    """The joints of every arm in the plant node (module docstring)."""

    def __init__(self, setup: TeamSetup) -> None:
        arms = setup.arms
        assert arms is not None and setup.samples is not None
        self.arms = arms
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
        s = self.arms.sample(pose, xdot, dt, only=j, capability=False, since=since)[0]
        self.dq[j], self.tau[j] = s.dq, s.bias

    def advance(self, dt: float) -> None:
        """q ← q + q̇ dt of every arm under the latest commands."""
        for j in range(len(self.arms.q)):
            self.arms.q[j] = self.arms.q[j] + self.dq[j] * dt
            self.arms.dq_prev[j] = self.dq[j].copy()


__all__ = ["OwnArm", "PlantArms"]
