"""Fixed-step team simulator: true object + one adaptive controller per robot + bus + events.

One step of length dt (500 Hz in the paper's experiments), at t_k = k dt:

1. every robot that is on reads only what the paper allows — the measured object velocity
   ẋ_o(t_k), the reference input F_t*(t_k), the messages the bus delivers to it at t_k and its own
   current per-axis force limit F_kmax (fixed, or from its arm's capability in the current
   configuration and motion, :mod:`da3c_opt.sim.arms`) — and its
   :class:`~da3c_opt.control.AdaptiveController` returns F_applied = F_k + ΔF_k; non-zero
   deficiencies are published on the bus, then every robot advances its reference and gains
   with what the bus delivers at t_k (:func:`da3c_opt.control.exchange.step_team`);
2. the true object (:class:`~da3c_opt.sim.plant.PlanarObjectPlant`) is integrated over
   [t_k, t_k+1] under the applied forces (zero-order hold, RK4); the arms (if any) follow;
3. events due at or before t_k+1 change the true object or a robot (mass, friction, force-limit
   scale, robot off) — the controllers are never told.

The controllers hold no reference to the plant, the true parameters or each other: the simulator
passes values only (``eqn:actual_model`` stays unknown to them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError
from da3c_opt.sim.plant import PlanarObjectPlant
from da3c_opt.sim.references import DesiredReference, desired_reference
from da3c_opt.sim.scenario import BusSpec, Scenario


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

    @property
    def xdot_team_ref(self) -> FloatArray:
        """(N, 3) the reference the team tracks: mean of the active robots' copies."""
        w = self.active[:, :, None].astype(float)
        return (self.xdot_ref * w).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0


def _controller_factory(sc: Scenario, aware: bool, saturation: str | None) -> Callable[..., object]:
    from da3c_opt.sim.controllers import make_controller

    def make(k: int, xdot0: FloatArray, delta: FloatArray | None) -> object:
        return make_controller(sc, k, aware=aware, saturation=saturation, xdot0=xdot0, delta=delta)

    return make


@dataclass
class TeamLogs:
    """Per-step log buffers of one team run, filled in place by a simulation loop.

    Shared by the Python loop here, the generated-code engine (:mod:`da3c_opt.sim.fast_team`) and
    the perturbed loop of :mod:`da3c_opt.sim.reliability`; shapes as in :class:`TeamRun`.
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
        """(pose, xdot, xdot_ref, F_nominal, F_bar, F_applied, deficiency, F_max, active, sent)."""
        return (
            self.pose,
            self.xdot,
            self.xdot_ref,
            self.F_nominal,
            self.F_bar,
            self.F_applied,
            self.deficiency,
            self.F_max,
            self.active,
            self.sent,
        )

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
            pose=self.pose[cut],
            xdot=self.xdot[cut],
            xdot_des=ref.xdot_des[cut],
            F_ref=ref.F_ref[cut],
            xdot_ref=self.xdot_ref[cut],
            F_nominal=self.F_nominal[cut],
            F_bar=self.F_bar[cut],
            F_applied=self.F_applied[cut],
            deficiency=self.deficiency[cut],
            F_max=self.F_max[cut],
            active=self.active[cut],
            sent=self.sent[cut],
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


def simulate(
    sc: Scenario,
    variant: str,
    aware: bool = True,
    optimise: bool = False,
    saturation: str | None = None,
    bus: BusSpec | None = None,
    duration: float | None = None,
    progress: bool = False,
    engine: str = "python",
) -> TeamRun:
    """Run one scenario variant.

    Args:
        sc: the scenario.
        variant: label stored in the result.
        aware: DA3C (True) or the ability-agnostic baseline (clipped, no deficiency feedback).
        optimise: arms only — null-space manipulability optimisation on.
        saturation: ``"box"`` / ``"polytope"`` (default: the scenario's).
        bus: override the scenario's bus (drop, delay, seed).
        duration: override the scenario's duration [s].
        progress: show a tqdm bar on stderr.
        engine: ``"python"`` (default, the reference), ``"generated"`` (compiled CasADi chunks,
            :mod:`da3c_opt.sim.fast_team`; raises for runs it does not cover), ``"casadi"``
            (the same, interpreted) or ``"auto"`` (generated when it covers the run).
    """
    from da3c_opt.control import CommunicationBus, Observation
    from da3c_opt.control.exchange import step_team

    if not isinstance(sc, Scenario):
        raise InvalidInputError(
            "sc", f"a Scenario (see sim.scenario.load_scenario), got {type(sc).__name__}"
        )
    if duration is None:
        dur = sc.duration
    else:
        dur = as_positive_scalar(duration, "duration")
    if not np.isfinite(dur) or dur < sc.dt:
        raise InvalidInputError("duration", f"a duration >= dt = {sc.dt} s", duration)
    if engine != "python":
        from da3c_opt.sim import fast_team

        if engine not in fast_team.ENGINES:
            raise InvalidInputError("engine", f"one of {fast_team.ENGINES}", engine)
        if engine == "auto":
            ok = fast_team.applicable(sc, aware, saturation, bus) is None
            engine = "generated" if ok else "python"
        if engine != "python":
            return fast_team.simulate_generated(
                sc, variant, aware, saturation, bus, dur, progress, engine
            )
    dt = sc.dt
    N = int(round(dur / dt)) + 1
    K = sc.n_robots
    nominal = sc.nominal_object
    ref: DesiredReference = desired_reference(sc.reference, nominal, dt, N, sc.object.xdot0)
    xdot0 = sc.object.xdot0 if sc.reference.kind == "force" else ref.xdot_des[0]

    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=xdot0)
    arms = None
    if sc.arms is not None:
        from da3c_opt.sim.arms import PlanarArmTeam

        arms = PlanarArmTeam(sc.arms, sc.team.grasp_points, plant.pose, optimise=optimise)
        samples = arms.sample(plant.pose, plant.xdot, dt)
        F_lim0 = np.array([s.F_kmax for s in samples])
    else:
        assert sc.team.F_max is not None
        samples = None
        F_lim0 = np.array(sc.team.F_max, dtype=float)
    # δ: constant (Appendix A) = fraction × the initial fixed limits; with arms, whose capability
    # changes with the configuration, δ = fraction × the current F_kmax (inside the controller)
    delta = None if arms is not None else sc.team.delta_fraction * F_lim0

    make = _controller_factory(sc, aware, saturation)
    ctrls = [make(k, xdot0, None if delta is None else delta[k]) for k in range(K)]
    bspec = sc.bus if bus is None else bus
    the_bus = CommunicationBus(
        drop_probability=bspec.drop, delay=bspec.delay, seed=bspec.seed, receivers=sc.team.names
    )

    # logs
    logs = TeamLogs.allocate(N, K)
    pose_l, xdot_l, xref_l, Fn_l, Fb_l, Fa_l, dF_l, Fm_l, act_l, sent_l = logs.arrays()
    q_l = tau_l = None
    if arms is not None:
        n = arms.robots[0].n
        q_l = np.empty((N, K, n))
        tau_l = np.empty((N, K, n))

    scale = np.ones(K)
    on = np.ones(K, dtype=bool)
    use_poly = (saturation or sc.controller.saturation) == "polytope"
    events = list(sc.events)
    ev_i = 0
    last_ref = np.tile(np.asarray(xdot0, dtype=float), (K, 1))
    names = sc.team.names

    it = range(N)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=N, desc=f"{sc.name} {variant}", unit="step", leave=False, mininterval=0.5)
    F_app = np.zeros((K, 2))
    for k in it:
        tk = k * dt
        ev_i = apply_due_events(events, ev_i, tk, plant, names, scale, on)
        if samples is not None:
            F_lim = np.array([s.F_kmax for s in samples])
        else:
            F_lim = F_lim0
        F_lim = F_lim * scale[:, None]
        xo = plant.xdot.copy()
        F_app[:] = 0.0
        idx: list[int] = []
        obs_list = []
        for j in range(K):
            if not on[j]:
                the_bus.deliver(tk, names[j])  # a switched-off robot's inbox is discarded
                xref_l[k, j] = last_ref[j]
                continue
            poly = None
            if use_poly:
                poly = _polytope(samples[j] if samples is not None else None, F_lim[j], scale[j])
            idx.append(j)
            obs_list.append(
                Observation(t=tk, xdot_o=xo, F_ref=ref.F_ref[k], F_max=F_lim[j], polytope=poly)
            )
        # exact team step: all compute at t, messages published, all advance with what the bus
        # delivers at t (da3c_opt.control.exchange.step_team)
        # observations built here from validated scenario data: the unchecked controller path
        outs = step_team(
            [ctrls[j] for j in idx],  # type: ignore[misc]
            obs_list,
            the_bus,
            dt,
            checked=False,
        )
        for j, out in zip(idx, outs, strict=True):
            sent_l[k, j] = out.message is not None
            F_app[j] = out.F_applied
            Fn_l[k, j] = out.F_nominal
            Fb_l[k, j] = out.F_bar
            Fa_l[k, j] = out.F_applied
            dF_l[k, j] = out.deficiency
            xref_l[k, j] = out.xdot_ref
            last_ref[j] = out.xdot_ref
        pose_l[k] = plant.pose
        xdot_l[k] = xo
        Fm_l[k] = F_lim
        act_l[k] = on
        if arms is not None and samples is not None:
            assert q_l is not None and tau_l is not None
            for j, s in enumerate(samples):
                q_l[k, j] = s.q
                tau_l[k, j] = s.bias + s.J.T @ F_app[j]
        plant.step(F_app, dt)
        if arms is not None and samples is not None:
            arms.advance(samples, dt)
            if k + 1 < N:
                samples = arms.sample(plant.pose, plant.xdot, dt)
        if bar is not None and k % 250 == 0:
            bar.update(min(250, N - bar.n))
    if bar is not None:
        bar.update(N - bar.n)
        bar.close()

    return logs.to_run(
        sc,
        variant,
        ref,
        the_bus.messages,
        the_bus.bytes,
        q=q_l,
        tau=tau_l,
        tau_max=None if arms is None else np.array(arms.tau_max),
    )


def _polytope(sample: Any, F_lim: FloatArray, scale: float) -> tuple[FloatArray, FloatArray]:
    """H-rep (A, b) of a robot's current force set {A F <= b} for the polytope saturation.

    With an arm: its force polytope −τmax <= bias + Jᵀ F <= τmax (``eqn:dynamics_constraint``),
    A = [Jᵀ; −Jᵀ], b = [τmax − bias; τmax + bias], shrunk about F = 0 by a force-limit ``scale``
    event; without: the box |F_j| <= F_lim_j.
    """
    if sample is None:
        eye = np.eye(F_lim.size)
        return np.vstack([eye, -eye]), np.concatenate([F_lim, F_lim])
    JT = sample.J.T
    tau = sample.tau_max
    return np.vstack([JT, -JT]), scale * np.concatenate([tau - sample.bias, tau + sample.bias])


def with_bus(sc: Scenario, drop: float = 0.0, delay: float = 0.0, seed: int = 0) -> Scenario:
    """A copy of ``sc`` with another bus."""
    return dataclasses.replace(sc, bus=BusSpec(drop=drop, delay=delay, seed=seed))
