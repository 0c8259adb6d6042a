"""``da3c sim e1``: force capabilities with and without null-space manipulability optimisation
(paper Sec. V-A-1, ``sec:sim_mo``).

Three planar arms hold an object moving from [0, 0] to [−0.1, −0.2] m; each tracks its grasp point
with the plain pseudo-inverse and with the null-space tracking law
(``eqn:null_space_geometry_tracking``, :mod:`da3c_opt.manipulability.tracking`). Outputs in
``--out``: ``e1_fig7.png`` (arms, WFMEs, force polytopes, nominal ellipsoid, capability arrow,
without / with), ``e1_timeseries.png``, ``e1_timeseries.csv`` and ``.npz`` (capability along F_t
[N], ellipsoid distance and task error [m] of every arm, both runs) and ``e1_summary.json``.
``--json`` prints only ``{"arms": {"A"|"B"|"C": {capability_with, capability_without,
distance_start, distance_end, task_error_max}}, "converged": bool, "task_error_tolerance": m}``.

A run converged when every arm's largest task error ‖p_k − x_ee‖ stays within
:data:`TASK_TOLERANCE`; otherwise (a goal out of reach, a diverging tracking) the outputs are
still written, ``"converged": false`` is in the JSON, and the command fails with one line
(:class:`~da3c_opt.errors.DivergenceError`, non-zero exit).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from da3c_opt.experiments.e1 import E1Result


#: largest task error [m] of a converged E1 run (the default run stays below 1.4e-4 m) [ours]
TASK_TOLERANCE = 1e-3


def convergence(summary: dict[str, Any], tolerance: float = TASK_TOLERANCE) -> dict[str, Any]:
    """``summary`` with ``"converged"`` and ``"task_error_tolerance"`` added."""
    errors = [float(a["task_error_max"]) for a in summary["arms"].values()]
    ok = all(np.isfinite(e) and e <= tolerance for e in errors)
    return {**summary, "converged": bool(ok), "task_error_tolerance": tolerance}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``da3c sim e1`` (``--json`` and ``--out`` are added by the dispatcher)."""
    parser.add_argument(
        "--duration", type=float, default=None, help="motion time [s] (default: scenario, 5 s)"
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the figures")
    parser.add_argument(
        "--scenario", default=None, help="scenario TOML (default: da3c_opt/scenarios/e1.toml)"
    )
    parser.add_argument(
        "--method",
        choices=("law", "qp"),
        default=None,
        help="tracking: velocity law (default) or QP with joint position/velocity limits",
    )
    parser.add_argument(
        "--record-every",
        type=int,
        default=5,
        help="record the time series every N control steps (default 5; task error: every step)",
    )


def write_timeseries(result: E1Result, out: Path) -> tuple[Path, Path]:
    """``e1_timeseries.csv`` and ``e1_timeseries.npz`` in ``out``."""
    cols: dict[str, np.ndarray] = {"t": result.with_[0].t}
    for wo, wi in zip(result.without, result.with_, strict=True):
        for tag, run in (("without", wo), ("with", wi)):
            cols[f"{wi.name}_capability_{tag}"] = run.capability
            cols[f"{wi.name}_distance_{tag}"] = run.distance
            cols[f"{wi.name}_task_error_{tag}"] = run.task_error
    csv = out / "e1_timeseries.csv"
    data = np.column_stack(list(cols.values()))
    np.savetxt(csv, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    npz = out / "e1_timeseries.npz"
    extra = {
        f"{r.name}_q_{'with' if r.optimised else 'without'}": r.q
        for r in (*result.without, *result.with_)
    }
    arrays: dict[str, Any] = {**cols, **extra}
    np.savez(npz, **arrays)
    return csv, npz


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable table of :meth:`E1Result.summary`."""
    lines = [
        "E1: max force along F_t at the end [N], ellipsoid distance (optimised run), task error",
        f"{'arm':>3} {'without':>9} {'with':>9} {'ratio':>6} {'dist start':>10} {'dist end':>9} "
        f"{'err max [mm]':>12}",
    ]
    for name, a in summary["arms"].items():
        ratio = a["capability_with"] / a["capability_without"]
        lines.append(
            f"{name:>3} {a['capability_without']:9.3f} {a['capability_with']:9.3f} {ratio:6.2f} "
            f"{a['distance_start']:10.3f} {a['distance_end']:9.3f} "
            f"{1e3 * a['task_error_max']:12.4f}"
        )
    return "\n".join(lines)


def run(args: Any) -> int:
    """Run E1 and write its outputs; returns the exit code."""
    from da3c_opt.experiments.e1 import load_e1_scenario, run_e1  # heavy: keep `da3c -h` fast

    sc = load_e1_scenario(getattr(args, "scenario", None))
    if getattr(args, "duration", None) is not None:
        sc = sc.with_duration(args.duration)
    if getattr(args, "method", None) is not None:
        sc = sc.with_method(args.method)
    every = max(1, int(getattr(args, "record_every", 5)))
    result = run_e1(sc, record_every=every)
    summary = convergence(result.summary())
    out = Path(getattr(args, "out", "da3c_out"))
    out.mkdir(parents=True, exist_ok=True)
    write_timeseries(result, out)
    (out / "e1_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not getattr(args, "no_plot", False):
        from da3c_opt.plots.e1 import e1_figure, e1_timeseries_figure

        e1_figure(result, out / "e1_fig7.png")
        e1_timeseries_figure(result, out / "e1_timeseries.png")
    if getattr(args, "json", False):
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
        print(f"outputs in {out}/")
    if not summary["converged"]:
        from da3c_opt.errors import DivergenceError

        name, arm = max(summary["arms"].items(), key=lambda kv: kv[1]["task_error_max"])
        raise DivergenceError(
            name,
            "task error",
            float(sc.duration),
            f"{arm['task_error_max']:.3g} m > tolerance {TASK_TOLERANCE:g} m: E1 did not "
            f"converge (goal out of reach, or a step too large); outputs in {out}/",
        )
    return 0


__all__ = [
    "TASK_TOLERANCE",
    "add_arguments",
    "convergence",
    "format_summary",
    "run",
    "write_timeseries",
]
