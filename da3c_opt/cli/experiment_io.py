"""Shared command-line plumbing of ``da3c sim e2|e3|e4``: options, outputs, tables, JSON."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from da3c_opt.errors import InvalidInputError
from da3c_opt.team.scenario import Scenario, load_scenario


def add_common_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """``--duration``, ``--scenario``, ``--saturation``, ``--drop``, ``--delay``, ``--no-plot``,
    ``--no-progress`` (``--json`` and ``--out`` come from the dispatcher)."""
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument(
        "--scenario", default=name, help=f"scenario TOML file or built-in name (default {name})"
    )
    parser.add_argument(
        "--saturation", choices=("box", "polytope"), default=None, help="saturation variant"
    )
    parser.add_argument("--drop", type=float, default=None, help="bus drop probability")
    parser.add_argument("--delay", type=float, default=None, help="bus delay [s]")
    parser.add_argument(
        "--preset",
        choices=("paper", "tuned"),
        default=None,
        help="gains and friction reading: 'paper' (the paper's values, Γ = 1 where it gives "
        "none) or 'tuned' (default: the scenario file's values; docs/evaluation.md)",
    )
    parser.add_argument(
        "--path-feedback",
        type=float,
        default=None,
        metavar="KP",
        help="feed the position error into the reference, gain KP [1/s] (beyond the paper; "
        "default off)",
    )
    parser.add_argument(
        "--adaptation",
        default=None,
        help="adaptation law of every controller: paper, projection, sigma, e_mod, normalized, "
        "robust (default: the scenario's; see docs/robust-adaptation.md)",
    )
    parser.add_argument(
        "--exchange", default=None, help="use of the messages' age: paper, discard, compensate"
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_engine_argument(parser: argparse.ArgumentParser) -> None:
    """``--engine`` of the numeric team experiments (E2, E3, E4)."""
    parser.add_argument(
        "--engine",
        choices=("python", "generated", "casadi", "auto"),
        default="auto",
        help="simulator engine: 'auto' (default: the generated-code fast path where it covers "
        "the run, else the Python reference; the output says which ran and why), 'python', "
        "'generated'",
    )


def scenario_from_args(args: argparse.Namespace, name: str) -> Scenario:
    """Load the scenario and apply ``--drop`` / ``--delay`` / ``--adaptation`` /
    ``--exchange``."""
    import dataclasses

    from da3c_opt.team.controllers import with_adaptation
    from da3c_opt.team.scenario import BusSpec

    sc = load_scenario(getattr(args, "scenario", None) or name)
    preset = getattr(args, "preset", None)
    if preset is not None:
        from da3c_opt.evaluation.presets import apply_preset

        sc = apply_preset(sc, preset)
    names = {"adaptation": getattr(args, "adaptation", None)}
    names["exchange"] = getattr(args, "exchange", None)
    try:
        sc = with_adaptation(sc, names["adaptation"], names["exchange"])
    except InvalidInputError as exc:
        raise InvalidInputError(f"--{exc.argument}", exc.expected, exc.value) from None
    drop = getattr(args, "drop", None)
    delay = getattr(args, "delay", None)
    if drop is not None or delay is not None:
        b = sc.bus
        if drop is not None and not 0.0 <= drop < 1.0:
            raise InvalidInputError("--drop", "a probability in [0, 1)", drop)
        if delay is not None and not (math.isfinite(delay) and delay >= 0.0):
            raise InvalidInputError("--delay", "a finite, non-negative delay [s]", delay)
        sc = dataclasses.replace(
            sc,
            bus=BusSpec(
                drop=b.drop if drop is None else float(drop),
                delay=b.delay if delay is None else float(delay),
                seed=b.seed,
            ),
        )
    return sc


def duration_from_args(args: argparse.Namespace, sc: Scenario) -> float:
    d = getattr(args, "duration", None)
    if d is None:
        return sc.duration
    if not d > 0.0:
        raise InvalidInputError("--duration", "a positive duration [s]", d)
    return float(d)


def team_inputs(args: argparse.Namespace, name: str) -> tuple[Scenario, float, dict[str, Any]]:
    """The scenario, the duration [s] and the keyword arguments (``saturation``, ``progress``
    and, for the experiments with ``--engine``, ``engine``) of ``run_<name>``."""
    sc = scenario_from_args(args, name)
    kw: dict[str, Any] = {
        "saturation": getattr(args, "saturation", None),
        "progress": show_progress(args),
    }
    if hasattr(args, "engine"):
        kw["engine"] = args.engine
    gain = path_feedback_gain(args, sc)
    if gain > 0.0:
        from da3c_opt.evaluation.path_feedback import PathFeedback

        kw["hooks"] = [PathFeedback(gain)]
    return sc, duration_from_args(args, sc), kw


def path_feedback_gain(args: argparse.Namespace, sc: Scenario) -> float:
    """K_p [1/s] of the position feedback: ``--path-feedback``, else the ``--preset``'s
    ``evaluation.path_feedback`` in the scenario file, else 0 (off)."""
    gain = getattr(args, "path_feedback", None)
    if gain is not None:
        if not gain >= 0.0:
            raise InvalidInputError("--path-feedback", "a non-negative gain [1/s]", gain)
        return float(gain)
    preset = getattr(args, "preset", None)
    if preset is None:
        return 0.0
    from da3c_opt.evaluation.presets import preset_value

    return float(preset_value(sc, preset, "evaluation.path_feedback", 0.0))


def out_dir(args: argparse.Namespace, name: str) -> Path:
    """``<--out>/<name>``, created."""
    p = Path(getattr(args, "out", "da3c_out")) / name
    p.mkdir(parents=True, exist_ok=True)
    return p


def write_logs(runs: dict[str, Any], out: Path) -> None:
    """``<stem>.npz`` and ``<stem>.csv`` in ``out`` of every ``{stem: TeamRun}``."""
    from da3c_opt.team.io import write_csv, write_npz

    for stem, r in runs.items():
        write_npz(r, out / f"{stem}.npz")
        write_csv(r, out / f"{stem}.csv")


def run_team_experiment(
    args: argparse.Namespace,
    name: str,
    run: Callable[..., Any],
    summarise: Callable[[Any], dict[str, Any]],
    plots: Callable[[Any, Path], None],
    table: Callable[[Scenario, float, Path, Any, dict[str, Any]], None],
    *,
    logs: Callable[[Any], dict[str, Any]] | None = None,
    to_json: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> int:
    """The body of ``da3c sim e2|e3|e4``: ``run_<name>`` on the options, the logs
    (``logs(runs)``: ``{stem: TeamRun}``, default ``<name>_<variant>`` of ``{variant: TeamRun}``)
    and, unless ``--no-plot``, the figures in ``<--out>/<name>``; then one JSON object
    (``--json``) or the tables. Both hold the same-metric comparison of aware, agnostic and the
    oracle (:func:`da3c_opt.evaluation.compare.experiment_table`): JSON keys ``scenario``,
    ``preset``, ``path_feedback``, ``duration`` and ``controllers`` next to the experiment's own
    summary, and ``engine`` / ``engine_reason`` (``{stem: ...}``: the engine that ran each log
    and why ``auto`` fell back to Python, else null; the tables end with the same in one line).
    Returns the exit code."""
    from da3c_opt.evaluation.compare import experiment_table, print_same_metric_table

    sc, dur, kw = team_inputs(args, name)
    runs = run(sc, dur, **kw)
    summary = summarise(runs)
    out = out_dir(args, name)
    stems = logs(runs) if logs else {f"{name}_{k}": r for k, r in runs.items()}
    write_logs(stems, out)
    if not getattr(args, "no_plot", False):
        plots(runs, out)
    controllers = experiment_table(name, sc, dur, runs, run, kw)
    if getattr(args, "json", False):
        obj = summary if to_json is None else to_json(summary)
        obj.update(
            scenario=sc.name,
            preset=getattr(args, "preset", None) or "file",
            path_feedback=path_feedback_gain(args, sc),
            duration=dur,
            controllers=controllers,
            engine={k: r.engine for k, r in stems.items()},
            engine_reason={k: r.engine_reason for k, r in stems.items()},
        )
        print_json(obj)
    else:
        table(sc, dur, out, runs, summary)
        print_same_metric_table(controllers)
        print_engines(stems)
    return 0


def print_engines(runs: dict[str, Any]) -> None:
    """One line on stdout: the engine of every ``{stem: TeamRun}`` and, where ``engine="auto"``
    fell back to the Python loop, why."""
    print(
        "engine: "
        + ", ".join(
            f"{k} {r.engine}" + (f" ({r.engine_reason})" if r.engine_reason else "")
            for k, r in runs.items()
        )
    )


def show_progress(args: argparse.Namespace) -> bool:
    return not getattr(args, "no_progress", False) and sys.stderr.isatty()


def print_json(obj: Any) -> None:
    """Exactly one JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")


def fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4f}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(fmt(x) for x in v) + ")"
    return str(v)


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """A plain aligned text table on stdout."""
    cells = [list(header)] + [[fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    print(title)
    for i, r in enumerate(cells):
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
        if i == 0:
            print("  " + "  ".join("-" * w for w in widths))
