"""``da3c sim e2``: options and output files of :mod:`da3c_opt.experiments.e2`."""

from __future__ import annotations

import argparse

from da3c_opt.cli import experiment_io as xio
from da3c_opt.experiments.e2 import PAPER, run_e2, summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    xio.add_common_arguments(parser, "e2")
    xio.add_engine_argument(parser)


def run(args: argparse.Namespace) -> int:
    sc, dur, kw = xio.team_inputs(args, "e2")
    runs = run_e2(sc, dur, **kw)
    summary = summarise(runs)
    out = xio.out_dir(args, "e2")
    xio.write_logs({f"e2_{k}": r for k, r in runs.items()}, out)
    if not getattr(args, "no_plot", False):
        from da3c_opt.plots.team import plot_e2_state, plot_inputs

        plot_e2_state(runs["aware"], runs["agnostic"], out / "e2_state.png")
        plot_inputs(
            runs["agnostic"], out / "e2_inputs_agnostic.png", "E2: ability-agnostic inputs (Fig. 5)"
        )
        plot_inputs(runs["aware"], out / "e2_inputs_aware.png", "E2: ability-aware inputs (Fig. 6)")
    if getattr(args, "json", False):
        xio.print_json(summary)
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
    xio.print_table(
        f"E2 ({dur:g} s at {1 / sc.dt:g} Hz; errors [m/s] per axis x, y) -> {out}",
        ["variant", "mean |e| (ours)", "paper", "mean |dev from desired|", "max |F|/F_max", "msgs"],
        rows,
    )
    return 0
