"""Experiment E2 (paper Sec. V-A-2): ability-aware (DA3C) vs ability-agnostic adaptive control.

Three robots with F_max = [1, 1] N each push a 20 kg object with the reference input
F_t* = 4 [sin 0.4t, sin 0.3t] N; the controllers start from 80 % of the object's parameters.
``aware``: DA3C (µ-modification, deficiency broadcast, modified reference). ``agnostic``: the
same adaptive controller without deficiency feedback, its output clipped to F_max.
Paper: aware mean tracking error 0.009 / 0.013 m/s (x / y) against the modified reference.
"""

from __future__ import annotations

import argparse
from typing import Any

from da3c_opt.cli.experiment_io import (
    add_common_arguments,
    add_engine_argument,
    duration_from_args,
    out_dir,
    print_json,
    print_table,
    scenario_from_args,
    show_progress,
)

PAPER = {"aware": {"mean_abs_error": [0.009, 0.013]}}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "e2")
    add_engine_argument(parser)


def run_e2(
    scenario: Any = "e2",
    duration: float | None = None,
    saturation: str | None = None,
    progress: bool = False,
    engine: str = "python",
) -> dict[str, Any]:
    """Run both variants; returns ``{"aware": TeamRun, "agnostic": TeamRun}``."""
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return {
        v: simulate(
            sc,
            v,
            aware=(v == "aware"),
            saturation=saturation,
            duration=duration,
            progress=progress,
            engine=engine,
        )
        for v in ("aware", "agnostic")
    }


def summarise(runs: dict[str, Any]) -> dict[str, Any]:
    from da3c_opt.team.metrics import run_summary

    return {k: run_summary(r) for k, r in runs.items()}


def run(args: argparse.Namespace) -> int:
    from da3c_opt.team.io import write_csv, write_npz

    sc = scenario_from_args(args, "e2")
    dur = duration_from_args(args, sc)
    runs = run_e2(
        sc,
        dur,
        getattr(args, "saturation", None),
        show_progress(args),
        getattr(args, "engine", "auto"),
    )
    summary = summarise(runs)
    out = out_dir(args, "e2")
    for k, r in runs.items():
        write_npz(r, out / f"e2_{k}.npz")
        write_csv(r, out / f"e2_{k}.csv")
    if not getattr(args, "no_plot", False):
        from da3c_opt.plots.team import plot_e2_state, plot_inputs

        plot_e2_state(runs["aware"], runs["agnostic"], out / "e2_state.png")
        plot_inputs(
            runs["agnostic"], out / "e2_inputs_agnostic.png", "E2: ability-agnostic inputs (Fig. 5)"
        )
        plot_inputs(runs["aware"], out / "e2_inputs_aware.png", "E2: ability-aware inputs (Fig. 6)")
    if getattr(args, "json", False):
        print_json(summary)
        return 0
    rows = []
    for k in ("aware", "agnostic"):
        s = summary[k]
        paper = PAPER.get(k, {}).get("mean_abs_error", "-")
        rows.append(
            [
                k,
                s["mean_abs_error"],
                paper,
                s["mean_abs_deviation"],
                s["max_force_ratio"],
                s["messages"],
            ]
        )
    print_table(
        f"E2 ({dur:g} s at {1 / sc.dt:g} Hz; errors [m/s] per axis x, y) -> {out}",
        ["variant", "mean |e| (ours)", "paper", "mean |dev from desired|", "max |F|/F_max", "msgs"],
        rows,
    )
    return 0
