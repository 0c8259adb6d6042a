"""Experiment E4 (paper Sec. V-B): DA3C adapting on the fly.

E3's circle; the true mass goes 20 → 30 kg at 30 s, the friction coefficient 0.2 → 0.1 at 50 s,
robot B's force limit drops to 1/3 and robot C is switched off at 70 s. The controllers are never
told. Reported per region ①–④ of the paper's Fig. 9: mean |e| (x, y) against the modified
reference and each robot's RMS input ‖F_applied‖; and the recovery time after each event
(:func:`da3c_opt.team.metrics.recovery_times`).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def run_e4(
    scenario: Any = "e4",
    duration: float | None = None,
    saturation: str | None = None,
    progress: bool = False,
    engine: str = "auto",
    hooks: Any = (),
    aware: bool = True,
) -> Any:
    """One DA3C run of the scenario (a :class:`~da3c_opt.team.logs.TeamRun`); ``hooks``: extra
    team-loop hooks; ``aware=False``: the ability-agnostic baseline instead."""
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return simulate(
        sc,
        "e4" if aware else "e4_agnostic",
        aware=aware,
        saturation=saturation,
        duration=duration,
        progress=progress,
        engine=engine,
        hooks=hooks,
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


__all__ = ["event_times", "run_e4", "summarise"]
