"""Experiment E4 (paper Sec. V-B): DA3C adapting on the fly.

E3's circle; the true mass goes 20 → 30 kg at 30 s, the friction coefficient 0.2 → 0.1 at 50 s,
robot B's force limit drops to 1/3 and robot C is switched off at 70 s. The controllers are never
told. Reported per region ①–④ of the paper's Fig. 9: mean |e| (x, y) against the modified
reference and each robot's RMS input ‖F_applied‖; and the recovery time after each event
(:func:`da3c_opt.team.metrics.recovery_times`).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "e4")
    add_engine_argument(parser)


def run_e4(
    scenario: Any = "e4",
    duration: float | None = None,
    saturation: str | None = None,
    progress: bool = False,
    engine: str = "python",
) -> Any:
    """One DA3C run of the scenario (a :class:`~da3c_opt.team.logs.TeamRun`)."""
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return simulate(
        sc, "e4", saturation=saturation, duration=duration, progress=progress, engine=engine
    )


def event_times(run: Any) -> list[float]:
    """Distinct event times inside the run [s]."""
    return sorted({float(e[0]) for e in run.events if e[0] < run.t[-1]})


def summarise(run: Any) -> dict[str, Any]:
    """``{"phases": [...], "recovery_time": [...], "events": [...], "messages": n}``."""
    from da3c_opt.team.metrics import mean_abs, recovery_times, rms

    ev = event_times(run)
    edges = [float(run.t[0]), *ev, float(run.t[-1]) + run.dt]
    ref = run.xdot_team_ref
    phases = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (run.t >= a) & (run.t < b)
        phases.append(
            {
                "start": a,
                "end": min(b, float(run.t[-1])),
                "mean_abs_error": [float(v) for v in mean_abs(run.xdot[m, :2], ref[m, :2])],
                "mean_abs_deviation": [
                    float(v) for v in mean_abs(run.xdot[m, :2], run.xdot_des[m, :2])
                ],
                "rms_input": {
                    name: float(rms(np.linalg.norm(run.F_applied[m, k], axis=1)))
                    for k, name in enumerate(run.robots)
                },
            }
        )
    err = np.linalg.norm(run.xdot[:, :2] - ref[:, :2], axis=1)
    rec = recovery_times(run.t, err, ev) if ev else []
    return {
        "phases": phases,
        "recovery_time": [r.recovery_time for r in rec],
        "recovery": [
            {"t_event": r.t_event, "pre_level": r.pre_level, "peak": r.peak, "t_peak": r.t_peak}
            for r in rec
        ],
        "events": [list(e) for e in run.events],
        "messages": int(run.messages),
        "max_force_ratio": float(
            np.max(np.where(run.active[:, :, None], np.abs(run.F_applied) / run.F_max, 0.0))
        ),
    }


def run(args: argparse.Namespace) -> int:
    from da3c_opt.team.io import write_csv, write_npz

    sc = scenario_from_args(args, "e4")
    dur = duration_from_args(args, sc)
    r = run_e4(
        sc,
        dur,
        getattr(args, "saturation", None),
        show_progress(args),
        getattr(args, "engine", "auto"),
    )
    summary = summarise(r)
    out = out_dir(args, "e4")
    write_npz(r, out / "e4.npz")
    write_csv(r, out / "e4.csv")
    if not getattr(args, "no_plot", False):
        from da3c_opt.plots.team import plot_e4

        plot_e4(r, event_times(r), out / "e4_state_inputs.png")
    if getattr(args, "json", False):
        summary["recovery_time"] = [v if np.isfinite(v) else None for v in summary["recovery_time"]]
        print_json(summary)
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
    print_table(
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
