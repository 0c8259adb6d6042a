"""Logs of a team run: :class:`TeamRun` (the result), :class:`TeamLogs` (the per-step buffers
every engine fills) and :func:`apply_due_events` (the scenario events every engine applies).

Both engines (:mod:`da3c_opt.team.loop` and :mod:`da3c_opt.team.generated`) and the
reliability hooks import this module; it imports neither.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.team.desired import DesiredReference
from da3c_opt.team.plant import PlanarObjectPlant
from da3c_opt.team.scenario import Scenario


@dataclass(frozen=True)
class TeamRun:
    """Logs of one run (N samples at t_k = k dt, K robots, n joints per arm).

    Attributes:
        name: scenario name; variant: e.g. ``"aware"``, ``"agnostic"``, ``"with"``, ``"without"``.
        robots: robot names (K,).
        t: (N,) [s].
        pose: (N, 3) [m, m, rad] true object pose; xdot: (N, 3) true object velocity.
        xdot_des: (N, 3) desired velocity (unmodified reference); F_ref: (N, 3) F_t*.
        xdot_ref: (N, K, 3) each robot's copy of its (modified) reference velocity.
        F_nominal, F_bar, F_applied, deficiency: (N, K, 2) [N] controller outputs (F_applied = 0
            for a robot that is off).
        F_max: (N, K, 2) [N] the per-axis force limit each robot had at each step.
        active: (N, K) bool, robot on.
        messages, bytes: bus counters at the end of the run; sent: (N, K) bool, published.
        q, tau, tau_max: arms only — (N, K, n) joint positions [rad], torques needed
            τ = bias + Jᵀ F_applied [N m], (K, n) limits; ``None`` without arms.
        events: ((t, kind, robot, value), ...).
        engine: the engine that ran (``"python"``, ``"generated"`` or ``"casadi"``);
            engine_reason: why ``engine="auto"`` ran the Python loop (``None`` otherwise).
    """

    name: str
    variant: str
    robots: tuple[str, ...]
    t: FloatArray
    pose: FloatArray
    xdot: FloatArray
    xdot_des: FloatArray
    F_ref: FloatArray
    xdot_ref: FloatArray
    F_nominal: FloatArray
    F_bar: FloatArray
    F_applied: FloatArray
    deficiency: FloatArray
    F_max: FloatArray
    active: FloatArray
    sent: FloatArray
    messages: int
    bytes: int
    q: FloatArray | None = None
    tau: FloatArray | None = None
    tau_max: FloatArray | None = None
    events: tuple[tuple[float, str, str, float], ...] = ()
    engine: str = "python"
    engine_reason: str | None = None

    @property
    def xdot_team_ref(self) -> FloatArray:
        """(N, 3) the reference the team tracks: mean of the active robots' copies."""
        w = self.active[:, :, None].astype(float)
        return (self.xdot_ref * w).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0


#: the per-step buffers of :class:`TeamLogs`, in the order of :meth:`TeamLogs.arrays`
LOGGED = (
    "pose",
    "xdot",
    "xdot_ref",
    "F_nominal",
    "F_bar",
    "F_applied",
    "deficiency",
    "F_max",
    "active",
    "sent",
)


@dataclass
class TeamLogs:
    """Per-step log buffers of one team run, filled in place by a simulation loop.

    Filled by the loop (:mod:`da3c_opt.team.loop`, also under the reliability hooks) and by the
    generated-code engine (:mod:`da3c_opt.team.generated`); shapes as in :class:`TeamRun`.
    """

    pose: FloatArray
    xdot: FloatArray
    xdot_ref: FloatArray
    F_nominal: FloatArray
    F_bar: FloatArray
    F_applied: FloatArray
    deficiency: FloatArray
    F_max: FloatArray
    active: Any
    sent: Any

    @classmethod
    def allocate(cls, N: int, K: int) -> TeamLogs:
        """Buffers for N steps of K robots (forces zero, robots active, nothing sent)."""
        return cls(
            pose=np.empty((N, 3)),
            xdot=np.empty((N, 3)),
            xdot_ref=np.empty((N, K, 3)),
            F_nominal=np.zeros((N, K, 2)),
            F_bar=np.zeros((N, K, 2)),
            F_applied=np.zeros((N, K, 2)),
            deficiency=np.zeros((N, K, 2)),
            F_max=np.empty((N, K, 2)),
            active=np.ones((N, K), dtype=bool),
            sent=np.zeros((N, K), dtype=bool),
        )

    def arrays(self) -> tuple[Any, ...]:
        """The buffers in the order of :data:`LOGGED`."""
        return tuple(getattr(self, f) for f in LOGGED)

    def to_run(
        self,
        sc: Scenario,
        variant: str,
        ref: DesiredReference,
        messages: int,
        n_bytes: int,
        n: int | None = None,
        q: FloatArray | None = None,
        tau: FloatArray | None = None,
        tau_max: FloatArray | None = None,
    ) -> TeamRun:
        """The :class:`TeamRun` of the first ``n`` steps (default all) of these logs."""
        cut = slice(None) if n is None else slice(0, n)
        return TeamRun(
            name=sc.name,
            variant=variant,
            robots=tuple(sc.team.names),
            t=ref.t[cut],
            xdot_des=ref.xdot_des[cut],
            F_ref=ref.F_ref[cut],
            **{f: a[cut] for f, a in zip(LOGGED, self.arrays(), strict=True)},
            messages=int(messages),
            bytes=int(n_bytes),
            q=None if q is None else q[cut],
            tau=None if tau is None else tau[cut],
            tau_max=tau_max,
            events=tuple((e.t, e.kind, e.robot or "", e.value) for e in sc.events),
        )


def apply_due_events(
    events: Sequence[Any],
    ev_i: int,
    t: float,
    plant: PlanarObjectPlant,
    names: Sequence[str],
    scale: FloatArray,
    on: Any,
) -> int:
    """Apply the scenario events due at time t [s] (sorted by time), from index ``ev_i`` on.

    ``mass``/``inertia``/``friction`` change the true plant; ``force_scale`` multiplies robot
    ``robot``'s force limit (``scale``, in place); ``robot_off`` switches it off (``on``, in place).
    Returns the index of the first event not yet due.
    """
    while ev_i < len(events) and events[ev_i].t <= t + 1e-12:
        ev = events[ev_i]
        if ev.kind in ("mass", "inertia", "friction"):
            plant.set_param(ev.kind, ev.value)
        else:
            j = list(names).index(str(ev.robot))
            if ev.kind == "force_scale":
                scale[j] *= ev.value
            else:
                on[j] = False
        ev_i += 1
    return ev_i


__all__ = ["TeamLogs", "TeamRun", "apply_due_events"]
