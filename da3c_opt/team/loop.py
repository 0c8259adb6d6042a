"""Fixed-step team simulator: true object + one adaptive controller per robot + bus + events.

One step of length dt (500 Hz in the paper's experiments), at t_k = k dt:

1. every robot that is on reads only what the paper allows — the measured object velocity
   ẋ_o(t_k), the reference input F_t*(t_k), the messages the bus delivers to it at t_k and its own
   current per-axis force limit F_kmax (fixed, or from its arm's capability in the current
   configuration and motion, :mod:`da3c_opt.team.arms`) — and its
   :class:`~da3c_opt.control.AdaptiveController` returns F_applied = F_k + ΔF_k; non-zero
   deficiencies are published on the bus, then every robot advances its reference and gains
   with what the bus delivers at t_k (:func:`da3c_opt.control.exchange.step_team`);
2. the true object (:class:`~da3c_opt.team.plant.PlanarObjectPlant`) is integrated over
   [t_k, t_k+1] under the applied forces (zero-order hold, RK4); the arms (if any) follow;
3. events due at or before t_k+1 change the true object or a robot (mass, friction, force-limit
   scale, robot off) — the controllers are never told.

The controllers hold no reference to the plant, the true parameters or each other: the simulator
passes values only (``eqn:actual_model`` stays unknown to them).

This is the one loop (:func:`run`): the plain simulation is the run with no hooks; the
reliability campaigns (:mod:`da3c_opt.reliability`) add measurement noise, a bus change, probes
and truncation as :class:`TeamHooks`; :func:`simulate` is the entry of both engines (this loop,
``engine="python"``, and the generated-code engine :mod:`da3c_opt.team.generated`; the default
``engine="auto"`` runs the generated engine where it covers the run).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import Da3cError, InfeasibleError, InvalidInputError
from da3c_opt.team.force_sets import force_set, torque_force_set
from da3c_opt.team.generated import (
    DEFAULT_CHUNK,
    ENGINES,
    _config_reason,
    applicable,
    run_generated,
    simulate_generated,
)
from da3c_opt.team.generated_path_feedback import split_hooks
from da3c_opt.team.logs import TeamLogs, TeamRun, apply_due_events
from da3c_opt.team.scenario import BusSpec, Scenario
from da3c_opt.team.setup import TeamSetup, build_setup, check_duration

_LOG = logging.getLogger(__name__)


class TeamHooks:
    """What a caller adds to the loop; every method of this base does nothing.

    ``needs_force_sets``: the loop computes every active robot's force set (A, b) each step and
    passes it to :meth:`after_robot` (else only with the polytope saturation).
    """

    needs_force_sets = False

    def before_step(self, k: int, t: float, setup: TeamSetup) -> None:
        """Step k at time t [s], after the scenario events due at t."""

    def reference_input(self, k: int, t: float, F_ref: FloatArray, setup: TeamSetup) -> FloatArray:
        """The reference input F_t* (3,) every robot receives at step k (default: the desired)."""
        return F_ref

    def measure(self, k: int, t: float, xdot: FloatArray) -> FloatArray:
        """The object velocity the controllers measure at step k (default: the true one)."""
        return xdot

    def after_robot(
        self, k: int, j: int, out: Any, force_set: tuple[FloatArray, FloatArray] | None
    ) -> None:
        """Robot j's :class:`~da3c_opt.control.ControlOutput` of step k (active robots)."""

    def after_step(self, k: int, setup: TeamSetup) -> None:
        """Step k logged and the plant advanced."""

    def stop_on_error(self, k: int, t: float, exc: Da3cError) -> bool:
        """A controller raised at step k > 0: True keeps the k steps done and ends the run."""
        return False

    def finish(self, setup: TeamSetup, steps: int) -> None:
        """The run ended after ``steps`` steps."""


def _advance_arms(
    arms: Any, samples: Any, plant: Any, dt: float, k_n: tuple[int, int], hooks: Sequence[TeamHooks]
) -> Any:
    """Advance the arms past step k and sample them for step k + 1 (< n; else keep ``samples``).
    ``None`` when no force is feasible any more and a hook's :meth:`TeamHooks.stop_on_error`
    ends the run; else the :class:`InfeasibleError` says when."""
    k, n = k_n
    arms.advance(samples, dt)
    if k + 1 >= n:
        return samples
    try:
        return arms.sample(plant.pose, plant.xdot, dt)
    except InfeasibleError as exc:
        t = (k + 1) * dt
        err = InfeasibleError(f"arms at t = {t:.3f} s", str(exc), exc.detail)
        if not any(h.stop_on_error(k + 1, t, err) for h in hooks):
            raise err from None
        return None


class ProgressHook(TeamHooks):
    """A tqdm bar on stderr."""

    def __init__(self, setup: TeamSetup) -> None:
        from tqdm import tqdm

        self.N = setup.N
        self.bar = tqdm(
            total=setup.N,
            desc=f"{setup.scenario.name} {setup.variant}",
            unit="step",
            leave=False,
            mininterval=0.5,
        )

    def after_step(self, k: int, setup: TeamSetup) -> None:
        if k % 250 == 0:
            self.bar.update(min(250, self.N - self.bar.n))

    def finish(self, setup: TeamSetup, steps: int) -> None:
        self.bar.update(self.N - self.bar.n)
        self.bar.close()


def _store_state(
    logs: TeamLogs, k: int, pose: FloatArray, xdot: FloatArray, F_lim: FloatArray, on: Any
) -> None:
    """Log step k's object pose (3,) and velocity (3,), the limits (K, 2) and who is on (K,)."""
    logs.pose[k] = pose
    logs.xdot[k] = xdot
    logs.F_max[k] = F_lim
    logs.active[k] = on


def _store_output(logs: TeamLogs, k: int, j: int, out: Any) -> None:
    """Log robot j's control output of step k."""
    logs.sent[k, j] = out.message is not None
    logs.F_nominal[k, j] = out.F_nominal
    logs.F_bar[k, j] = out.F_bar
    logs.F_applied[k, j] = out.F_applied
    logs.deficiency[k, j] = out.deficiency
    logs.xdot_ref[k, j] = out.xdot_ref


def _reference_input(
    hooks: Sequence[TeamHooks], k: int, t: float, F_ref: FloatArray, setup: TeamSetup
) -> FloatArray:
    """F_t* of step k after every hook's :meth:`TeamHooks.reference_input`."""
    for h in hooks:
        F_ref = h.reference_input(k, t, F_ref, setup)
    return F_ref


def run(setup: TeamSetup, hooks: Sequence[TeamHooks] = ()) -> TeamRun:
    """Run the team loop (module docstring) on ``setup``, calling ``hooks``; the logs.

    Raises:
        Da3cError: from the controllers (e.g. diverged gains) or an arm's capability, unless a
            hook's :meth:`TeamHooks.stop_on_error` ends the run there (the logs of the steps
            done are returned).
    """
    from da3c_opt.control import Observation
    from da3c_opt.control.exchange import step_team

    sc = setup.scenario
    dt, N, K = setup.dt, setup.N, sc.n_robots
    ref, plant, arms, samples = setup.ref, setup.plant, setup.arms, setup.samples
    ctrls, bus, names = setup.controllers, setup.bus, setup.names
    logs = TeamLogs.allocate(N, K)
    q_l = tau_l = None
    if arms is not None:
        n = arms.robots[0].n
        q_l = np.empty((N, K, n))
        tau_l = np.empty((N, K, n))
    scale = np.ones(K)
    on = np.ones(K, dtype=bool)
    use_poly = setup.saturation == "polytope"
    want_sets = use_poly or any(h.needs_force_sets for h in hooks)
    events = list(sc.events)
    ev_i = 0
    last_ref = np.tile(setup.xdot0, (K, 1))
    F_app = np.zeros((K, 2))
    steps = N
    for k in range(N):
        tk = k * dt
        ev_i = apply_due_events(events, ev_i, tk, plant, names, scale, on)
        for h in hooks:
            h.before_step(k, tk, setup)
        F_lim = np.array([s.F_kmax for s in samples]) if samples is not None else setup.F_lim0
        F_lim = F_lim * scale[:, None]
        xo = plant.xdot.copy()
        xm = xo
        for h in hooks:
            xm = h.measure(k, tk, xm)
        F_ref_k = _reference_input(hooks, k, tk, ref.F_ref[k], setup)
        F_app[:] = 0.0
        idx: list[int] = []
        obs_list = []
        sets: dict[int, tuple[FloatArray, FloatArray]] = {}
        for j in range(K):
            if not on[j]:
                bus.deliver(tk, names[j])  # a switched-off robot's inbox is discarded
                logs.xdot_ref[k, j] = last_ref[j]
                continue
            if want_sets:
                sets[j] = force_set(setup, samples, j, F_lim, scale)
            idx.append(j)
            obs_list.append(
                Observation._trusted(
                    t=tk,
                    xdot_o=xm,
                    F_ref=F_ref_k,
                    F_max=F_lim[j],
                    polytope=sets[j] if use_poly else None,
                )
            )
        # exact team step: all compute at t, messages published, all advance with what the bus
        # delivers at t (da3c_opt.control.exchange.step_team); the observations are built here
        # from validated scenario data, without validating them again (Observation._trusted)
        try:
            outs = step_team([ctrls[j] for j in idx], obs_list, bus, dt)
        except Da3cError as exc:
            if k == 0 or not any(h.stop_on_error(k, tk, exc) for h in hooks):
                raise
            steps = k  # keep the k steps done
            break
        for j, out in zip(idx, outs, strict=True):
            _store_output(logs, k, j, out)
            F_app[j] = out.F_applied
            last_ref[j] = out.xdot_ref
            for h in hooks:
                h.after_robot(k, j, out, sets.get(j))
        _store_state(logs, k, plant.pose, xo, F_lim, on)
        if arms is not None and samples is not None:
            assert q_l is not None and tau_l is not None
            for j, s in enumerate(samples):
                q_l[k, j] = s.q
                tau_l[k, j] = s.bias + s.J.T @ F_app[j]
        plant.step(F_app, dt)
        if arms is not None and samples is not None:
            if (samples := _advance_arms(arms, samples, plant, dt, (k, N), hooks)) is None:
                steps = k + 1
        for h in hooks:
            h.after_step(k, setup)
        if steps < N:
            break
    for h in hooks:
        h.finish(setup, steps)
    return logs.to_run(
        sc,
        setup.variant,
        ref,
        bus.messages,
        bus.bytes,
        n=None if steps == N else steps,
        q=q_l,
        tau=tau_l,
        tau_max=None if arms is None else np.array(arms.tau_max),
    )


def _setup(
    sc: Scenario,
    variant: str,
    dur: float,
    aware: bool,
    saturation: str | None,
    bus: BusSpec | None,
    optimise: bool,
) -> TeamSetup:
    return build_setup(
        sc, variant, duration=dur, aware=aware, saturation=saturation, bus=bus, optimise=optimise
    )


def simulate(
    sc: Scenario,
    variant: str,
    aware: bool = True,
    optimise: bool = False,
    saturation: str | None = None,
    bus: BusSpec | None = None,
    duration: float | None = None,
    progress: bool = False,
    engine: str = "auto",
    hooks: Sequence[TeamHooks] = (),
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
        engine: ``"auto"`` (default: the generated engine where it covers the run, else this
            loop; the result's ``engine`` and ``engine_reason`` and one INFO record of the
            ``da3c_opt.team.loop`` logger say which ran and why), ``"python"`` (the reference:
            :func:`run`), ``"generated"`` (compiled CasADi chunks,
            :mod:`da3c_opt.team.generated`; raises for runs it does not cover) or ``"casadi"``
            (the same, interpreted).
        hooks: extra :class:`TeamHooks` (e.g. a reference-input shaper); only the Python loop
            runs them (``"auto"`` then picks it, ``"generated"`` raises), except one
            :class:`~da3c_opt.evaluation.path_feedback.PathFeedback` alone, which the generated
            engine runs too (:mod:`da3c_opt.team.generated_path_feedback`).
    """
    dur = check_duration(sc, duration)
    if engine not in ENGINES:
        raise InvalidInputError("engine", f"one of {ENGINES}", engine)
    pf, other_hooks = split_hooks(hooks)  # the engine runs one path feedback itself
    if other_hooks and engine not in ("python", "auto"):
        raise InvalidInputError("engine", "'python' or 'auto' with hooks", engine)
    reason, setup = None, None
    if engine == "auto":
        reason = "hooks (only the Python loop runs them)" if other_hooks else None
        reason = reason or applicable(sc, aware, saturation, bus, dur)
        if reason is None:  # the setup either engine runs, built once
            setup = _setup(sc, variant, dur, aware, saturation, bus, optimise)
            reason = _config_reason(setup.controllers[0].config)
        engine = "generated" if reason is None else "python"
        _LOG.info("%s %s: engine %s%s", sc.name, variant, engine, f" ({reason})" * bool(reason))
        if setup is not None and reason is None:
            r = run_generated(setup, True, DEFAULT_CHUNK, progress, path_feedback=pf)
            return dataclasses.replace(r, engine=engine)
    if engine != "python":
        r = simulate_generated(
            sc,
            variant,
            aware,
            saturation,
            bus,
            dur,
            progress,
            engine,
            optimise=optimise,
            path_feedback=pf,
        )
    else:
        setup = setup or _setup(sc, variant, dur, aware, saturation, bus, optimise)
        r = run(setup, [*hooks, *([ProgressHook(setup)] if progress else [])])
    return dataclasses.replace(r, engine=engine, engine_reason=reason)


__all__ = ["ENGINES", "ProgressHook", "TeamHooks", "run", "simulate", "torque_force_set"]
