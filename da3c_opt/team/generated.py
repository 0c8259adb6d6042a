"""Generated-code fast path of the planar team simulator (``simulate(..., engine="generated")``).

Covers what :mod:`da3c_opt.symbolic.team_step` expresses: fixed per-axis limits, or the planar
arms of E3 whose limits follow their configuration and motion (:mod:`da3c_opt.symbolic.arm_step`,
with or without the null-space optimisation; glue in :mod:`da3c_opt.team.generated_arms`), box
saturation (Appendix A µ-modification and deficiency, or the agnostic clipping), the bus (the
two-phase exchange of :func:`da3c_opt.control.exchange.step_team`; lossy, delayed, each
message-age policy: :mod:`da3c_opt.team.generated_bus`), the RBF term, every adaptation law and
option of :mod:`da3c_opt.control.adaptive` (semi-implicit or explicit Euler, frozen gains,
projection, σ/e-modification, normalisation, dense Γ, δ constant or following the limit, the
leak window opened by late messages: :mod:`da3c_opt.team.generated_adaptation`), the polytope
saturation on fixed force sets (:mod:`da3c_opt.symbolic.polytope_step`, parameters from
:mod:`da3c_opt.team.generated_polytope`) and on the arms' polygons of each step
(:mod:`da3c_opt.symbolic.arm_polytope`), and the RK4 plant of :mod:`da3c_opt.team.plant`;
events (mass, inertia, friction, force-limit scale, robot off) are applied between chunks.
What it does not cover (:func:`applicable` says why; e.g. the ``hold`` exchange) stays on the
Python path.

The controllers are built exactly as the Python path builds them
(:func:`da3c_opt.team.controllers.make_controller`) and their initial gains, reference state and
constants (P B̂_k, P B*, A*, B*, Γ, RBF centres) are read from them, so both engines start from
the same numbers. A chunk of ``chunk`` steps (default 1000 = 2 s at 500 Hz) is one call of a
compiled CasADi function through ``Function.buffer()`` (no per-call conversions): the Python
overhead is paid once per chunk, and the parameters are written again only after an event.
Chunks end at event steps (the chunk's remaining steps leave the state unchanged and are
discarded; the compiled chunk does not run them: :mod:`da3c_opt.symbolic.chunk_driver`).

Engines: ``"generated"`` compiles the chunk to C (:func:`da3c_opt.symbolic.codegen.
compile_function`, which falls back to the interpreted function with a warning when there is
no C compiler); ``"casadi"`` evaluates the same function interpreted (slow; for tests).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.guards import ABSURD_FORCE_SQ, FORCE_FACTOR, check_force
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.generated_adaptation import (
    adaptation_layout,
    law_params,
    law_state,
    step_inputs,
)
from da3c_opt.team.generated_bus import LinkInputs, bus_fields, bus_reason, fill_params
from da3c_opt.team.generated_polytope import check_projections, fill_polytope_params, n_facets
from da3c_opt.team.logs import TeamLogs, TeamRun, apply_due_events
from da3c_opt.team.scenario import BusSpec, Scenario
from da3c_opt.team.setup import TeamSetup, build_setup

#: the engines of :func:`da3c_opt.team.loop.simulate`
ENGINES = ("python", "generated", "casadi", "auto")
#: default steps per call of the chunk function
DEFAULT_CHUNK = 1000

_CHUNKS: dict[tuple[Any, int, bool], Any] = {}


def applicable(
    sc: Scenario,
    aware: bool = True,
    saturation: str | None = None,
    bus: BusSpec | None = None,
    duration: float | None = None,
) -> str | None:
    """``None`` when the generated path covers this run (``duration`` [s]: the scenario's by
    default), else the reason it does not."""
    if sc.arms is not None:
        from da3c_opt.team.generated_arms import arms_reason

        why = arms_reason(sc, saturation)
        if why is not None:
            return why
    elif sc.team.F_max is None:
        return "no fixed force limits"
    why = bus_reason(sc, aware, bus, duration)
    if why is not None:
        return why
    return None


def _config_reason(cfg: Any) -> str | None:
    """``None`` when the generated path covers controllers of this configuration (every
    adaptation law and option: :mod:`da3c_opt.team.generated_adaptation`), else why not."""
    return None


@dataclass
class _Evaluator:
    """A CasADi function called through ``Function.buffer()``: inputs copied into, outputs read
    from preallocated float arrays."""

    f: Any
    ins: list[FloatArray]
    outs: list[FloatArray]
    trigger: Any
    buf: Any

    @classmethod
    def of(cls, f: Any) -> _Evaluator:
        ins = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        buf, trigger = f.buffer()
        for i, a in enumerate(ins):
            buf.set_arg(i, a.data)
        for i, a in enumerate(outs):
            buf.set_res(i, a.data)
        return cls(f, ins, outs, trigger, buf)


def chunk_function(layout: Any, n: int, generated: bool) -> Any:
    """The (cached) chunk function of ``layout`` with ``n`` steps, compiled or interpreted."""
    key = (layout, n, generated)
    f = _CHUNKS.get(key)
    if f is None:
        if generated:  # a cached library is found by its layout, with no graph built
            from da3c_opt.symbolic.step_cache import compiled_chunk

            f = compiled_chunk(layout, n)
        else:
            from da3c_opt.symbolic.team_step import build_chunk

            f = build_chunk(layout, n)
        _CHUNKS[key] = f
    return f


def _robot_params(layout: Any, ctrl: Any, k: int, p: FloatArray, grasp: FloatArray) -> None:
    cfg = ctrl.config
    ps = layout.param_slices(k)
    nf = layout.n_features
    p[ps["mu"]] = cfg.mu
    p[ps["mu_k"]] = 1.0 / (1.0 + cfg.mu)  # as saturation._mu_box
    p[ps["grasp"]] = grasp
    ref = ctrl.reference
    p[ps["A"]] = ref.A_star.ravel()
    p[ps["B"]] = ref.B_star.ravel()
    p[ps["PB"]] = (ctrl.P @ ctrl.B_hat).ravel()  # as AdaptiveController._PB
    p[ps["PBs"]] = (ctrl.P @ ref.B_star).ravel()
    p[ps["gamma"]] = np.concatenate([np.diag(G) for G in ctrl.gammas[:4]])  # scalar Γ: γ E
    p[ps["gamma_f"]] = ctrl.gammas[4].ravel()
    law_params(layout.adaptation, ctrl, ps, p, nf)
    if layout.n_centres:
        rbf = cfg.rbf
        p[ps["centres"]] = np.asarray(rbf.centres, dtype=float).ravel()
        p[ps["inv2s2"]] = 1.0 / (2.0 * np.asarray(rbf.widths, dtype=float) ** 2)


def simulate_generated(
    sc: Scenario,
    variant: str,
    aware: bool,
    saturation: str | None,
    bus: BusSpec | None,
    duration: float,
    progress: bool = False,
    engine: str = "generated",
    chunk: int = DEFAULT_CHUNK,
    optimise: bool = False,
    path_feedback: Any = None,
) -> TeamRun:
    """Run one scenario variant on the generated path; the same :class:`~da3c_opt.team.logs.
    TeamRun` as the Python path (module docstring). ``duration`` [s] is already validated by
    :func:`da3c_opt.team.loop.simulate`, which calls this; ``optimise``: arms only, the
    null-space manipulability optimisation on; ``path_feedback``: a
    :class:`~da3c_opt.evaluation.path_feedback.PathFeedback` the engine takes over (or ``None``).

    Raises:
        InvalidInputError: ``engine`` not ``"generated"``/``"casadi"``, ``chunk`` not a
            positive integer, or a run the generated path does not cover (names ``engine``);
            δ >= F_max after a force-limit event (names ``delta``, as the controller does).
        Da3cError: the adaptive gains diverged (as the controller).
    """
    if engine not in ("generated", "casadi"):
        raise InvalidInputError("engine", "'generated' or 'casadi'", engine)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InvalidInputError("chunk", "a positive number of steps", chunk)
    why = applicable(sc, aware, saturation, bus, duration)
    if why is not None:
        raise InvalidInputError("engine", f"'python' for this run ({why})", engine)
    setup = build_setup(
        sc,
        variant,
        duration=duration,
        aware=aware,
        saturation=saturation,
        bus=bus,
        optimise=optimise,
    )
    why = _config_reason(setup.controllers[0].config)
    if why is not None:
        raise InvalidInputError("engine", f"'python' for this run ({why})", engine)
    return run_generated(setup, engine == "generated", chunk, progress, path_feedback=path_feedback)


def _layout(setup: TeamSetup, path_feedback: bool = False) -> Any:
    from da3c_opt.symbolic.team_step import TeamStepLayout
    from da3c_opt.team.generated_arms import arm_layout_fields

    cfg = setup.controllers[0].config
    rbf = cfg.rbf
    fields, _ = bus_fields(setup.scenario, setup.aware, _bus_spec(setup), (setup.N - 1) * setup.dt)
    assert fields is not None  # applicable() checked the bus
    return TeamStepLayout(
        n_robots=setup.scenario.n_robots,
        n_centres=0 if rbf is None else int(rbf.centres.shape[0]),
        rbf_input=(0, 1, 2) if rbf is None or rbf.input_indices is None else rbf.input_indices,
        rbf_bias=True if rbf is None else bool(rbf.bias),
        aware=setup.aware,
        # a message older than dt / 2 (a delayed bus) opens a windowed leak
        adaptation=adaptation_layout(
            cfg, setup.controllers[0].n_features, late_messages=fields["bus_lag"] > 0
        ),
        n_facets=n_facets(setup),
        bus_lag=fields["bus_lag"],
        bus_lossy=fields["bus_lossy"],
        bus_use=fields["bus_use"],
        **arm_layout_fields(setup),
        path_feedback=path_feedback,
    )


def _bus_spec(setup: TeamSetup) -> BusSpec:
    """The run's bus as a :class:`BusSpec` (the setup's bus was built from it)."""
    b = setup.bus
    return BusSpec(drop=b.drop_probability, delay=b.delay, seed=0)


def _initial_state(setup: TeamSetup, layout: Any, x_in: FloatArray, p_in: FloatArray) -> None:
    """Initial state and constant parameters, read from the controllers."""
    x_in[0:3] = setup.plant.pose
    x_in[3:6] = setup.plant.xdot
    grasp = np.asarray(setup.scenario.team.grasp_points, dtype=float)
    for k, c in enumerate(setup.controllers):
        ss = layout.state_slices(k)
        g = c.gains
        x_in[ss["xref"]] = c.xdot_ref
        x_in[ss["theta"]] = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]).ravel()
        x_in[ss["K_f"]] = g.K_f.ravel()
        law_state(layout.adaptation, ss, x_in)
        _robot_params(layout, c, k, p_in, grasp[k])
    p_in[0] = setup.dt


def _bus_inputs(setup: TeamSetup, layout: Any, p_in: FloatArray) -> LinkInputs | None:
    """The bus's parameters (``"late"`` propagators) into p; its per-step inputs (lossy)."""
    from da3c_opt.symbolic.bus_step import bus_param_size
    from da3c_opt.symbolic.path_feedback_step import path_feedback_param_size

    if bus_param_size(layout):
        fields, _ = bus_fields(
            setup.scenario, setup.aware, _bus_spec(setup), (setup.N - 1) * setup.dt
        )
        assert fields is not None
        off = layout.n_param - bus_param_size(layout) - path_feedback_param_size(layout)
        fill_params(setup.controllers, fields["n"], setup.dt, p_in, off)
    return LinkInputs(setup.bus, setup.scenario.n_robots) if layout.bus_lossy else None


def _chunk_params(
    setup: TeamSetup, pslices: list[Any], p_in: FloatArray, F_lim: FloatArray, on: Any
) -> None:
    """The parameters of the next chunk: plant, robots on, limits; δ < F_max checked as the
    controller does (a constant δ, or δ = delta_fraction · F_max; with arms their limits are
    computed in the step: none here)."""
    pp = setup.plant.params
    p_in[1:5] = (1.0 / pp.mass, 1.0 / pp.inertia, pp.mu_l, pp.mu_r)
    for j, ps in enumerate(pslices):
        p_in[ps["on"]] = 1.0 if on[j] else 0.0
        if setup.arms is not None:  # the arms' limits and δ are computed in the step
            continue
        cfg = setup.controllers[j].config
        limit_params(ps, p_in, F_lim[j], cfg.delta, on[j], setup.aware, cfg.delta_fraction)


def limit_params(
    ps: dict[str, slice],
    p_in: FloatArray,
    F_lim: FloatArray,
    delta: Any,
    on: bool,
    aware: bool,
    delta_fraction: float = 0.0,
) -> None:
    """One robot's F_max (2,) [N] and F_max − δ into p (``ps``: its parameter slices), δ the
    controller's (None: ``delta_fraction`` · F_max); for an active robot, F_max > 0 and
    (aware) δ < F_max checked as the controller does."""
    d = delta_fraction * F_lim if delta is None else delta
    p_in[ps["F_max"]] = F_lim
    if on:
        if not F_lim.min() > 0.0:
            raise InvalidInputError("obs.F_max", "(2,) finite, strictly positive limits [N]", F_lim)
        if aware and (d >= F_lim).any():
            raise InvalidInputError(
                "delta", f"delta < F_max on every axis (F_max = {F_lim.tolist()})", d
            )
    p_in[ps["F_delta"]] = F_lim - d


def _chunk_length(setup: TeamSetup, k: int, chunk: int, ev_i: int) -> int:
    """Steps until the next event (it applies at the first step k' with t <= k' dt + 1e-12)."""
    n = min(chunk, setup.N - k)
    events = setup.scenario.events
    if ev_i < len(events):
        t_ev = events[ev_i].t
        for m in range(1, n):
            if t_ev <= (k + m) * setup.dt + 1e-12:
                return m
    return n


def _check_forces(
    R: FloatArray, on: Any, names: Sequence[str], F_lim: FloatArray, k: int, dt: float
) -> None:
    """The controller's plausibility guard (:func:`da3c_opt.control.guards.check_force`) on one
    chunk: R (n, K, ROBOT_OUT) outputs, F_lim (K, 2) limits [N] (or (n, K, 2): per step), first
    step k, step dt [s]; every robot at once, the first failing robot's first failing step
    raised (as the Python path checks robot by robot)."""
    bound = FORCE_FACTOR * F_lim.max(axis=-1)  # (K,) or (n, K)
    ok = (R[:, :, 12] < ABSURD_FORCE_SQ) & (np.abs(R[:, :, 3:5]).max(axis=2) <= bound)
    if ok.all():
        return
    for j in np.flatnonzero(~ok.all(axis=0)).tolist():
        if on[j]:
            i = int(np.argmin(ok[:, j]))
            check_force(
                names[j], (k + i) * dt, R[i, j, 3:5], F_lim[i, j] if F_lim.ndim == 3 else F_lim[j]
            )


def _store_chunk(
    logs: TeamLogs, sl: slice, Yn: FloatArray, R: FloatArray, on: Any, last_ref: FloatArray
) -> None:
    """Copy one chunk's outputs into the logs (robots off: nothing computed, reference kept)."""
    logs.pose[sl] = Yn[:, 0:3]
    logs.xdot[sl] = Yn[:, 3:6]
    logs.xdot_ref[sl] = R[:, :, 0:3]
    logs.F_nominal[sl] = R[:, :, 3:5]
    logs.F_bar[sl] = R[:, :, 5:7]
    logs.F_applied[sl] = R[:, :, 7:9]
    logs.deficiency[sl] = R[:, :, 9:11]
    logs.sent[sl] = R[:, :, 11] != 0.0
    last_ref[on] = R[-1, on, 0:3]
    if not on.all():  # as the Python path: nothing computed, the last reference kept
        off = ~on
        logs.xdot_ref[sl, off] = last_ref[off]
        logs.F_nominal[sl, off] = logs.F_bar[sl, off] = 0.0
        logs.F_applied[sl, off] = logs.deficiency[sl, off] = 0.0
        logs.sent[sl, off] = False


def run_generated(
    setup: TeamSetup,
    compiled: bool = True,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    final_state: list[FloatArray] | None = None,
    path_feedback: Any = None,
) -> TeamRun:
    """Run ``setup`` (one the generated path covers: :func:`applicable`) in chunks of
    ``chunk`` steps of the compiled (or interpreted) chunk function; the logs. The final state
    vector (the layout's x: object, references, gains, bus) is appended to ``final_state``.
    ``path_feedback``: a :class:`~da3c_opt.evaluation.path_feedback.PathFeedback` (K_p > 0) run
    in the step (:mod:`da3c_opt.team.generated_path_feedback`), or ``None``."""
    from da3c_opt.control.bus import DeficiencyMessage
    from da3c_opt.symbolic.team_step import ROBOT_OUT

    sc = setup.scenario
    N, K, names = setup.N, sc.n_robots, setup.names
    layout = _layout(setup, path_feedback is not None)
    ev = _Evaluator.of(chunk_function(layout, chunk, compiled))
    x_in, U_in, p_in, n_in = ev.ins
    x_out, Y_out = ev.outs
    Y = Y_out.reshape(chunk, layout.n_out)  # column-major (ny, n) = row-major (n, ny)
    _initial_state(setup, layout, x_in, p_in)
    U = U_in.reshape(chunk, layout.n_input)  # column-major (nu, n) = row-major (n, nu)
    links = _bus_inputs(setup, layout, p_in)
    if path_feedback is not None:
        from da3c_opt.team import generated_path_feedback as gpf

        gpf.fill_params(path_feedback, setup, layout, p_in)
    arm_logs = None
    if setup.arms is not None:
        from da3c_opt.team.generated_arms import ArmLogs, arm_initial_state

        arm_initial_state(setup, layout, x_in, p_in)
        arm_logs = ArmLogs(setup, layout)
    logs = TeamLogs.allocate(N, K)
    scale = np.ones(K)
    on = np.ones(K, dtype=bool)
    events = list(sc.events)
    ev_i = 0
    last_ref = np.tile(setup.xdot0, (K, 1))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=N, desc=f"{sc.name} {setup.variant}", unit="step", leave=False, mininterval=0.5
        )
    pslices = [layout.param_slices(j) for j in range(K)]
    k, ev_seen = 0, -1
    while k < N:
        ev_i = apply_due_events(events, ev_i, k * setup.dt, setup.plant, names, scale, on)
        if ev_i != ev_seen:  # the parameters change only with the events
            ev_seen = ev_i
            F_lim0 = F_lim = setup.F_lim0 * scale[:, None]
            _chunk_params(setup, pslices, p_in, F_lim, on)
            if layout.n_facets:
                fill_polytope_params(setup, pslices, p_in, F_lim, scale, on)
            if arm_logs is not None:
                arm_logs.chunk_params(p_in, scale)
        F_lim = F_lim0
        n = _chunk_length(setup, k, chunk, ev_i)
        step_inputs(layout.adaptation, U, setup.ref.F_ref[k : k + n], k, setup.dt)
        if links is not None:
            links.fill(U[:, 3 : 3 + K * K], n)
        if path_feedback is not None:
            gpf.fill_inputs(setup, layout, U, k, n)
        n_in[0] = float(n)
        ev.trigger()
        Yn = Y[:n]
        R = Yn[:, 6 : 6 + K * ROBOT_OUT].reshape(n, K, ROBOT_OUT)
        i_err = None
        if arm_logs is not None:
            F_lim = arm_logs.limits(Yn)
            i_err = arm_logs.first_error(Yn)
        m = n if i_err is None else i_err  # an arm's sample fails before its step's controllers
        _check_forces(R[:m], on, names, F_lim[:m] if F_lim.ndim == 3 else F_lim, k, setup.dt)
        if layout.n_facets or layout.arm_polytope:
            check_projections(R[:m], on)
        if arm_logs is not None:
            if i_err is not None:
                arm_logs.raise_error(Yn, i_err, k + i_err)
            arm_logs.store(slice(k, k + n), Yn)
        sl = slice(k, k + n)
        _store_chunk(logs, sl, Yn, R, on, last_ref)
        logs.F_max[sl] = F_lim
        logs.active[sl] = on
        x_in[:] = x_out
        k += n
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    if final_state is not None:
        final_state.append(x_in.copy())
    counts = logs.sent.sum(axis=0)
    zeros2, zeros3 = np.zeros(2), np.zeros(3)
    size = [len(DeficiencyMessage(nm, 0.0, zeros2, zeros3).encode()) for nm in names]
    return logs.to_run(
        sc,
        setup.variant,
        setup.ref,
        int(counts.sum()),
        sum(int(c) * sz for c, sz in zip(counts, size, strict=True)),
        q=None if arm_logs is None else arm_logs.q,
        tau=None if arm_logs is None else arm_logs.tau,
        tau_max=None if setup.arms is None else np.array(setup.arms.tau_max),
    )


__all__ = [
    "DEFAULT_CHUNK",
    "ENGINES",
    "applicable",
    "chunk_function",
    "limit_params",
    "run_generated",
    "simulate_generated",
]
