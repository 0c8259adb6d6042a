"""Long runs of E2, E3 and E4 (e.g. 600 s) with a preset and a bus delay: bounded or not.

Usage::

    python sims/long_runs.py e3 --variant with --delay 0.1 --duration 600 --out DIR
    python sims/long_runs.py e2 --delay 0.1 --duration 600 --out DIR

Runs the aware team (DA3C) of the scenario with the preset's gains, adaptation law and position
feedback (``--preset``, default ``tuned``; ``--path-feedback`` overrides K_p) on the Python
engine (the only one with arms and a delayed bus), for the whole duration. A run an arm's
capability or a controller stops is kept up to the stop (``t_stop`` and the error message in the
result). Writes ``DIR/<id>.json`` (the summary below) and ``DIR/<id>.csv`` (a time series at
``--csv-rate`` Hz: object pose and velocity, ‖e‖ against the team's reference, path error,
each robot's F_kmax and the largest torque ratio).

Summary (JSON): ``completed``, ``t_end``, ``t_stop``, ``stop``; ``bounded`` (completed, every
value finite, the applied forces within their limits and the torques within τmax, ‖ẋ_o‖ <= 3 and
‖e‖ <= 2 times the largest desired speed: the criterion of ``docs/reliability.md``'s faults);
``error`` ‖ẋ_o − ẋ_ref‖ (x, y) against the team's reference [m/s]: mean over the first and the
last 60 s and max; ``deviation`` mean |ẋ − ẋ_des| per axis [m/s] over the run; ``path_error``
(mean, max, final [m]); ``commanded_ratio_max`` (largest |F_nominal| / F_max before saturation);
``applied_ratio_max``; ``torque_ratio_max`` (arms); ``messages``; ``wall_s``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import Da3cError, InfeasibleError
from da3c_opt.evaluation.metrics import controller_metrics, desired_path
from da3c_opt.evaluation.path_feedback import PathFeedback
from da3c_opt.evaluation.presets import apply_preset, preset_value
from da3c_opt.team.loop import TeamHooks
from da3c_opt.team.loop import run as run_loop
from da3c_opt.team.scenario import BusSpec, load_scenario
from da3c_opt.team.setup import build_setup


class KeepOnStop(TeamHooks):
    """Ends the run at the first error, keeping the steps done, and remembers when and why."""

    def __init__(self) -> None:
        self.t_stop: float | None = None
        self.message: str | None = None

    def stop_on_error(self, k: int, t: float, exc: Da3cError) -> bool:
        self.t_stop, self.message = float(t), str(exc)
        return True


class Checkpoint(TeamHooks):
    """Writes ``{"t_reached", "partial"}`` to ``path`` every ``every`` steps, so a run stopped
    from outside still says how far it got."""

    def __init__(self, path: Path, every: int = 5000) -> None:
        self.path, self.every = path, every

    def after_step(self, k: int, setup: Any) -> None:
        if k % self.every == 0:
            self.path.write_text(json.dumps({"t_reached": (k + 1) * setup.dt, "partial": True}))


def _window_mean(t: Any, e: Any, t0: float, t1: float) -> float | None:
    sel = (t >= t0) & (t < t1)
    return float(e[sel].mean()) if np.any(sel) else None


def summarise(run: Any, stop: KeepOnStop, duration: float) -> dict[str, Any]:
    """The JSON summary of one long run (module docstring)."""
    t = run.t
    e = np.linalg.norm(run.xdot[:, :2] - run.xdot_team_ref[:, :2], axis=1)
    act = np.asarray(run.active, dtype=bool)
    lim = np.maximum(run.F_max, 1e-12)
    applied = np.abs(run.F_applied) / lim
    commanded = np.abs(run.F_nominal) / lim
    v_des = float(np.max(np.linalg.norm(run.xdot_des[:, :2], axis=1)))
    p_err = np.linalg.norm(run.pose[:, :2] - desired_path(t, run.xdot_des, run.pose[0]), axis=1)
    tau_ratio = None
    if run.tau is not None:
        tau_ratio = float(np.max(np.abs(run.tau) / run.tau_max[None]))
    finite = all(
        bool(np.all(np.isfinite(a)))
        for a in (run.pose, run.xdot, run.F_applied, run.F_nominal, run.xdot_ref)
    )
    completed = stop.t_stop is None
    applied_max = float(np.max(applied[act])) if np.any(act) else 0.0
    within = applied_max <= 1.0 + 1e-9 and (tau_ratio is None or tau_ratio <= 1.0 + 1e-9)
    small = float(np.max(np.linalg.norm(run.xdot[:, :2], axis=1))) <= 3 * v_des and (
        float(e.max()) <= 2 * v_des
    )
    t_end = float(t[-1])
    return {
        "completed": completed,
        "duration": duration,
        "t_end": t_end,
        "t_stop": stop.t_stop,
        "stop": stop.message,
        "bounded": bool(completed and finite and within and small),
        "error": {
            "first_60s": _window_mean(t, e, 0.0, 60.0),
            "last_60s": _window_mean(t, e, t_end - 60.0, t_end + 1.0),
            "max": float(e.max()),
            "final": float(e[-1]),
        },
        "deviation": [float(v) for v in np.abs(run.xdot[:, :2] - run.xdot_des[:, :2]).mean(0)],
        "path_error": {
            "mean": float(p_err.mean()),
            "max": float(p_err.max()),
            "final": float(p_err[-1]),
        },
        "commanded_ratio_max": float(np.max(commanded[act])) if np.any(act) else 0.0,
        "applied_ratio_max": applied_max,
        "torque_ratio_max": tau_ratio,
        "max_desired_speed": v_des,
        "messages": int(run.messages),
        "first_60s": _first_window(run, 60.0),
    }


def _first_window(run: Any, t1: float) -> dict[str, Any]:
    """Deviation, error, torque ratio and mean F_kmax over [0, t1) (to compare with short runs)."""
    m = controller_metrics(run, 0.0, t1)
    sel = run.t < t1
    return {
        "deviation": m["deviation_from_desired"]["mean_abs"],
        "error": m["error_vs_own_reference"]["mean_abs"],
        "torque_ratio_max": m["torque_ratio_max"],
        "path_error": m["path_error"],
        "saturated_fraction": m["saturated_fraction"],
        "mean_F_kmax": [[float(v) for v in f] for f in run.F_max[sel].mean(axis=0)],
        "messages": int(np.count_nonzero(run.sent[sel])),
    }


def write_csv(run: Any, path: Path, rate: float) -> None:
    """The time series of one run at ``rate`` Hz (module docstring)."""
    step = max(1, round(1.0 / (rate * run.dt)))
    t = run.t
    e = np.linalg.norm(run.xdot[:, :2] - run.xdot_team_ref[:, :2], axis=1)
    p_err = np.linalg.norm(run.pose[:, :2] - desired_path(t, run.xdot_des, run.pose[0]), axis=1)
    tau = None
    if run.tau is not None:
        tau = np.max(np.abs(run.tau) / run.tau_max[None], axis=(1, 2))
    names = list(run.robots)
    head = ["t", "x", "y", "theta", "vx", "vy", "error", "path_error"]
    head += [f"Fmax_{n}_{a}" for n in names for a in "xy"]
    head += ["torque_ratio"] if tau is not None else []
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        for i in range(0, t.size, step):
            row = [t[i], *run.pose[i], *run.xdot[i, :2], e[i], p_err[i], *run.F_max[i].ravel()]
            row += [tau[i]] if tau is not None else []
            w.writerow([f"{v:.6g}" for v in row])


def _stop_after(arms: Any, deadline: float) -> None:
    """Make the arms' sampling raise once the wall clock passes ``deadline``, so the run ends
    there like a stopped run (kept up to the stop, ``stop`` names the budget)."""
    sample = arms.sample

    def sample_until(pose: Any, xdot: Any, dt: float) -> Any:
        if time.time() > deadline:
            raise InfeasibleError("wall-clock budget", "the run was stopped for time")
        return sample(pose, xdot, dt)

    arms.sample = sample_until


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("experiment", choices=("e2", "e3", "e4"))
    p.add_argument("--variant", choices=("with", "without"), default="with", help="E3 only")
    p.add_argument("--preset", choices=("paper", "tuned"), default="tuned")
    p.add_argument("--path-feedback", type=float, default=None, help="K_p [1/s] (preset's)")
    p.add_argument("--delay", type=float, default=0.0, help="bus delay [s]")
    p.add_argument("--duration", type=float, default=600.0, help="[s]")
    p.add_argument("--out", default="da3c_out/long_runs")
    p.add_argument("--wall-budget", type=float, default=None, help="[s] stop (arms) after")
    p.add_argument("--csv-rate", type=float, default=2.0, help="[Hz] of the time series")
    a = p.parse_args(argv)
    sc = apply_preset(load_scenario(a.experiment), a.preset)
    kp = a.path_feedback
    if kp is None:
        kp = float(preset_value(sc, a.preset, "evaluation.path_feedback", 0.0))
    stop = KeepOnStop()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ident = f"{a.experiment}{'_' + a.variant if a.experiment == 'e3' else ''}_{a.preset}"
    ident += f"_delay{round(a.delay * 1000)}ms_{a.duration:g}s"
    hooks: list[TeamHooks] = [PathFeedback(kp)] if kp > 0.0 else []
    hooks.append(Checkpoint(out / f"{ident}.progress.json"))
    optimise = a.experiment == "e3" and a.variant == "with"
    bus = BusSpec(drop=sc.bus.drop, delay=a.delay, seed=sc.bus.seed)
    t0 = time.time()
    setup = build_setup(sc, a.variant, duration=a.duration, aware=True, bus=bus, optimise=optimise)
    if a.wall_budget is not None and setup.arms is not None:
        _stop_after(setup.arms, t0 + a.wall_budget)
    run = run_loop(setup, [*hooks, stop])
    res = summarise(run, stop, a.duration)
    res.update(
        experiment=a.experiment,
        variant=a.variant if a.experiment == "e3" else None,
        preset=a.preset,
        adaptation=sc.controller.adaptation,
        path_feedback=kp,
        delay=a.delay,
        wall_s=round(time.time() - t0, 1),
    )
    (out / f"{ident}.json").write_text(json.dumps(res, indent=1) + "\n")
    write_csv(run, out / f"{ident}.csv", a.csv_rate)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
