"""Benchmark: one full null-space tracking step (velocity law and QP) on iiwa14 and panda, and the
QP solvers side by side on the same tracking QPs.

    /work/venv/bin/python benchmarks/tracking.py [--count N] [--robots iiwa14 panda]

Prints, per robot: the median time of one velocity-law step (``tracking_velocity_step``, with the
numeric and the generated force-manipulability Jacobian), of building the QP, and of one QP
step per solver; and, per solver, its median solve time, the ratio to the fastest, its failures
(status not optimal, or constraints violated by > 1e-7) and its largest deviation from the
reference (daqp, or the first solver that succeeded). The QPs come from random configurations
near the joint limits (so bounds are active) with random task velocities. Times are wall clock
on a shared machine: compare the ratios, not the absolute numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from da3c_opt.geometry.task_ellipsoid import nominal_task_ellipsoid
from da3c_opt.manipulability.qp import (
    available_qp_solvers,
    build_tracking_qp,
    nullspace_tracking_qp,
    solve_qp,
)
from da3c_opt.manipulability.tracking import tracking_velocity_step
from da3c_opt.robots import load


def _median_time(fn: Callable[[], Any], repeat: int) -> float:
    fn()  # warm-up (caches, compiled code)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _configs(robot: Any, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    lo, hi = robot.q_lower, robot.q_upper
    out = []
    for _ in range(count):
        q = lo + (hi - lo) * rng.uniform(0.05, 0.95, robot.n)
        j = rng.integers(robot.n)  # one joint close to a limit
        q[j] = lo[j] + 0.021 if rng.random() < 0.5 else hi[j] - 0.021
        out.append(q)
    return out


def bench_tracking_step(robots: list[str], count: int = 100, seed: int = 0) -> None:
    """Time one tracking step (velocity law, QP) and compare the QP solvers (module doc)."""
    rng = np.random.default_rng(seed)
    solvers = available_qp_solvers()
    for name in robots:
        _bench_robot(name, count, rng, solvers)


def _bench_robot(name: str, count: int, rng: np.random.Generator, solvers: list[str]) -> None:
    dt = 0.002
    robot = load(name)
    Mt = nominal_task_ellipsoid([1.0, 0.0, 0.0], 0.5, 3)
    qs = _configs(robot, count, rng)
    xds = [rng.normal(scale=0.05, size=3) for _ in qs]
    q0, xd0 = qs[0], xds[0]
    print(f"\n== {name} (n = {robot.n}), {count} tracking QPs, dt = {dt} s ==")
    t_law = _median_time(lambda: tracking_velocity_step(robot, q0, xd0, Mt, 1.0), 50)
    print(f"velocity law step (numeric 𝒥)   : {1e6 * t_law:9.1f} µs")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t_gen = _median_time(
                lambda: tracking_velocity_step(
                    robot, q0, xd0, Mt, 1.0, jacobian_backend="generated"
                ),
                50,
            )
        print(f"velocity law step (generated 𝒥) : {1e6 * t_gen:9.1f} µs")
    except Exception as exc:  # generated backend unavailable here
        print(f"velocity law step (generated 𝒥) : unavailable ({exc})")
    t_build = _median_time(lambda: build_tracking_qp(robot, q0, xd0, Mt, dt, 1.0), 50)
    print(f"QP build (terms + bounds)        : {1e6 * t_build:9.1f} µs")
    problems = [build_tracking_qp(robot, q, xd, Mt, dt, 1.0) for q, xd in zip(qs, xds, strict=True)]
    n_active = 0
    times: dict[str, list[float]] = {s: [] for s in solvers}
    fails: dict[str, int] = {s: 0 for s in solvers}
    dev: dict[str, float] = {s: 0.0 for s in solvers}
    for p in problems:
        sols = {}
        for s in solvers:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = solve_qp(p.data, s)
            times[s].append(sol.solve_time)
            if sol.x is None:
                fails[s] += 1
            else:
                sols[s] = sol.x
        if not sols:
            continue
        ref = sols.get("daqp", next(iter(sols.values())))
        n_active += int(np.any((ref - p.data.lb < 1e-7) | (p.data.ub - ref < 1e-7)))
        for s, x in sols.items():
            dev[s] = max(dev[s], float(np.max(np.abs(x - ref))))
    med = {s: statistics.median(times[s]) for s in solvers}
    best = min(med.values())
    print(f"QPs with an active bound at the optimum: {n_active}/{count}")
    print(f"{'solver':>13} {'median µs':>10} {'× fastest':>10} {'failures':>9} {'max |Δx|':>10}")
    for s in sorted(solvers, key=med.__getitem__):
        print(
            f"{s:>13} {1e6 * med[s]:10.1f} {med[s] / best:10.1f} {fails[s]:>5}/{count:<3} "
            f"{dev[s]:10.2e}"
        )
    t_step = _median_time(lambda: nullspace_tracking_qp(robot, q0, xd0, Mt, dt, 1.0), 50)
    print(f"full QP step (build + daqp)      : {1e6 * t_step:9.1f} µs")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--robots", nargs="+", default=["iiwa14", "panda"])
    args = parser.parse_args()
    bench_tracking_step(args.robots, args.count)


if __name__ == "__main__":
    main()
