"""``da3c sim e4``: options and output files of :mod:`da3c_opt.experiments.e4`."""

from __future__ import annotations

import argparse

import numpy as np

from da3c_opt.cli import experiment_io as xio
from da3c_opt.experiments.e4 import event_times, run_e4, summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    xio.add_common_arguments(parser, "e4")
    xio.add_engine_argument(parser)


def run(args: argparse.Namespace) -> int:
    sc, dur, kw = xio.team_inputs(args, "e4")
    r = run_e4(sc, dur, **kw)
    summary = summarise(r)
    out = xio.out_dir(args, "e4")
    xio.write_logs({"e4": r}, out)
    if not getattr(args, "no_plot", False):
        from da3c_opt.plots.team import plot_e4

        plot_e4(r, event_times(r), out / "e4_state_inputs.png")
    if getattr(args, "json", False):
        summary["recovery_time"] = [v if np.isfinite(v) else None for v in summary["recovery_time"]]
        xio.print_json(summary)
        return 0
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
    return 0
