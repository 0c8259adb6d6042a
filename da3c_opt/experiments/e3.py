"""Experiment E3 (paper Sec. V-A-3): DA3C with and without null-space manipulability optimisation.

The planar arms planar4_a/b/c hold E2's object and move it on the circle
v_x = −0.1·π/6·sin(πt/6), v_y = 0.1·π/6·cos(πt/6) m/s, ω = 0. Each arm's per-axis force limit
is the largest box inside its force polytope in its current configuration and motion
(:mod:`da3c_opt.team.arms`); ``with`` adds the null-space tracking of a spherical nominal
ellipsoid (``eqn:null_space_geometry_tracking``). Paper: mean tracking error (0.0138, 0.0143) m/s
with, (0.0138, 0.0301) m/s without.
"""

from __future__ import annotations

from typing import Any

import numpy as np

PAPER = {"with": [0.0138, 0.0143], "without": [0.0138, 0.0301]}
VARIANTS = ("with", "without")


def run_e3(
    scenario: Any = "e3",
    duration: float | None = None,
    saturation: str | None = None,
    progress: bool = False,
    hooks: Any = (),
    aware: bool = True,
    engine: str = "auto",
) -> dict[str, Any]:
    """Run both variants; returns ``{"with": TeamRun, "without": TeamRun}`` (``hooks``: extra
    team-loop hooks; ``aware=False``: the ability-agnostic baseline on the same arms; ``engine``:
    as :func:`da3c_opt.team.loop.simulate`)."""
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return {
        v: simulate(
            sc,
            v,
            aware=aware,
            optimise=(v == "with"),
            saturation=saturation,
            duration=duration,
            progress=progress,
            engine=engine,
            hooks=hooks,
        )
        for v in VARIANTS
    }


def torque_ratio(run: Any) -> float:
    """Largest |τ_i| / τmax_i over time, arms and joints, τ = bias + Jᵀ F_applied."""
    return float(np.max(np.abs(run.tau) / run.tau_max[None, :, :]))


def summarise(runs: dict[str, Any]) -> dict[str, Any]:
    from da3c_opt.team.metrics import run_summary

    out = {}
    for k, r in runs.items():
        s = run_summary(r)
        s["max_torque_ratio"] = torque_ratio(r)
        s["mean_F_kmax"] = {
            name: [float(v) for v in r.F_max[:, j].mean(axis=0)] for j, name in enumerate(r.robots)
        }
        out[k] = s
    return out


__all__ = ["PAPER", "VARIANTS", "run_e3", "summarise", "torque_ratio"]
