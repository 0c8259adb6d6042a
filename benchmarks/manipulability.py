"""Benchmark: the force-manipulability Jacobian on iiwa14 and panda, all backends side by side.

Usage::

    python benchmarks/manipulability.py            # full run
    python benchmarks/manipulability.py --quick    # fewer configurations and repeats
    python benchmarks/manipulability.py --json     # machine-readable result on stdout

Two levels are timed, interleaved in one run so that machine load affects all alike:

* ``api``: :func:`da3c_opt.manipulability.force_manipulability_jacobian` as a user calls it
  (input validation, singularity check, result arrays) for ``numeric`` (default: one pinocchio
  Jacobian + closed-form ∂J/∂q), ``pinocchio`` (∂J/∂q from n pinocchio calls), ``casadi``
  (interpreted SX) and ``generated`` (compiled C).
* ``kernel``: the evaluation alone: the numeric core without validation, and the CasADi function
  through its zero-copy ``buffer()`` trigger (interpreted and compiled).

Reported: the median time per call [µs] over configurations × repeats and the ratios against
the numeric path. Sections are functions in :data:`SECTIONS` so that more can be added (e.g. a
tracking step); each returns a JSON-serialisable dict.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tracking import bench_tracking_step, print_tracking  # benchmarks/tracking.py

from da3c_opt.manipulability import jacobian as jm
from da3c_opt.robots import load

ROBOTS = ("iiwa14", "panda")
API_BACKENDS = ("numeric", "pinocchio", "casadi", "generated")


def _time_per_call(fn: Callable[[], Any], number: int) -> float:
    """Seconds per call of ``fn`` averaged over ``number`` calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def _kernels(robot: Any, rows: tuple[int, ...]) -> dict[str, Callable[[np.ndarray], Any]]:
    """Evaluation-only callables q -> result (no validation) for the kernel level."""
    tau = robot.tau_max

    def numeric(q: np.ndarray) -> Any:
        J6 = robot.jacobian(q)
        dJ = jm.task_jacobian_derivatives_serial(J6, rows)
        return jm._from_dJ(J6[list(rows)], dJ, tau, 0.0)

    out: dict[str, Callable[[np.ndarray], Any]] = {"numeric": numeric}
    for name, generated in (("casadi", False), ("generated", True)):
        f = jm.force_manipulability_function(robot, rows, generated=generated)
        buf, trigger = f.buffer()
        q_in = np.zeros(robot.n)
        tau_in = np.array(tau, dtype=float)
        lam_in = np.zeros(1)
        res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate((q_in, tau_in, lam_in)):
            buf.set_arg(i, a.data)
        for i, a in enumerate(res):
            buf.set_res(i, a.data)

        def call(q: np.ndarray, q_in: np.ndarray = q_in, trigger: Any = trigger) -> Any:
            q_in[:] = q
            trigger()

        # keep the buffer and arrays alive with the closure
        call.keep = (buf, res, tau_in, lam_in)  # type: ignore[attr-defined]
        out[name] = call
    return out


def bench_jacobian(quick: bool = False, robots: tuple[str, ...] = ROBOTS) -> dict[str, Any]:
    """Time the force-manipulability Jacobian on ``robots`` (see module doc)."""
    n_conf = 5 if quick else 20
    repeats = 3 if quick else 7
    number = 50 if quick else 200
    result: dict[str, Any] = {}
    for name in robots:
        robot = load(name)
        rows = robot.task_rows
        rng = np.random.default_rng(0)
        qs = [robot.q_home] + [robot.random_configuration(rng) for _ in range(n_conf - 1)]
        # build / compile first (not timed) and check agreement
        t0 = time.perf_counter()
        jm.force_manipulability_function(robot, rows, generated=False)
        t_build = time.perf_counter() - t0
        t0 = time.perf_counter()
        jm.force_manipulability_function(robot, rows, generated=True)
        t_compile = time.perf_counter() - t0
        agree: dict[str, float] = {}
        for b in API_BACKENDS:
            err = 0.0
            for q in qs:
                ref = jm.force_manipulability_jacobian(robot, q, backend="numeric")
                got = jm.force_manipulability_jacobian(robot, q, backend=b)
                err = max(err, float(np.max(np.abs(got - ref)) / np.max(np.abs(ref))))
            agree[b] = err
        kernels = _kernels(robot, rows)
        api_t: dict[str, list[float]] = {b: [] for b in API_BACKENDS}
        ker_t: dict[str, list[float]] = {b: [] for b in kernels}
        for _ in range(repeats):
            for q in qs:
                for b in API_BACKENDS:
                    api_t[b].append(
                        _time_per_call(
                            lambda b=b, q=q, r=robot: jm.force_manipulability_jacobian(
                                r, q, backend=b
                            ),
                            number,
                        )
                    )
                for b, k in kernels.items():
                    k_number = number * (20 if b == "generated" else 1)
                    ker_t[b].append(_time_per_call(lambda k=k, q=q: k(q), k_number))
        api_med = {b: float(np.median(v)) * 1e6 for b, v in api_t.items()}
        ker_med = {b: float(np.median(v)) * 1e6 for b, v in ker_t.items()}
        api_min = {b: float(np.min(v)) * 1e6 for b, v in api_t.items()}
        ker_min = {b: float(np.min(v)) * 1e6 for b, v in ker_t.items()}
        result[name] = {
            "n": robot.n,
            "rows": list(rows),
            "build_s": t_build,
            "compile_s": t_compile,
            "max_rel_diff_vs_numeric": agree,
            "api_us": api_med,
            "kernel_us": ker_med,
            "api_best_us": api_min,
            "kernel_best_us": ker_min,
            "api_speedup_vs_numeric": {b: api_med["numeric"] / t for b, t in api_med.items()},
            "kernel_speedup_vs_numeric": {b: ker_med["numeric"] / t for b, t in ker_med.items()},
        }
    return result


def _print_jacobian(res: dict[str, Any]) -> None:
    print(
        "force-manipulability Jacobian (µs per call: median and best batch over configurations"
        " x repeats; speed-up = numeric / backend, from the medians)"
    )
    for name, r in res.items():
        print(
            f"\n{name} (n={r['n']}, rows={r['rows']}): symbolic build {r['build_s']:.2f} s, "
            f"compile {r['compile_s']:.2f} s (0 if cached)"
        )
        head = f"  {'level':8s} {'backend':10s} {'median µs':>10s} {'best µs':>9s} {'speed-up':>9s}"
        print(head + f" {'rel. diff':>10s}")
        for level, times, best, ratios in (
            ("api", r["api_us"], r["api_best_us"], r["api_speedup_vs_numeric"]),
            ("kernel", r["kernel_us"], r["kernel_best_us"], r["kernel_speedup_vs_numeric"]),
        ):
            for b, t in times.items():
                diff = r["max_rel_diff_vs_numeric"].get(b) if level == "api" else None
                d = f"{diff:10.1e}" if diff is not None else ""
                print(f"  {level:8s} {b:10s} {t:10.2f} {best[b]:9.2f} {ratios[b]:8.1f}x {d}")


#: benchmark sections: name -> (run(quick) -> dict, print(dict))
SECTIONS: dict[str, tuple[Callable[[bool], dict[str, Any]], Callable[[dict[str, Any]], None]]] = {
    "jacobian": (lambda quick: bench_jacobian(quick), _print_jacobian),
    "tracking": (lambda quick: bench_tracking_step(quick), print_tracking),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer configurations and repeats")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument(
        "--only", choices=sorted(SECTIONS), action="append", help="run only these sections"
    )
    args = parser.parse_args(argv)
    names = args.only or list(SECTIONS)
    out = {name: SECTIONS[name][0](args.quick) for name in names}
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        for name in names:
            SECTIONS[name][1](out[name])
        print("\n(times measured on a shared machine are noisy; ratios are measured side by side)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
