"""What the plant node and a controller node do at each slot (:mod:`da3c_opt.runtime.node`
gives the timing and liveness model).

Both build the run with :func:`da3c_opt.team.setup.build_setup` from the same scenario, so the
plant integrates the same true object as ``da3c sim`` and each controller is the
:class:`~da3c_opt.control.AdaptiveController` the scenario configures (its adaptation law
included); a node keeps only its own part of the setup.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime import codec
from da3c_opt.runtime.node import Endpoint
from da3c_opt.runtime.own_arm import OwnArm, PlantArms
from da3c_opt.team.logs import TeamLogs, apply_due_events
from da3c_opt.team.scenario import Scenario
from da3c_opt.team.setup import TeamSetup, build_setup

#: the numbers of the force payload (codec): F_nominal, F_bar, F_applied, ΔF, ẋ_o*, F_max
_F_NOM, _F_BAR, _F_APP, _F_DEF, _X_REF, _F_MAX, _FLAGS = (
    slice(1, 3),
    slice(3, 5),
    slice(5, 7),
    slice(7, 9),
    slice(9, 12),
    slice(12, 14),
    14,
)


def runtime_setup(sc: Scenario, duration: float, optimise: bool = False) -> TeamSetup:
    """The run of ``sc`` the nodes share (DA3C, the scenario's saturation and bus; with arms,
    ``optimise``: the null-space manipulability optimisation, as ``da3c sim e3``).

    Raises:
        InvalidInputError: the polytope saturation (the runtime sends per-axis limits), arms
            that are not of :data:`~da3c_opt.runtime.codec.ARM_JOINTS` joints.
    """
    if sc.controller.saturation != "box":
        raise InvalidInputError("scenario", "a team with box saturation (e.g. e2, e3)", sc.name)
    if sc.arms is not None:
        from da3c_opt.robots import load

        for m in sc.arms.models:
            if load(m).n != codec.ARM_JOINTS:
                raise InvalidInputError("arms.models", f"arms of {codec.ARM_JOINTS} joints", m)
    return build_setup(sc, "aware", duration=duration, optimise=optimise)


class PlantRole:
    """The true object: publishes the state of each slot, integrates under the latest forces of
    the robots that are on, logs the step in the format of ``da3c sim`` (:class:`TeamLogs`).

    With arms (:mod:`da3c_opt.runtime.own_arm`) it also holds the arms' joints: it sends one
    snapshot of the object and every arm's joints instead of the state (``arm_states``),
    integrates the joints under the robots' commands and logs q and the τ the robots report.
    A dead robot's arm is moved without the null-space optimisation (that is its controller's
    choice), so the plant's setup never optimises."""

    def __init__(
        self, sc: Scenario, duration: float, optimise: bool = False, engine: str = "auto"
    ) -> None:
        self.setup = s = runtime_setup(sc, duration)
        K = sc.n_robots
        self.logs = TeamLogs.allocate(s.N, K)
        self.ev_i = 0
        self.scale = np.ones(K)
        self.on = np.ones(K, dtype=bool)
        self.was_alive = np.zeros(K, dtype=bool)
        self.lost = np.zeros(K, dtype=bool)
        self.last_ref = np.tile(s.xdot0, (K, 1))
        self.last_F_max = s.F_lim0.copy()
        self.events: list[dict[str, Any]] = []
        # a dead robot's arm: its sample compiled as the robots' (``engine="auto"``)
        self.arms = None if s.arms is None else PlantArms(s, compiled=engine == "auto")
        self.kind = "force" if self.arms is None else "force_arm"
        self.q = self.tau = None
        if self.arms is not None:
            n = codec.ARM_JOINTS
            self.q, self.tau = np.empty((s.N, K, n)), np.empty((s.N, K, n))

    def _liveness(self, j: int, alive: bool, t: float) -> None:
        """Log ``peer_lost`` / ``peer_rejoined`` of robot j when its liveness changes."""
        if alive != self.was_alive[j] and (alive or self.was_alive[j]):
            if not alive or self.lost[j]:
                kind = "peer_rejoined" if alive else "peer_lost"
                name = self.setup.names[j]
                self.events.append({"t": t, "kind": kind, "node": name, "by": "plant"})
            self.lost[j] |= not alive
            self.was_alive[j] = alive

    def _publish(self, ep: Endpoint, t: float) -> None:
        plant, arms = self.setup.plant, self.arms
        if arms is None:
            ep.send("state", [t, *plant.pose.tolist(), *plant.xdot.tolist()])
            return
        ep.send("arm_states", arms.snapshot(t, plant.pose, plant.xdot))

    def step(self, ep: Endpoint, k: int) -> None:
        s, arms = self.setup, self.arms
        dt, plant, logs = s.dt, s.plant, self.logs
        t = k * dt
        self.ev_i = apply_due_events(
            s.scenario.events, self.ev_i, t, plant, s.names, self.scale, self.on
        )
        self._publish(ep, t)
        F = np.zeros((len(s.names), 2))
        now = time.monotonic()
        for j in range(len(s.names)):
            m = ep.inbox.get(self.kind, j)
            alive = m is not None and ep.inbox.alive(j, now)
            self._liveness(j, alive, t)
            if arms is not None and self.q is not None and self.tau is not None:
                if alive and m is not None:
                    arms.command(j, m.values)
                else:
                    arms.follow(j, t, plant.pose, plant.xdot, dt)
                self.q[k, j], self.tau[k, j] = arms.arms.q[j], arms.tau[j]
            if not alive or m is None or not int(m.values[_FLAGS]) & 2:  # off
                logs.active[k, j] = False
                logs.xdot_ref[k, j] = self.last_ref[j]
                logs.F_max[k, j] = self.last_F_max[j]
                continue
            v = m.values
            logs.F_nominal[k, j] = v[_F_NOM]
            logs.F_bar[k, j] = v[_F_BAR]
            logs.F_applied[k, j] = F[j] = v[_F_APP]
            logs.deficiency[k, j] = v[_F_DEF]
            logs.xdot_ref[k, j] = self.last_ref[j] = v[_X_REF]
            logs.F_max[k, j] = self.last_F_max[j] = v[_F_MAX]
            logs.sent[k, j] = bool(int(v[_FLAGS]) & 1)
        logs.pose[k] = plant.pose
        logs.xdot[k] = plant.xdot
        plant.step(F, dt)
        if arms is not None:
            arms.advance(dt)


class ControllerRole:
    """Robot ``index``'s controller on its own clock (module docstring of
    :mod:`da3c_opt.runtime.node`).

    The per-step path is the controller's own (:meth:`AdaptiveController.compute` and
    :meth:`~AdaptiveController.advance`, the kernels ``da3c sim`` runs) on an observation built
    with ``Observation._trusted``, as the team loop builds it: the measured velocity comes off
    the network already checked (finite, 3 values) by :func:`~da3c_opt.runtime.codec.decode`,
    the reference input and the limits from the validated scenario.

    ``rejoin``: a restarted robot; its controller is re-initialised at its first slot (initial
    gains, reference state = the latest measured object velocity), not restored.

    ``engine``: ``auto`` runs the same step compiled (:class:`~da3c_opt.runtime.compiled_robot.
    CompiledRobot`; a node's whole step 3.6–4.7× less CPU, ``benchmarks/runtime_node_step.py``)
    where it covers the controller, else the Python step, and with an arm its sample compiled
    (:mod:`da3c_opt.runtime.own_arm`); :attr:`engine` says which controller step ran, with the
    reason when it is the Python one; ``python``: always the Python steps.

    A controller that faults is a robot that dies: when its arm's capability has no solution
    (the bias beyond τmax, on a robot so late that its arm's motion jerks) or its gains diverge,
    :meth:`step` records a ``fault`` event (:attr:`events`) and returns False, and the node
    ends its loop and publishes nothing more; the plant and the other robots see it go silent
    and take it off, as after a kill (the in-process simulator stops the run there instead).
    """

    def __init__(
        self,
        sc: Scenario,
        duration: float,
        index: int,
        rejoin: bool = False,
        optimise: bool = False,
        engine: str = "auto",
    ) -> None:
        from da3c_opt.runtime.compiled_robot import CompiledRobot, reason

        self.setup = runtime_setup(sc, duration, optimise)
        if not 0 <= index < sc.n_robots:
            raise InvalidInputError("index", f"a robot index in [0, {sc.n_robots})", index)
        if engine not in ("auto", "python"):
            raise InvalidInputError("engine", "'auto' or 'python'", engine)
        self.j = index
        self.ctrl = self.setup.controllers[index]
        why = "asked" if engine == "python" else reason(self.ctrl, sc.controller.saturation)
        self.fast = None if why is not None else CompiledRobot(self.ctrl, self.setup.dt)
        self.engine = "compiled" if why is None else f"python ({why})"
        self.arm = (
            None
            if self.setup.arms is None
            else OwnArm(self.setup, index, compiled=engine == "auto")
        )
        self.rejoin = rejoin
        self.first = True
        self.ev_i = 0
        K = sc.n_robots
        self.scale = np.ones(K)
        self.on = np.ones(K, dtype=bool)
        self.F_max = self.setup.F_lim0[index].copy()
        self._events = self.setup.scenario.events
        self.events: list[dict[str, Any]] = []

    def _state(self, ep: Endpoint) -> tuple[float, FloatArray, FloatArray, FloatArray | None]:
        """The time [s], object pose and velocity (3,) each of the latest snapshot (the
        initial ones before any) and, with an arm, its joints q from it (None before any)."""
        if self.arm is None:
            m = ep.inbox.get("state", codec.PLANT_ID)
        else:
            m = ep.inbox.get("arm_states", codec.PLANT_ID)
        if m is None:
            return 0.0, self.setup.plant.pose, self.setup.xdot0, None
        v = m.values
        q = None
        if self.arm is not None:
            o = 7 + codec.ARM_JOINTS * self.j
            q = np.array(v[o : o + codec.ARM_JOINTS])
        return v[0], np.array(v[1:4]), np.array(v[4:7]), q

    def _events_due(self, t: float) -> None:
        s, j = self.setup, self.j
        self.ev_i = apply_due_events(
            self._events, self.ev_i, t, s.plant, s.names, self.scale, self.on
        )
        self.F_max = s.F_lim0[j] * self.scale[j]

    def _received(self, ep: Endpoint) -> tuple[Any, ...]:
        """The deficiency messages of the other robots polled since the last step."""
        from da3c_opt.control import DeficiencyMessage

        names, j = self.setup.names, self.j
        out = []
        for m in ep.inbox.take_deficiency():
            if m.sender < len(names) and m.sender != j:
                t, wrench, dF = codec.deficiency_parts(m)
                out.append(
                    DeficiencyMessage(
                        sender=names[m.sender],
                        t=t,
                        deficiency=np.array(dF),
                        wrench=np.array(wrench),
                    )
                )
        return tuple(out)

    def step(self, ep: Endpoint, k: int) -> bool:
        """Slot k (class docstring); False: the controller faulted, the node stops."""
        from da3c_opt.errors import DivergenceError, InfeasibleError, UnboundedError

        try:
            self._step(ep, k)
        except (InfeasibleError, UnboundedError, DivergenceError) as exc:
            why = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            name = self.setup.names[self.j]
            self.events.append({"t": k * self.setup.dt, "kind": "fault", "node": name, "why": why})
            return False
        return True

    def _step(self, ep: Endpoint, k: int) -> None:
        from da3c_opt.control import Observation

        s, j, arm = self.setup, self.j, self.arm
        dt, t = s.dt, k * s.dt
        if self.ev_i < len(self._events) and self._events[self.ev_i].t <= t + 1e-12:
            self._events_due(t)
        t_snap, pose, xo, q = self._state(ep)
        if self.first and self.rejoin:
            if self.fast is not None:
                self.fast.reset(xo)
            else:
                self.ctrl.reset(xdot0=xo)
        self.first = False
        F_max = self.F_max
        if arm is not None:
            F_max = arm.at(q, t_snap, pose, xo, dt).F_kmax * self.scale[j]
        if not self.on[j]:
            self._send_force(ep, [t] + [0.0] * 14, np.zeros(2))
            return
        if self.fast is not None:
            self._fast_step(ep, k, t, xo, F_max.tolist())
            return
        obs = Observation._trusted(t=t, xdot_o=xo, F_ref=s.ref.F_ref[k], F_max=F_max)
        out = self.ctrl.compute(obs, dt)
        saturated = out.message is not None
        wrench = out.deficiency_wrench.tolist() if saturated else None
        values = force_values(t, out, F_max.tolist(), 3.0 if saturated else 2.0)
        self._send_force(ep, values, out.F_applied, wrench)
        self.ctrl.advance(out, self._received(ep), dt)

    def _fast_step(
        self, ep: Endpoint, k: int, t: float, xo: FloatArray, F_max: list[float]
    ) -> None:
        """Slot k on the compiled step: the received terms summed in message order, as
        :func:`~da3c_opt.control.message_age.receive` adds them under the ``paper`` use."""
        assert self.fast is not None
        n, j = len(self.setup.names), self.j
        rx, age = [0.0, 0.0, 0.0], 0.0
        for m in ep.inbox.take_deficiency():
            if m.sender < n and m.sender != j:
                t_m, w, _ = codec.deficiency_parts(m)
                rx = [rx[0] + w[0], rx[1] + w[1], rx[2] + w[2]]
                age = max(age, t - t_m)
        row = self.fast.step(k, xo, self.setup.ref.F_ref[k], F_max, rx, age)
        saturated = row[11] != 0.0
        values = [t, *row[3:11], *row[0:3], *F_max, 3.0 if saturated else 2.0]
        self._send_force(ep, values, np.array(row[7:9]), row[13:16] if saturated else None)

    def _send_force(
        self,
        ep: Endpoint,
        values: list[float],
        F_applied: FloatArray,
        wrench: list[float] | None = None,
    ) -> None:
        """The step's one message: the force (with an arm, its q̇ and τ appended and the arm
        advanced); saturated (``wrench``: K_fkᵀ ΔF_k (3)), the merged kind on the deficiency
        topic, which the plant and the other robots read."""
        arm = self.arm
        if arm is not None:
            tau = arm.torque(F_applied)
            values = [*values, *arm.sample.dq.tolist(), *tau.tolist()]
            arm.advance(self.setup.dt)
        kind = "force" if arm is None else "force_arm"
        if wrench is None:
            ep.send(kind, values)
        else:
            ep.send(f"{kind}_deficiency", [*values, *wrench])


def force_values(t: float, out: Any, F_max: list[float], flags: float) -> list[float]:
    """The force payload (codec) of a :class:`~da3c_opt.control.ControlOutput`."""
    return [
        t,
        *out.F_nominal.tolist(),
        *out.F_bar.tolist(),
        *out.F_applied.tolist(),
        *out.deficiency.tolist(),
        *out.xdot_ref.tolist(),
        *F_max,
        flags,
    ]


__all__ = ["ControllerRole", "PlantRole", "force_values", "runtime_setup"]
