"""Experiment E2 (paper Sec. V-A-2): ability-aware (DA3C) vs ability-agnostic adaptive control.

Three robots with F_max = [1, 1] N each push a 20 kg object with the reference input
F_t* = 4 [sin 0.4t, sin 0.3t] N; the controllers start from 80 % of the object's parameters.
``aware``: DA3C (µ-modification, deficiency broadcast, modified reference). ``agnostic``: the
same adaptive controller without deficiency feedback, its output clipped to F_max.
Paper: aware mean tracking error 0.009 / 0.013 m/s (x / y) against the modified reference.
"""

from __future__ import annotations

from typing import Any

PAPER = {"aware": {"mean_abs_error": [0.009, 0.013]}}


def run_e2(
    scenario: Any = "e2",
    duration: float | None = None,
    saturation: str | None = None,
    progress: bool = False,
    engine: str = "auto",
    hooks: Any = (),
) -> dict[str, Any]:
    """Run both variants; returns ``{"aware": TeamRun, "agnostic": TeamRun}`` (``hooks``: extra
    team-loop hooks, e.g. :class:`~da3c_opt.evaluation.path_feedback.PathFeedback`)."""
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
            hooks=hooks,
        )
        for v in ("aware", "agnostic")
    }


def summarise(runs: dict[str, Any]) -> dict[str, Any]:
    from da3c_opt.team.metrics import run_summary

    return {k: run_summary(r) for k, r in runs.items()}


__all__ = ["PAPER", "run_e2", "summarise"]
