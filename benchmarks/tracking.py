"""Benchmark: one full null-space tracking step (velocity law and QP) on iiwa14 and panda, and the
QP solvers side by side on the same tracking QPs.

    python benchmarks/tracking.py [--quick] [--json]

(also a section of ``benchmarks/manipulability.py``)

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
import json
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


def bench_tracking_step(
    quick: bool = False, robots: tuple[str, ...] = ("iiwa14", "panda")
) -> dict[str, Any]:
    """Time one tracking step (velocity law, QP) and compare the QP solvers (module doc).

    Returns a JSON-ready dict ``{robot: {...}}``; :func:`print_tracking` prints it.
    """
    rng = np.random.default_rng(0)
    solvers = available_qp_solvers()
    count = 20 if quick else 100
    return {name: _bench_robot(name, count, rng, solvers) for name in robots}


def _bench_robot(
    name: str, count: int, rng: np.random.Generator, solvers: list[str]
) -> dict[str, Any]:
    dt = 0.002
    robot = load(name)
    Mt = nominal_task_ellipsoid([1.0, 0.0, 0.0], 0.5, 3)
    qs = _configs(robot, count, rng)
    xds = [rng.normal(scale=0.05, size=3) for _ in qs]
    q0, xd0 = qs[0], xds[0]
    out: dict[str, Any] = {"n": robot.n, "count": count, "dt": dt}
    out["law_numeric_s"] = _median_time(lambda: tracking_velocity_step(robot, q0, xd0, Mt, 1.0), 50)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out["law_generated_s"] = _median_time(
                lambda: tracking_velocity_step(
                    robot, q0, xd0, Mt, 1.0, jacobian_backend="generated"
                ),
                50,
            )
    except Exception as exc:  # generated backend unavailable here
        out["law_generated_s"] = None
        out["law_generated_error"] = str(exc)
    out["qp_build_s"] = _median_time(lambda: build_tracking_qp(robot, q0, xd0, Mt, 1.0, dt=dt), 50)
    problems = [
        build_tracking_qp(robot, q, xd, Mt, 1.0, dt=dt) for q, xd in zip(qs, xds, strict=True)
    ]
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
    out["active_bound_qps"] = n_active
    out["solvers"] = {
        s: {"median_s": statistics.median(times[s]), "failures": fails[s], "max_dev": dev[s]}
        for s in solvers
    }
    out["qp_step_daqp_s"] = _median_time(
        lambda: nullspace_tracking_qp(robot, q0, xd0, Mt, 1.0, dt=dt), 50
    )
    return out


def print_tracking(res: dict[str, Any]) -> None:
    """Print :func:`bench_tracking_step`'s result."""
    for name, r in res.items():
        print(f"\n== tracking step, {name} (n = {r['n']}), {r['count']} QPs, dt = {r['dt']} s ==")
        print(f"velocity law step (numeric 𝒥)   : {1e6 * r['law_numeric_s']:9.1f} µs")
        if r["law_generated_s"] is not None:
            print(f"velocity law step (generated 𝒥) : {1e6 * r['law_generated_s']:9.1f} µs")
        else:
            print(f"velocity law step (generated 𝒥) : unavailable ({r['law_generated_error']})")
        print(f"QP build (terms + bounds)        : {1e6 * r['qp_build_s']:9.1f} µs")
        print(f"full QP step (build + daqp)      : {1e6 * r['qp_step_daqp_s']:9.1f} µs")
        print(f"QPs with an active bound at the optimum: {r['active_bound_qps']}/{r['count']}")
        sv = r["solvers"]
        best = min(v["median_s"] for v in sv.values())
        print(
            f"{'solver':>13} {'median µs':>10} {'× fastest':>10} {'failures':>9} {'max |Δx|':>10}"
        )
        for s in sorted(sv, key=lambda k: sv[k]["median_s"]):
            v = sv[s]
            print(
                f"{s:>13} {1e6 * v['median_s']:10.1f} {v['median_s'] / best:10.1f} "
                f"{v['failures']:>5}/{r['count']:<3} {v['max_dev']:10.2e}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="20 QPs per robot instead of 100")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args()
    res = bench_tracking_step(args.quick)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print_tracking(res)


if __name__ == "__main__":
    main()
