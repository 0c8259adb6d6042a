"""``da3c sim e3``: options and output files of :mod:`da3c_opt.experiments.e3`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from da3c_opt.cli import experiment_io as xio
from da3c_opt.experiments.e3 import PAPER, VARIANTS, run_e3, summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    xio.add_common_arguments(parser, "e3")
    xio.add_engine_argument(parser)


def run(args: argparse.Namespace) -> int:
    return xio.run_team_experiment(args, "e3", run_e3, summarise, _plots, _table)


def _plots(runs: Any, out: Path) -> None:
    from da3c_opt.plots.team import plot_e3

    plot_e3(runs["with"], runs["without"], out / "e3_errors_inputs.png")


def _table(sc: Any, dur: float, out: Path, runs: Any, summary: dict[str, Any]) -> None:
    rows = [
        [
            k,
            summary[k]["mean_abs_deviation"],
            PAPER[k],
            summary[k]["mean_abs_error"],
            summary[k]["max_force_ratio"],
            summary[k]["max_torque_ratio"],
            summary[k]["messages"],
        ]
        for k in VARIANTS
    ]
    xio.print_table(
        f"E3 ({dur:g} s; errors [m/s] per axis x, y) -> {out}",
        [
            "optimisation",
            "mean |dev from circle|",
            "paper",
            "mean |e| vs modified ref",
            "max |F|/F_kmax",
            "max |tau|/tau_max",
            "msgs",
        ],
        rows,
    )
