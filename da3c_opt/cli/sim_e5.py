"""``da3c sim e5``: the PyBullet heterogeneous team (paper Sec. V-C,
:mod:`da3c_opt.experiments.e5`); options shared with ``da3c demo``."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError
from da3c_opt.experiments.e5_config import E5Config, load_config
from da3c_opt.experiments.e5_result import E5Result


def format_summary(result: E5Result) -> str:
    """A human-readable summary table."""
    s = result.summary()
    lines = [
        f"E5 PyBullet team: {s['duration']:.1f} s simulated at 500 Hz, "
        f"real-time factor {s['real_time_factor']:.2f}x wall-clock, "
        f"{s['cpu_real_time_factor']:.2f}x CPU time (DIRECT mode)",
        f"{'robot':<6}{'model':<20}{'control':<12}{'max |F| after 3 s [N]':>24}{'limit [N]':>11}"
        f"{'delta [N]':>11}{'max tau/tau_max':>17}",
    ]
    for lab, r in s["robots"].items():
        lines.append(
            f"{lab:<6}{r['robot']:<20}{r['control']:<12}{r['max_force']:>24.3f}"
            f"{r['force_limit']:>11.1f}{r['delta']:>11.1f}{r['max_torque_ratio']:>17.3f}"
        )
    e = s["mean_abs_error"]
    dv = s["mean_abs_deviation"]
    lines.append(f"mean |velocity error| vs modified reference: x {e[0]:.4f}, y {e[1]:.4f} m/s")
    lines.append(f"mean |velocity deviation| vs desired:        x {dv[0]:.4f}, y {dv[1]:.4f} m/s")
    lines.append(
        f"deficiency messages: {s['messages']}; torque-limit excesses: {s['torque_violations']}; "
        f"logs finite: {s['finite']}"
    )
    lines += [f"note: {n}" for n in result.notes[:10]]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``da3c sim e5`` / ``da3c demo`` (besides ``--json`` and ``--out``)."""
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--scenario", default=None, help="E5 scenario TOML (default built-in)")
    parser.add_argument(
        "--gui", action="store_true", help="open the PyBullet GUI (needs a display)"
    )
    parser.add_argument("--gif", action="store_true", help="render a headless animation e5.gif")
    parser.add_argument(
        "--shutdown",
        default=None,
        metavar="LABEL@T",
        help="switch robot LABEL off at time T [s], e.g. C@10",
    )
    from da3c_opt.bullet.compiled_step import ENGINES

    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default="auto",
        help="'auto' (default): the controllers and motion laws as generated C where covered, "
        "else Python; 'generated', 'motion' (only the motion laws compiled), 'python'",
    )
    add_compare_argument(parser)


def add_compare_argument(parser: argparse.ArgumentParser) -> None:
    """``--compare``: also run the ability-agnostic controller on the same world."""
    parser.add_argument(
        "--compare",
        action="store_true",
        help="also run the ability-agnostic controller on the same world (doubles the run "
        "time) and report both with the same metrics",
    )


def evaluation_keys(args: argparse.Namespace, cfg: E5Config, result: E5Result) -> dict[str, Any]:
    """The same-metric keys of the JSON (:func:`da3c_opt.evaluation.e5.e5_table`); with
    ``--compare`` the agnostic run is made here (no outputs written for it)."""
    from da3c_opt.evaluation.e5 import e5_table
    from da3c_opt.experiments.e5 import run_e5

    agnostic = run_e5(replace(cfg, aware=False)) if getattr(args, "compare", False) else None
    name = getattr(args, "scenario", None) or "e5"
    return e5_table(result, agnostic, scenario=str(name))


def config_from_args(args: argparse.Namespace, default_duration: float | None = None) -> E5Config:
    """The scenario the CLI options describe."""
    cfg = load_config(args.scenario) if getattr(args, "scenario", None) else E5Config()
    changes: dict[str, Any] = {}
    dur = args.duration if args.duration is not None else default_duration
    if dur is not None:
        if not (isinstance(dur, (int, float)) and np.isfinite(dur) and dur > 0):
            raise InvalidInputError("duration", "a positive simulated time [s]", dur)
        changes["duration"] = float(dur)
    if getattr(args, "gui", False):
        changes["world"] = replace(cfg.world, gui=True)
    sd = getattr(args, "shutdown", None)
    if sd:
        lab, _, ts = str(sd).partition("@")
        try:
            changes["shutdown"] = (lab, float(ts))
        except ValueError:
            raise InvalidInputError("shutdown", "LABEL@TIME, e.g. C@10", sd) from None
    return replace(cfg, **changes) if changes else cfg


def run(args: argparse.Namespace) -> int:
    """``da3c sim e5``: run, print the summary (or JSON), write outputs to ``--out``."""
    from da3c_opt.experiments.e5 import run_with_outputs

    cfg = config_from_args(args)
    result, paths = run_with_outputs(
        cfg,
        args.out,
        progress=not args.json,
        gif=bool(getattr(args, "gif", False)),
        engine=getattr(args, "engine", "auto"),
    )
    print_result(args, cfg, result, paths, result.summary() if args.json else None)
    return 0


def print_result(args: argparse.Namespace, cfg: Any, result: Any, paths: Any, summary: Any) -> None:
    """With ``--json``, ``summary`` (a dict) plus the evaluation keys as one JSON line; else the
    text summary and the output files (``da3c sim e5`` and ``da3c demo``)."""
    if args.json:
        summary.update(evaluation_keys(args, cfg, result))
        print(json.dumps(summary))
    else:
        print(format_summary(result))
        for kind, p in paths.items():
            print(f"{kind}: {p}")


__all__ = [
    "add_arguments",
    "add_compare_argument",
    "config_from_args",
    "evaluation_keys",
    "format_summary",
    "run",
]
