"""``da3c sim e4``: options and output files of :mod:`da3c_opt.experiments.e4`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.cli import experiment_io as xio
from da3c_opt.experiments.e4 import event_times, run_e4, summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    xio.add_common_arguments(parser, "e4")
    xio.add_engine_argument(parser)


def run(args: argparse.Namespace) -> int:
    return xio.run_team_experiment(
        args, "e4", run_e4, summarise, _plots, _table, logs=lambda r: {"e4": r}, to_json=_to_json
    )


def _plots(r: Any, out: Path) -> None:
    from da3c_opt.plots.team import plot_e4

    plot_e4(r, event_times(r), out / "e4_state_inputs.png")


def _table(sc: Any, dur: float, out: Path, r: Any, summary: dict[str, Any]) -> None:
    rows = []
    for i, ph in enumerate(summary["phases"]):
        rows.append(
            [
                f"({i + 1}) {ph['start']:g}-{ph['end']:g} s",
                ph["mean_abs_error"],
                [ph["rms_input"][n] for n in r.robots],
                summary["recovery_time"][i - 1] if i > 0 else "-",
            ]
        )
    xio.print_table(
        f"E4 ({dur:g} s; paper: inputs rise after the mass step, fall after the friction step, "
        f"A takes over after 70 s) -> {out}",
        [
            "region",
            "mean |e| (x, y) [m/s]",
            "RMS |F| " + "/".join(r.robots) + " [N]",
            "recovery [s]",
        ],
        rows,
    )


def _to_json(summary: dict[str, Any]) -> dict[str, Any]:
    summary["recovery_time"] = [v if np.isfinite(v) else None for v in summary["recovery_time"]]
    return summary
