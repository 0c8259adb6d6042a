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


def runtime_setup(sc: Scenario, duration: float) -> TeamSetup:
    """The run of ``sc`` the nodes share (DA3C, the scenario's saturation and bus).

    Raises:
        InvalidInputError: a scenario with arms or the polytope saturation (the runtime runs the
            numeric team with per-axis limits, E2).
    """
    if sc.arms is not None or sc.controller.saturation != "box":
        raise InvalidInputError(
            "scenario", "a team without arms and with box saturation (e.g. e2)", sc.name
        )
    return build_setup(sc, "aware", duration=duration)


class PlantRole:
    """The true object: publishes the state of each slot, integrates under the latest forces of
    the robots that are on, logs the step in the format of ``da3c sim`` (:class:`TeamLogs`)."""

    def __init__(self, sc: Scenario, duration: float) -> None:
        self.setup = runtime_setup(sc, duration)
        K = sc.n_robots
        self.logs = TeamLogs.allocate(self.setup.N, K)
        self.ev_i = 0
        self.scale = np.ones(K)
        self.on = np.ones(K, dtype=bool)
        self.was_alive = np.zeros(K, dtype=bool)
        self.lost = np.zeros(K, dtype=bool)
        self.last_ref = np.tile(self.setup.xdot0, (K, 1))
        self.events: list[dict[str, Any]] = []

    def step(self, ep: Endpoint, k: int) -> None:
        s = self.setup
        dt, plant, logs = s.dt, s.plant, self.logs
        t = k * dt
        self.ev_i = apply_due_events(
            s.scenario.events, self.ev_i, t, plant, s.names, self.scale, self.on
        )
        ep.send("state", [t, *plant.pose.tolist(), *plant.xdot.tolist()])
        F = np.zeros((len(s.names), 2))
        now = time.monotonic()
        for j, name in enumerate(s.names):
            m = ep.inbox.get("force", j)
            alive = m is not None and ep.inbox.alive(j, now)
            if alive != self.was_alive[j] and (alive or self.was_alive[j]):
                if not alive or self.lost[j]:
                    kind = "peer_rejoined" if alive else "peer_lost"
                    self.events.append({"t": t, "kind": kind, "node": name, "by": "plant"})
                self.lost[j] |= not alive
                self.was_alive[j] = alive
            if not alive or m is None or not int(m.values[_FLAGS]) & 2:  # off
                logs.active[k, j] = False
                logs.xdot_ref[k, j] = self.last_ref[j]
                logs.F_max[k, j] = s.F_lim0[j] * self.scale[j]
                continue
            v = m.values
            logs.F_nominal[k, j] = v[_F_NOM]
            logs.F_bar[k, j] = v[_F_BAR]
            logs.F_applied[k, j] = F[j] = v[_F_APP]
            logs.deficiency[k, j] = v[_F_DEF]
            logs.xdot_ref[k, j] = self.last_ref[j] = v[_X_REF]
            logs.F_max[k, j] = v[_F_MAX]
            logs.sent[k, j] = bool(int(v[_FLAGS]) & 1)
        logs.pose[k] = plant.pose
        logs.xdot[k] = plant.xdot
        plant.step(F, dt)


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
    """

    def __init__(self, sc: Scenario, duration: float, index: int, rejoin: bool = False) -> None:
        self.setup = runtime_setup(sc, duration)
        if not 0 <= index < sc.n_robots:
            raise InvalidInputError("index", f"a robot index in [0, {sc.n_robots})", index)
        self.j = index
        self.ctrl = self.setup.controllers[index]
        self.rejoin = rejoin
        self.first = True
        self.ev_i = 0
        K = sc.n_robots
        self.scale = np.ones(K)
        self.on = np.ones(K, dtype=bool)
        self.F_max = self.setup.F_lim0[index].copy()
        self.F_max_list = self.F_max.tolist()
        self._events = self.setup.scenario.events

    def _state(self, ep: Endpoint) -> FloatArray:
        m = ep.inbox.get("state", codec.PLANT_ID)
        return self.setup.xdot0 if m is None else np.array(m.values[4:7])

    def _events_due(self, t: float) -> None:
        s, j = self.setup, self.j
        self.ev_i = apply_due_events(
            self._events, self.ev_i, t, s.plant, s.names, self.scale, self.on
        )
        self.F_max = s.F_lim0[j] * self.scale[j]
        self.F_max_list = self.F_max.tolist()

    def _received(self, ep: Endpoint) -> tuple[Any, ...]:
        """The deficiency messages of the other robots polled since the last step."""
        from da3c_opt.control import DeficiencyMessage

        names, j = self.setup.names, self.j
        return tuple(
            DeficiencyMessage(
                sender=names[m.sender],
                t=m.values[0],
                deficiency=np.array(m.values[4:6]),
                wrench=np.array(m.values[1:4]),
            )
            for m in ep.inbox.take_deficiency()
            if m.sender < len(names) and m.sender != j
        )

    def step(self, ep: Endpoint, k: int) -> None:
        from da3c_opt.control import Observation

        s, j = self.setup, self.j
        dt, t = s.dt, k * s.dt
        if self.ev_i < len(self._events) and self._events[self.ev_i].t <= t + 1e-12:
            self._events_due(t)
        xo = self._state(ep)
        if self.first and self.rejoin:
            self.ctrl.reset(xdot0=xo)
        self.first = False
        if not self.on[j]:
            ep.send("force", _off_force(t))
            return
        obs = Observation._trusted(t=t, xdot_o=xo, F_ref=s.ref.F_ref[k], F_max=self.F_max)
        out = self.ctrl.compute(obs, dt)
        if out.message is not None:
            ep.send("deficiency", [t, *out.deficiency_wrench.tolist(), *out.deficiency.tolist()])
        self.ctrl.advance(out, self._received(ep), dt)
        flags = 3.0 if out.message is not None else 2.0
        ep.send("force", force_values(t, out, self.F_max_list, flags))


def _off_force(t: float) -> list[float]:
    """The force message of a robot that is off (flags 0: the plant applies nothing)."""
    return [t] + [0.0] * 14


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
