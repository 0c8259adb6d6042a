"""``da3c sim e2``: options and output files of :mod:`da3c_opt.experiments.e2`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from da3c_opt.cli import experiment_io as xio
from da3c_opt.experiments.e2 import PAPER, run_e2, summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    xio.add_common_arguments(parser, "e2")
    xio.add_engine_argument(parser)


def run(args: argparse.Namespace) -> int:
    return xio.run_team_experiment(args, "e2", run_e2, summarise, _plots, _table)


def _plots(runs: Any, out: Path) -> None:
    from da3c_opt.plots.team import plot_e2_state, plot_inputs

    plot_e2_state(runs["aware"], runs["agnostic"], out / "e2_state.png")
    plot_inputs(
        runs["agnostic"], out / "e2_inputs_agnostic.png", "E2: ability-agnostic inputs (Fig. 5)"
    )
    plot_inputs(runs["aware"], out / "e2_inputs_aware.png", "E2: ability-aware inputs (Fig. 6)")


def _table(sc: Any, dur: float, out: Path, runs: Any, summary: dict[str, Any]) -> None:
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
    xio.print_table(
        f"E2 ({dur:g} s at {1 / sc.dt:g} Hz; errors [m/s] per axis x, y) -> {out}",
        ["variant", "mean |e| (ours)", "paper", "mean |dev from desired|", "max |F|/F_max", "msgs"],
        rows,
    )
