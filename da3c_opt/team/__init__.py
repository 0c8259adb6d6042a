"""Numeric planar team simulator: scenario, plant, desired signals, arms, setup, the loop and
its engines, metrics, logs.

``simulate(load_scenario("e2"), "aware")`` runs one scenario variant; ``build_setup`` and
``run(setup, hooks)`` are the same loop with hooks (:class:`TeamHooks`). Internals stay
importable by their full path (``da3c_opt.team.plant``, ``da3c_opt.team.generated``, …).
"""

from da3c_opt.team.io import write_csv, write_npz
from da3c_opt.team.logs import TeamRun
from da3c_opt.team.loop import ENGINES, TeamHooks, run, simulate
from da3c_opt.team.metrics import recovery_times, run_summary
from da3c_opt.team.scenario import Scenario, load_scenario
from da3c_opt.team.setup import TeamSetup, build_setup

__all__ = [
    "ENGINES",
    "Scenario",
    "TeamHooks",
    "TeamRun",
    "TeamSetup",
    "build_setup",
    "load_scenario",
    "recovery_times",
    "run",
    "run_summary",
    "simulate",
    "write_csv",
    "write_npz",
]
