"""One experiment, every controller, one set of metrics: the ``--json`` structure of E2–E4.

``{"scenario", "preset", "duration", "controllers": {"aware", "agnostic", "oracle"}, ...}``:
each controller holds the metrics of :func:`~da3c_opt.evaluation.metrics.controller_metrics`
and its ``optimality_ratio`` (deviation / the oracle's). Arm scenarios (E3) hold one entry per
arm variant (``"with"`` / ``"without"`` null-space optimisation) inside each controller; with
``windows`` (E4's phases) each controller holds ``"phases"``, one entry per window, and the
oracle of a window is solved over that window alone with a free start (a lower bound whatever
state a controller enters it in).

The oracle's ``deviation_from_desired.mean_abs`` comes from the |·| solve and ``rms`` from the
squared solve (each is the bound on its own metric); its other metrics are those of the |·|
solve. Box saturation with arms: the limits depend on the trajectory, so each controller run is
compared with the oracle on *its own* logged limit schedule, and ``controllers.oracle`` is the
one on the aware run's schedule. Polytope saturation: the oracle on the force polygons
(:mod:`~da3c_opt.evaluation.oracle_polytope`; per-axis solves where the polygons couple the
axes; with arms the polygons along the oracle's own path), one per arm variant, shared by the
controllers.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

from da3c_opt.evaluation.metrics import ORACLE_FLOOR, controller_metrics, optimality_ratio
from da3c_opt.evaluation.oracle import oracle_for_run
from da3c_opt.evaluation.oracle_polytope import PolytopeLimits

CONTROLLERS = ("aware", "agnostic")


def oracle_metrics(
    sc: Any,
    run: Any,
    t_from: float | None = None,
    t_to: float | None = None,
    limits: PolytopeLimits | None = None,
) -> dict[str, Any]:
    """Metrics of the oracle for ``run``'s samples (both objectives, see module): on the run's
    logged box limits, or with ``limits`` on polytope force sets
    (:mod:`da3c_opt.evaluation.oracle_polytope`)."""
    if limits is not None:
        return polytope_oracle_metrics(sc, run, limits, t_from, t_to)
    o_abs = oracle_for_run(sc, run, "abs", t_from=t_from, t_to=t_to)
    o_rms = oracle_for_run(sc, run, "rms", t_from=t_from, t_to=t_to)
    m = controller_metrics(o_abs)
    m["deviation_from_desired"]["rms"] = controller_metrics(o_rms)["deviation_from_desired"]["rms"]
    m["solver"] = {
        "status": [o_abs.status, o_rms.status],
        "objective": [o_abs.value, o_rms.value],
        "gap_tol": [o_abs.gap_tol, o_rms.gap_tol],
        "wall_time": [o_abs.solve_time, o_rms.solve_time],
        "free_start": t_from is not None or t_to is not None,
        "force_sets": "the run's logged boxes",
    }
    return m


def polytope_oracle_metrics(
    sc: Any,
    run: Any,
    limits: PolytopeLimits,
    t_from: float | None = None,
    t_to: float | None = None,
) -> dict[str, Any]:
    """The oracle's metrics on polytope force sets for ``run``'s samples and start.

    ``mean_abs`` / ``rms`` of each axis come from the solve that bounds that axis alone
    (weights (1, 0), (0, 1)) unless the sets are boxes (then the solve of both axes bounds each)
    or the solve of both axes tracks that axis exactly (below ``ORACLE_FLOOR``: a feasible point
    at ~0); the other metrics from the |·| solve of both axes.

    Arms: whole run only, sequential convexification (``solver.iterations``,
    ``solver.torque_excess`` of each solve: ≤ ``limits.tol`` means its forces are feasible on
    its own path). ``solver.exact``: every solve feasible on its own path and every axis
    tracked exactly — then zero is the optimum, achieved (a certified bound); else the bound is
    not certified (the problem is not convex).
    """
    import numpy as np

    from da3c_opt.errors import InvalidInputError
    from da3c_opt.evaluation.oracle_polytope import (
        arm_oracle,
        arm_polytopes,
        desired_pose,
        fixed_polytopes,
        separable,
        solve_oracle_polytope,
    )

    t = np.asarray(run.t)
    windowed = t_from is not None or t_to is not None
    sel = np.flatnonzero((t >= (t_from or 0.0) - 1e-12) & (t < (t_to or np.inf) - 1e-12))
    if sel.size < 2:
        raise InvalidInputError("t_from", "a window of at least two samples", t_from)
    a, b = int(sel[0]), int(sel[-1]) + 1
    d = np.asarray(run.xdot_des)[a:b]
    v0 = None if windowed else np.asarray(run.xdot[0])
    info: dict[str, list[Any]] = {"iterations": [], "torque_excess": []}
    if limits.kind == "arms":
        if windowed or sc.arms is None:
            raise InvalidInputError("limits", "arm polygons on a whole run of an arm scenario")
        assert v0 is not None
        first = arm_polytopes(sc, desired_pose(sc, d, np.zeros(3)), d, limits.optimise)
        sep = False

        def solve(obj: str, w: tuple[float, float]) -> Any:
            res, _, hist = arm_oracle(sc, d, v0, limits, obj, w, polygons=first)
            info["iterations"].append(len(hist))
            info["torque_excess"].append(hist[-1])
            return res
    else:
        A, bb = fixed_polytopes(sc, b - a, a, limits.force_sets)
        sep = separable(A)

        def solve(obj: str, w: tuple[float, float]) -> Any:
            return solve_oracle_polytope(sc, d, A, bb, v0, obj, w, k0=a)

    both = (1.0, 1.0)
    alone = ((1.0, 0.0), (0.0, 1.0))
    solves = {(obj, both): solve(obj, both) for obj in ("abs", "rms")}
    m = controller_metrics(solves[("abs", both)])
    dev = m["deviation_from_desired"]
    for obj, key in (("abs", "mean_abs"), ("rms", "rms")):
        joint = controller_metrics(solves[(obj, both)])["deviation_from_desired"][key]
        for ax in range(2):
            # the joint solve bounds each axis when the sets are boxes; an axis it tracks
            # exactly (a feasible point at ~0) needs no solve of its own
            if sep or joint[ax] < ORACLE_FLOOR:
                dev[key][ax] = joint[ax]
                continue
            o = solves[(obj, alone[ax])] = solve(obj, alone[ax])
            dev[key][ax] = controller_metrics(o)["deviation_from_desired"][key][ax]
    vals = list(solves.values())
    m["solver"] = {
        "status": [o.status for o in vals],
        "objective": [o.value for o in vals],
        "gap_tol": [o.gap_tol for o in vals],
        "wall_time": [o.solve_time for o in vals],
        "solves": [f"{obj} {w[0]:g},{w[1]:g}" for obj, w in solves],
        "free_start": windowed,
        "force_sets": "arm polygons" if limits.kind == "arms" else "fixed polygons",
        "separable": sep,
        "exact": limits.kind == "fixed"
        or (
            max(info["torque_excess"]) <= limits.tol
            and max(max(dev["mean_abs"]), max(dev["rms"])) < ORACLE_FLOOR
        ),
        **(info if limits.kind == "arms" else {}),
    }
    return m


def oracle_limits(sc: Any, saturation: str, variant: str | None) -> PolytopeLimits | None:
    """The oracle's force sets for a run: ``None`` (its logged boxes) under box saturation,
    else the fixed polygons or, with arms, the polygons of the arm variant (``"with"``: the
    null-space optimisation on)."""
    if saturation != "polytope":
        return None
    if sc.arms is not None:
        return PolytopeLimits("arms", optimise=variant == "with")
    return PolytopeLimits("fixed")


def _scored(
    sc: Any,
    run: Any,
    windows: Sequence[tuple[float, float]] | None,
    oracle: Any = None,
) -> dict[str, Any]:
    """Controller metrics with their optimality ratios (whole run, or per window); ``oracle``:
    ``oracle(run, t_from, t_to)`` → oracle metrics (default: on the run's logged boxes)."""
    if oracle is None:
        oracle = partial(oracle_metrics, sc)
    if windows is None:
        m = controller_metrics(run)
        o = oracle(run, None, None)
        m["optimality_ratio"] = optimality_ratio(m, o)
        return {"metrics": m, "oracle": o}
    phases, oracles = [], []
    for a, b in windows:
        m = controller_metrics(run, a, b)
        o = oracle(run, a, b)
        m["optimality_ratio"] = optimality_ratio(m, o)
        m["window"] = [a, b]
        o["window"] = [a, b]
        phases.append(m)
        oracles.append(o)
    return {"metrics": {"phases": phases}, "oracle": {"phases": oracles}}


def compare_runs(
    sc: Any,
    runs: dict[str, Any],
    windows: Sequence[tuple[float, float]] | None = None,
    saturation: str = "box",
) -> dict[str, Any]:
    """The ``controllers`` table of already simulated runs.

    Args:
        sc: the scenario the runs used (true plant for the oracle).
        runs: ``{"aware": run, "agnostic": run}`` or, for arm scenarios,
            ``{"aware": {"with": run, "without": run}, "agnostic": {...}}``.
        windows: E4-style phases [(t_from, t_to)] [s], or ``None`` for the whole run.
        saturation: the runs' saturation. ``"box"``: each run is compared with the oracle on
            its own logged limits. ``"polytope"``: with the oracle on the polytope force sets
            (:func:`oracle_limits`), which does not depend on the run: solved once per arm
            variant and shared by the controllers.
    """
    cache: dict[Any, dict[str, Any]] = {}

    def oracle_for(variant: str | None) -> Any:
        limits = oracle_limits(sc, saturation, variant)
        if limits is None:
            return None

        def oracle(run: Any, t_from: float | None, t_to: float | None) -> dict[str, Any]:
            key = (variant, len(run.t), t_from, t_to)
            if key not in cache:
                cache[key] = oracle_metrics(sc, run, t_from, t_to, limits)
            return cache[key]

        return oracle

    out: dict[str, Any] = {}
    oracle: dict[str, Any] = {}
    for ctrl, r in runs.items():
        if isinstance(r, dict):
            out[ctrl] = {}
            for variant, run in r.items():
                s = _scored(sc, run, windows, oracle_for(variant))
                out[ctrl][variant] = s["metrics"]
                if ctrl == "aware":
                    oracle[variant] = s["oracle"]
        else:
            s = _scored(sc, r, windows, oracle_for(None))
            out[ctrl] = s["metrics"]
            if ctrl == "aware":
                oracle = s["oracle"]
    out["oracle"] = oracle
    return out


def evaluate(
    sc: Any,
    preset: str = "tuned",
    duration: float | None = None,
    saturation: str | None = None,
    windows: Sequence[tuple[float, float]] | None = None,
    engine: str = "auto",
) -> dict[str, Any]:
    """Simulate aware and agnostic on scenario ``sc`` under ``preset`` and compare them with the
    oracle: the JSON structure of the module docstring."""
    from da3c_opt.evaluation.presets import apply_preset
    from da3c_opt.team.loop import simulate

    scp = apply_preset(sc, preset)
    runs: dict[str, Any] = {}
    for ctrl in CONTROLLERS:
        aware = ctrl == "aware"
        if scp.arms is not None:
            runs[ctrl] = {
                v: simulate(
                    scp,
                    v,
                    aware=aware,
                    optimise=v == "with",
                    saturation=saturation,
                    duration=duration,
                    engine=engine,
                )
                for v in ("with", "without")
            }
        else:
            runs[ctrl] = simulate(
                scp, ctrl, aware=aware, saturation=saturation, duration=duration, engine=engine
            )
    return {
        "scenario": sc.name,
        "preset": preset,
        "duration": float(scp.duration if duration is None else duration),
        "saturation": saturation or scp.controller.saturation,
        "controllers": compare_runs(scp, runs, windows, saturation or scp.controller.saturation),
    }


def phase_windows(run: Any) -> list[tuple[float, float]]:
    """E4-style phases [(t_from, t_to)] [s]: from the start, event to event, to the end."""
    t_end = float(run.t[-1]) + float(run.t[1] - run.t[0])
    cuts = sorted({float(e[0]) for e in run.events if 0.0 < e[0] < run.t[-1]})
    edges = [0.0, *cuts, t_end]
    return list(zip(edges[:-1], edges[1:], strict=True))


def experiment_table(
    name: str,
    sc: Any,
    duration: float,
    runs: Any,
    run_fn: Any,
    kw: dict[str, Any],
) -> dict[str, Any]:
    """The ``controllers`` table of ``da3c sim e2|e3|e4``: the runs the experiment made plus the
    baseline runs it lacks (E3: the agnostic controller on the same arms; E4: the agnostic run),
    made with the same scenario, duration and options (``run_fn(sc, duration, aware=False,
    **kw)``); E4 is scored per phase.

    ``oracle_is_bound``: the oracle is an exact lower bound on the runs (box limits, fixed
    polygons, or the arms' polygons where it tracks exactly with feasible forces:
    ``solver.exact``); ``False`` for the arms' polygons otherwise (sequential convexification
    of :mod:`~da3c_opt.evaluation.oracle_polytope`, not certified). The oracle's
    ``solver.force_sets`` says which sets it used."""
    sat = kw.get("saturation") or sc.controller.saturation
    if name == "e2":
        out = compare_runs(sc, runs, saturation=sat)
    elif name == "e3":
        agnostic = run_fn(sc, duration, aware=False, **kw)
        out = compare_runs(sc, {"aware": runs, "agnostic": agnostic}, saturation=sat)
    else:
        agnostic = run_fn(sc, duration, aware=False, **kw)
        out = compare_runs(
            sc, {"aware": runs, "agnostic": agnostic}, phase_windows(runs), saturation=sat
        )
        for ctrl, r in (("aware", runs), ("agnostic", agnostic)):
            out[ctrl]["recovery_time"] = clean_recovery(r)
    o = out["oracle"]
    exact = [o[v]["solver"].get("exact", True) for v in o] if sc.arms is not None else [True]
    out["oracle_is_bound"] = all(exact)
    return out


def print_same_metric_table(table: dict[str, Any]) -> None:
    """Deviation from the desired trajectory and optimality ratio of every controller (stdout)."""

    def rows(prefix: str, m: dict[str, Any]) -> list[str]:
        if "phases" in m:
            return [
                line for i, ph in enumerate(m["phases"]) for line in rows(f"{prefix} ({i + 1})", ph)
            ]
        if "deviation_from_desired" not in m:
            return [line for k, v in m.items() for line in rows(f"{prefix} {k}", v)]
        dev = m["deviation_from_desired"]["mean_abs"]
        ratio = m.get("optimality_ratio", {}).get("mean_abs", [1.0, 1.0])
        r = ", ".join("-" if v is None else f"{v:.2f}" for v in ratio)
        return [
            f"  {prefix:<28} {dev[0]:.4f}, {dev[1]:.4f}   x oracle {r:<12} "
            f"wind-up {m['windup']:.1f} N s   path {m['path_error']['final']:.3f} m"
        ]

    print("same metric for every controller: mean |xdot - xdot_des| (x, y) [m/s]")
    for c in ("aware", "agnostic", "oracle"):
        for line in rows(c, table[c]):
            print(line)


#: [s] the clean pre-event window of :func:`clean_recovery`
PRE_WINDOW = 5.0


def clean_recovery(run: Any) -> list[float | None]:
    """Recovery time [s] after each event of the deviation from the desired trajectory, against
    the mean over the last :data:`PRE_WINDOW` s before the event (``None``: not recovered)."""
    import numpy as np

    from da3c_opt.team.metrics import recovery_times

    e = np.linalg.norm(np.asarray(run.xdot)[:, :2] - np.asarray(run.xdot_des)[:, :2], axis=1)
    cuts = [a for a, _ in phase_windows(run)[1:]]
    if not cuts:
        return []
    rec = recovery_times(run.t, e, cuts, pre_window_s=PRE_WINDOW)
    return [r.recovery_time if np.isfinite(r.recovery_time) else None for r in rec]
