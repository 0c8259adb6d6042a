"""Generated-code fast path of the planar team simulator (``simulate(..., engine="generated")``).

Covers what :mod:`da3c_opt.symbolic.team_step` expresses: fixed per-axis limits (no arms), box
saturation (Appendix A µ-modification and deficiency, or the agnostic clipping), a lossless
zero-delay bus (the two-phase exchange of :func:`da3c_opt.control.exchange.step_team`), the RBF
term, the semi-implicit adaptive laws of :mod:`da3c_opt.control.adaptive` without leakage, and
the RK4 plant of :mod:`da3c_opt.sim.plant`; events (mass, inertia, friction, force-limit scale,
robot off) are applied between chunks. Anything else — polytope saturation, a lossy or delayed
bus, arms (E3) — stays on the Python path (:func:`applicable` says why).

The controllers are built exactly as the Python path builds them
(:func:`da3c_opt.sim.controllers.make_controller`) and their initial gains, reference state and
constants (P B̂_k, P B*, A*, B*, Γ, RBF centres) are read from them, so both engines start from
the same numbers. A chunk of ``chunk`` steps (default 100 = 0.2 s at 500 Hz) is one call of a
compiled CasADi function through ``Function.buffer()`` (no per-call conversions): the Python
overhead is paid once per chunk. Chunks end at event steps (the chunk's remaining steps leave
the state unchanged and are discarded).

Engines: ``"generated"`` compiles the chunk to C (:func:`da3c_opt.symbolic.codegen.
compile_function`, which falls back to the interpreted function with a warning when there is
no C compiler); ``"casadi"`` evaluates the same function interpreted (slow; for tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.guards import ABSURD_FORCE_SQ, FORCE_FACTOR, check_force
from da3c_opt.errors import InvalidInputError
from da3c_opt.sim.scenario import BusSpec, Scenario

ENGINES = ("python", "generated", "casadi", "auto")
#: default steps per call of the chunk function
DEFAULT_CHUNK = 100

_CHUNKS: dict[tuple[Any, int, bool], Any] = {}


def applicable(
    sc: Scenario, aware: bool = True, saturation: str | None = None, bus: BusSpec | None = None
) -> str | None:
    """``None`` when the generated path covers this run, else the reason it does not."""
    if sc.arms is not None:
        return "arms (their capability changes with the configuration)"
    if sc.team.F_max is None:
        return "no fixed force limits"
    if (saturation or sc.controller.saturation) != "box":
        return "polytope saturation"
    b = sc.bus if bus is None else bus
    if b.drop != 0.0 or b.delay != 0.0:
        return "a lossy or delayed bus"
    return None


def _config_reason(cfg: Any) -> str | None:
    if cfg.integration != "semi_implicit":
        return "explicit integration of the adaptive laws"
    if not cfg.adapt:
        return "frozen gains"
    if cfg.leakage != 0.0:
        return "leakage (sigma-modification)"
    if cfg.delta is None:
        return "delta following the current limit"
    if any(np.ndim(getattr(cfg, g)) != 0 for g in ("gamma_x", "gamma_r", "gamma_n", "gamma_phi")):
        return "matrix adaptation gains"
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
        from da3c_opt.symbolic.team_step import build_chunk

        f = build_chunk(layout, n)
        if generated:
            from da3c_opt.symbolic.codegen import compile_function

            f = compile_function(f)
        _CHUNKS[key] = f
    return f


def _robot_params(layout: Any, ctrl: Any, k: int, p: FloatArray, grasp: FloatArray) -> None:
    cfg = ctrl.config
    ps = layout.param_slices(k)
    d = 3
    nf = layout.n_features
    p[ps["mu"]] = cfg.mu
    p[ps["mu_k"]] = 1.0 / (1.0 + cfg.mu)  # as saturation._mu_box
    p[ps["grasp"]] = grasp
    ref = ctrl.reference
    p[ps["A"]] = ref.A_star.ravel()
    p[ps["B"]] = ref.B_star.ravel()
    p[ps["PB"]] = (ctrl.P @ ctrl.B_hat).ravel()  # as AdaptiveController._PB
    p[ps["PBs"]] = (ctrl.P @ ref.B_star).ravel()
    gam = [cfg.gamma_x] * d + [cfg.gamma_r] * d + [cfg.gamma_n] * d + [cfg.gamma_phi] * nf
    p[ps["gamma"]] = np.array(gam, dtype=float)
    p[ps["gamma_f"]] = ctrl.gammas[4].ravel()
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
) -> Any:
    """Run one scenario variant on the generated path; the same :class:`~da3c_opt.sim.team.
    TeamRun` as the Python path (module docstring). ``duration`` [s] is already validated by
    :func:`da3c_opt.sim.team.simulate`, which calls this.

    Raises:
        InvalidInputError: ``engine`` not ``"generated"``/``"casadi"``, ``chunk`` not a
            positive integer, or a run the generated path does not cover (names ``engine``);
            δ >= F_max after a force-limit event (names ``delta``, as the controller does).
        Da3cError: the adaptive gains diverged (as the controller).
    """
    from da3c_opt.control.bus import DeficiencyMessage
    from da3c_opt.sim.controllers import make_controller
    from da3c_opt.sim.plant import PlanarObjectPlant
    from da3c_opt.sim.references import desired_reference
    from da3c_opt.sim.team import TeamLogs, apply_due_events
    from da3c_opt.symbolic.team_step import ROBOT_OUT, TeamStepLayout

    if engine not in ("generated", "casadi"):
        raise InvalidInputError("engine", "'generated' or 'casadi'", engine)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InvalidInputError("chunk", "a positive number of steps", chunk)
    why = applicable(sc, aware, saturation, bus)
    if why is not None:
        raise InvalidInputError("engine", f"'python' for this run ({why})", engine)
    assert sc.team.F_max is not None
    dt = sc.dt
    N = int(round(duration / dt)) + 1
    K = sc.n_robots
    nominal = sc.nominal_object
    ref = desired_reference(sc.reference, nominal, dt, N, sc.object.xdot0)
    xdot0 = sc.object.xdot0 if sc.reference.kind == "force" else ref.xdot_des[0]
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=xdot0)  # parameters only
    F_lim0 = np.array(sc.team.F_max, dtype=float)
    delta = sc.team.delta_fraction * F_lim0
    ctrls = [
        make_controller(sc, k, aware=aware, saturation=saturation, xdot0=xdot0, delta=delta[k])
        for k in range(K)
    ]
    cfg = ctrls[0].config
    why = _config_reason(cfg)
    if why is not None:
        raise InvalidInputError("engine", f"'python' for this run ({why})", engine)
    rbf = cfg.rbf
    layout = TeamStepLayout(
        n_robots=K,
        n_centres=0 if rbf is None else int(rbf.centres.shape[0]),
        rbf_input=(0, 1, 2) if rbf is None or rbf.input_indices is None else rbf.input_indices,
        rbf_bias=True if rbf is None else bool(rbf.bias),
        aware=bool(aware),
    )
    ev = _Evaluator.of(chunk_function(layout, chunk, engine == "generated"))
    x_in, U_in, p_in, n_in = ev.ins
    x_out, Y_out = ev.outs
    Y = Y_out.reshape(chunk, layout.n_out)  # column-major (ny, n) = row-major (n, ny)

    # initial state and constant parameters, read from the controllers
    x_in[0:3] = plant.pose
    x_in[3:6] = plant.xdot
    grasp = np.asarray(sc.team.grasp_points, dtype=float)
    for k, c in enumerate(ctrls):
        ss = layout.state_slices(k)
        g = c.gains
        x_in[ss["xref"]] = c.xdot_ref
        x_in[ss["theta"]] = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]).ravel()
        x_in[ss["K_f"]] = g.K_f.ravel()
        _robot_params(layout, c, k, p_in, grasp[k])
    p_in[0] = dt

    logs = TeamLogs.allocate(N, K)
    pose_l, xdot_l, xref_l, Fn_l, Fb_l, Fa_l, dF_l, Fm_l, act_l, sent_l = logs.arrays()

    names = sc.team.names
    scale = np.ones(K)
    on = np.ones(K, dtype=bool)
    events = list(sc.events)
    ev_i = 0
    last_ref = np.tile(np.asarray(xdot0, dtype=float), (K, 1))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=N, desc=f"{sc.name} {variant}", unit="step", leave=False, mininterval=0.5)
    pslices = [layout.param_slices(j) for j in range(K)]
    k = 0
    while k < N:
        tk = k * dt
        ev_i = apply_due_events(events, ev_i, tk, plant, names, scale, on)
        F_lim = F_lim0 * scale[:, None]
        pp = plant.params
        p_in[1:5] = (1.0 / pp.mass, 1.0 / pp.inertia, pp.mu_l, pp.mu_r)
        for j in range(K):
            ps = pslices[j]
            p_in[ps["on"]] = 1.0 if on[j] else 0.0
            p_in[ps["F_max"]] = F_lim[j]
            if on[j]:
                if not F_lim[j].min() > 0.0:
                    raise InvalidInputError(
                        "obs.F_max", "(2,) finite, strictly positive limits [N]", F_lim[j]
                    )
                if aware and (delta[j] >= F_lim[j]).any():
                    raise InvalidInputError(
                        "delta",
                        f"delta < F_max on every axis (F_max = {F_lim[j].tolist()})",
                        delta[j],
                    )
            p_in[ps["F_delta"]] = F_lim[j] - delta[j]
        # steps until the next event (it applies at the first step k' with t <= k' dt + 1e-12)
        n = min(chunk, N - k)
        if ev_i < len(events):
            t_ev = events[ev_i].t
            for m in range(1, n):
                if t_ev <= (k + m) * dt + 1e-12:
                    n = m
                    break
        U_in[: 3 * n] = ref.F_ref[k : k + n].ravel()
        n_in[0] = float(n)
        ev.trigger()
        Yn = Y[:n]
        R = Yn[:, 6:].reshape(n, K, ROBOT_OUT)
        FF = R[:, :, 12]
        for j in range(K):  # the plausibility guard of the controller (control/guards.py)
            ok = (FF[:, j] < ABSURD_FORCE_SQ) & (
                np.max(np.abs(R[:, j, 3:5]), axis=1) <= FORCE_FACTOR * float(np.max(F_lim[j]))
            )
            if on[j] and not ok.all():
                i = int(np.argmin(ok))
                check_force(names[j], (k + i) * dt, R[i, j, 3:5], F_lim[j])
        sl = slice(k, k + n)
        pose_l[sl] = Yn[:, 0:3]
        xdot_l[sl] = Yn[:, 3:6]
        xref_l[sl] = R[:, :, 0:3]
        Fn_l[sl] = R[:, :, 3:5]
        Fb_l[sl] = R[:, :, 5:7]
        Fa_l[sl] = R[:, :, 7:9]
        dF_l[sl] = R[:, :, 9:11]
        sent_l[sl] = R[:, :, 11] != 0.0
        for j in range(K):
            if on[j]:
                last_ref[j] = R[n - 1, j, 0:3]
            else:  # as the Python path: nothing computed, the last reference kept
                xref_l[sl, j] = last_ref[j]
                Fn_l[sl, j] = Fb_l[sl, j] = Fa_l[sl, j] = dF_l[sl, j] = 0.0
                sent_l[sl, j] = False
        Fm_l[sl] = F_lim
        act_l[sl] = on
        x_in[:] = x_out
        k += n
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()

    counts = sent_l.sum(axis=0)
    zeros2, zeros3 = np.zeros(2), np.zeros(3)
    size = [len(DeficiencyMessage(nm, 0.0, zeros2, zeros3).encode()) for nm in names]
    return logs.to_run(
        sc,
        variant,
        ref,
        int(counts.sum()),
        sum(int(c) * sz for c, sz in zip(counts, size, strict=True)),
    )


__all__ = ["DEFAULT_CHUNK", "ENGINES", "applicable", "chunk_function", "simulate_generated"]
