"""Capability benchmark: every backend and solver measured side by side in one run.

    python benchmarks/capability.py [--quick] [--json] [--seed S]

Measures, on the same inputs (Panda task Jacobians at random configurations with their gravity
bias, random task directions):

* closed form vs the CVXPY/Clarabel parameterized problem: the public call ``max_force_along``
  (the two calls interleaved on each input, median of several rounds; target >= 90x) and the
  solve alone (target >= 300x);
* the batched closed form ``max_force_along_batch`` (queries/s; target >= 3e6);
* exact vertices ``force_polytope(...).vertices`` vs ``pycapacity.robot.force_polytope``,
  interleaved, on the Panda 3-D force polytope (target >= 20x), the iiwa 6-D wrench polytope
  (>= 10x) and the 9-joint mobile manipulator's 6-D wrench polytope (>= 25x), checking that both
  give the same vertex set;
* generated vs interpreted CasADi qrqp (ratio);
* every other installed solver: median time and worst relative error against the closed form;
* the qrqp failure rate on random LPs, for the plain LP, a regularised but unscaled LP and the
  backend's reformulation.

Timings are wall-clock medians on whatever machine runs this (printed with the results and the
load average); they are noisy on a shared machine. Tests never assert on them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level output to fd 1 (e.g. the HiGHS banner) so ``--json`` stays one object."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def median_time(fn: Callable[[], Any], repeat: int) -> float:
    """Median wall time [s] of ``fn()`` over ``repeat`` calls."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def panda_inputs(count: int, seed: int) -> list[dict[str, Any]]:
    """Panda 3-D task Jacobians at random configurations, gravity bias, random directions."""
    from da3c_opt.robots import load

    robot = load("panda")
    rng = np.random.default_rng(seed)
    out: list[dict[str, Any]] = []
    while len(out) < count:
        q = rng.uniform(robot.q_lower, robot.q_upper)
        bias = robot.gravity_torque(q)
        if np.any(np.abs(bias) >= robot.tau_max):
            continue
        J = robot.task_jacobian(q)
        d = rng.normal(size=3)
        out.append(dict(J=J, tau_max=robot.tau_max, direction=d, bias=bias))
    return out


def random_problems(count: int, seed: int) -> list[dict[str, Any]]:
    """Random directional problems: m in {2, 3, 6}, n in m..9, random limits and biases."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        m = (2, 3, 6)[i % 3]
        n = int(rng.integers(m, 10))
        J = rng.normal(size=(m, n)) * rng.uniform(0.05, 2.0)
        tau = rng.uniform(0.5, 300.0, n)
        bias = rng.uniform(-0.95, 0.95, n) * tau
        out.append(dict(J=J, tau_max=tau, direction=rng.normal(size=m), bias=bias))
    return out


def per_call(
    inputs: list[dict[str, Any]], repeat: int, **kw: Any
) -> tuple[float, float, float, int]:
    """(median call time, median solve_time, worst relative error, failures) of
    ``max_force_along(**inp, **kw)`` over the inputs, each called ``repeat`` times."""
    from da3c_opt.capability import max_force_along, max_force_closed_form
    from da3c_opt.errors import SolverError

    calls: list[float] = []
    solves: list[float] = []
    worst = 0.0
    failures = 0
    for inp in inputs:
        ref = max_force_closed_form(**inp, two_sided=kw.get("two_sided", False))
        for _ in range(repeat):
            t0 = time.perf_counter()
            try:
                res = max_force_along(**inp, **kw)
            except SolverError:
                failures += 1
                break
            calls.append(time.perf_counter() - t0)
            solves.append(res.solve_time)
        else:
            err = float(np.linalg.norm(res.force - ref.force)) / max(ref.magnitude, 1e-300)
            worst = max(worst, err)
    if not calls:
        return float("nan"), float("nan"), worst, failures
    return statistics.median(calls), statistics.median(solves), worst, failures


def bench_call_vs_clarabel(inputs: list[dict[str, Any]], rounds: int) -> dict[str, Any]:
    """Public ``max_force_along`` closed form vs the CVXPY parameterised Clarabel re-solve, the
    two calls interleaved on every input (same load), medians per round, median over rounds."""
    from da3c_opt.capability import max_force_along

    def ours(x: dict[str, Any]) -> Any:
        return max_force_along(**x)

    def peer(x: dict[str, Any]) -> Any:
        return max_force_along(**x, backend="cvxpy", solver="CLARABEL")

    for x in inputs[:3]:  # build and cache the parameterised problem
        peer(x)
    t_ours, t_peer, ratios = interleaved_ratio(ours, peer, inputs, rounds)
    return {
        "closed_form_call_s": t_ours,
        "clarabel_call_s": t_peer,
        "ratio_call": statistics.median(ratios),
        "ratio_call_range": [min(ratios), max(ratios)],
        "rounds": rounds,
        "loadavg": load_average(),
    }


def bench_batch(count: int, repeat: int, seed: int) -> dict[str, Any]:
    """Queries/s of the batched closed form on ``count`` Panda problems (best of ``repeat``)."""
    from da3c_opt.capability import max_force_along_batch, max_force_closed_form

    base = panda_inputs(256, seed)
    idx = np.random.default_rng(seed + 1).integers(0, len(base), count)
    J = np.stack([base[i]["J"] for i in idx])
    d = np.stack([base[i]["direction"] for i in idx])
    b = np.stack([base[i]["bias"] for i in idx])
    tau = base[0]["tau_max"]
    best = min(median_time(lambda: max_force_along_batch(J, tau, d, b), 1) for _ in range(repeat))
    mags, joints = max_force_along_batch(J, tau, d, b)
    worst = 0.0
    for k in range(0, count, max(1, count // 50)):
        ref = max_force_closed_form(J[k], tau, d[k], b[k])
        worst = max(worst, abs(mags[k] - ref.magnitude) / ref.magnitude)
        assert joints[k] == ref.limiting_joint
    return {"queries": count, "seconds": best, "queries_per_s": count / best, "max_rel_err": worst}


def _same_vertex_set(A: np.ndarray, B: np.ndarray, rtol: float) -> tuple[bool, float]:
    """Whether the row sets A (k, m) and B (l, m) coincide (each row within rtol·scale of a row
    of the other), and the largest such distance relative to the scale."""
    if A.shape[0] == 0 or B.shape[0] == 0:
        return A.shape == B.shape, 0.0
    D = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    scale = max(1.0, float(np.max(np.abs(A))))
    dist = max(float(D.min(axis=1).max()), float(D.min(axis=0).max())) / scale
    return bool(dist <= rtol), dist


#: vertex-enumeration cases: (robot, task rows of the 6×n Jacobian, target ratio vs pycapacity)
VERTEX_CASES: dict[str, tuple[str, tuple[int, ...], float]] = {
    "panda_3d": ("panda", (0, 1, 2), 20.0),
    "iiwa14_6d": ("iiwa14", (0, 1, 2, 3, 4, 5), 10.0),
    "mobile_manipulator_6d": ("mobile_manipulator", (0, 1, 2, 3, 4, 5), 25.0),
}


def vertex_inputs(robot_name: str, rows: tuple[int, ...], count: int, seed: int) -> list[Any]:
    """(J, tau_max, gravity bias) at random configurations where the bias is within the limits."""
    from da3c_opt.robots import load

    robot = load(robot_name)
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -np.pi)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, np.pi)
    out: list[Any] = []
    while len(out) < count:
        q = rng.uniform(lo, hi)
        bias = robot.gravity_torque(q)
        if np.any(np.abs(bias) >= 0.95 * robot.tau_max):
            continue
        J = robot.task_jacobian(q, rows)
        if np.linalg.svd(J, compute_uv=False)[-1] < 1e-6:
            continue
        out.append((J, robot.tau_max, bias))
    return out


def interleaved_ratio(
    ours: Callable[[Any], Any], peer: Callable[[Any], Any], inputs: list[Any], rounds: int
) -> tuple[float, float, list[float]]:
    """(median ours [s], median peer [s], per-round ratios peer/ours).

    Each round times one pass of each side over every input, back to back (the side going first
    alternates between rounds), so both see the same machine load within a few milliseconds;
    per-call medians per round, then medians over rounds. A pass keeps each side's caches warm,
    as in a user's loop (alternating call by call would charge each side the other's cache
    misses).
    """

    def one_pass(fn: Callable[[Any], Any]) -> float:
        ts = []
        for x in inputs:
            t0 = time.perf_counter()
            fn(x)
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    mine: list[float] = []
    theirs: list[float] = []
    ratios: list[float] = []
    for k in range(rounds):
        if k % 2:
            b = one_pass(peer)
            a = one_pass(ours)
        else:
            a = one_pass(ours)
            b = one_pass(peer)
        mine.append(a)
        theirs.append(b)
        ratios.append(b / a)
    return statistics.median(mine), statistics.median(theirs), ratios


def bench_vertices(count: int, rounds: int, seed: int) -> dict[str, Any]:
    """Exact vertices (``force_polytope(...).vertices``, validation included) vs
    ``pycapacity.robot.force_polytope`` on the same Jacobians, for each of :data:`VERTEX_CASES`,
    interleaved; checks that both give the same vertex set."""
    from da3c_opt.geometry.polytopes import force_polytope

    try:
        import pycapacity.robot as pyc
    except ImportError:
        return {"available": False}
    out: dict[str, Any] = {"available": True}
    for k, (name, rows, target) in VERTEX_CASES.items():
        inputs = vertex_inputs(name, rows, count, seed)
        same, worst, counts = 0, 0.0, []
        for J, tau, b in inputs:
            V = force_polytope(J, tau, b).vertices
            W = np.asarray(pyc.force_polytope(J, tau, -tau, b).vertices).T
            ok, dist = _same_vertex_set(V, W, 1e-6)
            same += ok
            worst = max(worst, dist)
            counts.append(V.shape[0])
        t_ours, t_theirs, ratios = interleaved_ratio(
            lambda x: force_polytope(*x).vertices,
            lambda x: pyc.force_polytope(x[0], x[1], -x[1], x[2]),
            inputs,
            rounds,
        )
        out[k] = {
            "robot": name,
            "m": len(rows),
            "n": int(inputs[0][0].shape[1]),
            "problems": len(inputs),
            "rounds": rounds,
            "ours_s": t_ours,
            "pycapacity_s": t_theirs,
            "ratio": statistics.median(ratios),
            "ratio_range": [min(ratios), max(ratios)],
            "target": target,
            "same_vertex_set": f"{same}/{len(inputs)}",
            "max_rel_vertex_distance": worst,
            "median_vertices": float(statistics.median(counts)),
            "loadavg": load_average(),
        }
    return out


def load_average() -> list[float]:
    """The 1, 5 and 15 min load averages (``/proc/loadavg``; empty where unavailable)."""
    try:
        with open("/proc/loadavg") as f:
            return [float(x) for x in f.read().split()[:3]]
    except OSError:
        return []


def bench_qrqp_mapped(inputs: list[dict[str, Any]], repeat: int) -> dict[str, float]:
    """Generated vs interpreted qrqp without Python in the loop: ``Function.map(N)`` evaluates
    all N QPs in one call (C++ for the interpreted plugin, the compiled C for the generated)."""
    from da3c_opt.capability import casadi_backend as cb
    from da3c_opt.capability.problem import directional_problem

    probs = [directional_problem(i["J"], i["tau_max"], i["direction"], i["bias"]) for i in inputs]
    n = probs[0].n
    data = [cb.scaled_data(p, False) for p in probs]
    lba = np.array([d.lba for d in data]).T  # (n, N)
    uba = np.array([d.uba for d in data]).T
    out: dict[str, float] = {}
    xs = {}
    for solver in ("qrqp", "qrqp_codegen"):
        fm = cb.build_qp(solver, n, False).function.map(len(probs))
        fm(lba, uba)
        t = min(median_time(lambda fm=fm: fm(lba, uba), 1) for _ in range(repeat))
        out[f"{solver}_us_per_qp"] = t / len(probs) * 1e6
        xs[solver] = np.asarray(fm(lba, uba)[0]).ravel()
    out["ratio"] = out["qrqp_us_per_qp"] / out["qrqp_codegen_us_per_qp"]
    out["max_abs_diff_x"] = float(np.max(np.abs(xs["qrqp"] - xs["qrqp_codegen"])))
    return out


def qrqp_failure_study(count: int, seed: int) -> dict[str, Any]:
    """Failure rate of qrqp on ``count`` random LPs for three formulations.

    * ``plain_lp``: min −α, H = 0, rows g, bounds τ_lo − b, τ_hi − b (the LP as written);
    * ``hessian_unscaled``: H = ε after scaling g by ‖g‖∞ and the bounds by their max (α* <= 1);
    * ``backend``: the backend's reformulation (a priori scale, unit rows, H = ε).

    A failure is a solver exception, a non-success status or a relative error > 1e-6.
    """
    import casadi as ca

    from da3c_opt.capability import max_force_along, max_force_closed_form
    from da3c_opt.capability.casadi_backend import EPSILON, PLUGIN_OPTIONS
    from da3c_opt.capability.problem import directional_problem
    from da3c_opt.errors import SolverError

    opts = PLUGIN_OPTIONS["qrqp"]
    solvers: dict[int, Any] = {}

    def conic(n: int) -> Any:
        if n not in solvers:
            sp = {"h": ca.Sparsity.dense(1, 1), "a": ca.Sparsity.dense(n, 1)}
            solvers[n] = ca.conic(f"study{n}", "qrqp", sp, opts)
        return solvers[n]

    fails = {"plain_lp": 0, "hessian_unscaled": 0, "backend": 0}
    for inp in random_problems(count, seed):
        p = directional_problem(inp["J"], inp["tau_max"], inp["direction"], inp["bias"])
        ref = max_force_closed_form(**inp).magnitude
        lo, hi = p.lo - p.bias, p.hi - p.bias
        gs = float(np.max(np.abs(p.g)))
        c = float(max(np.max(hi), np.max(-lo)))
        for variant, (h, a, lba, uba, scale) in {
            "plain_lp": (0.0, p.g, lo, hi, 1.0),
            "hessian_unscaled": (EPSILON, p.g / gs, lo / c, hi / c, c / gs),
        }.items():
            S = conic(p.n)
            try:
                r = S(h=h, g=-1.0, a=a, lba=lba, uba=uba, lbx=0.0, ubx=ca.inf)
                ok = bool(S.stats()["success"])
                alpha = float(r["x"]) * scale
            except RuntimeError:
                ok, alpha = False, float("nan")
            if not ok or not abs(alpha - ref) <= 1e-6 * max(ref, 1e-12):
                fails[variant] += 1
        try:
            res = max_force_along(**inp, backend="casadi", solver="qrqp")
            if not abs(res.magnitude - ref) <= 1e-6 * max(ref, 1e-12):
                fails["backend"] += 1
        except SolverError:
            fails["backend"] += 1
    return {
        "problems": count,
        "failures": fails,
        "failure_rate": {k: v / count for k, v in fails.items()},
    }


def machine_info() -> dict[str, Any]:
    import casadi
    import cvxpy

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cvxpy": cvxpy.__version__,
        "casadi": casadi.__version__,
    }


def run(quick: bool, seed: int) -> dict[str, Any]:
    from da3c_opt.capability import available_backends, available_solvers

    n_inputs = 20 if quick else 100
    repeat = 3 if quick else 10
    inputs = panda_inputs(n_inputs, seed)
    out: dict[str, Any] = {"machine": machine_info(), "quick": quick, "seed": seed}
    out["inputs"] = f"{n_inputs} Panda 3x7 task Jacobians, gravity bias, random directions"

    solvers: list[dict[str, Any]] = []
    with quiet_stdout():
        # warm up every backend/solver (build and cache problems, compile generated code)
        for be in available_backends():
            for s in available_solvers(be):
                per_call(inputs[:1], 1, backend=be, solver=s)
        for be in available_backends():
            for s in available_solvers(be):
                call, solve, err, fails = per_call(inputs, repeat, backend=be, solver=s)
                solvers.append(
                    {
                        "backend": be,
                        "solver": s,
                        "median_call_s": call,
                        "median_solve_s": solve,
                        "max_rel_err": err,
                        "failures": fails,
                    }
                )
        out["solvers"] = solvers
        by = {(r["backend"], r["solver"]): r for r in solvers}
        cf = by[("closed_form", None)]
        if ("cvxpy", "CLARABEL") in by:
            cl = by[("cvxpy", "CLARABEL")]
            out["closed_form_vs_clarabel"] = {
                "ratio_solve": cl["median_solve_s"] / cf["median_solve_s"],
                "target_solve": 300,
                "target_call": 90,
                **bench_call_vs_clarabel(inputs, 5 if quick else 9),
            }
        if ("casadi", "qrqp_codegen") in by:
            it, ge = by[("casadi", "qrqp")], by[("casadi", "qrqp_codegen")]
            out["generated_vs_interpreted_qrqp"] = {
                "ratio_call": it["median_call_s"] / ge["median_call_s"],
                "ratio_solve": it["median_solve_s"] / ge["median_solve_s"],
                "mapped": bench_qrqp_mapped(panda_inputs(2000, seed + 3), 5),
            }
        out["batch"] = bench_batch(10_000 if quick else 200_000, 3 if quick else 5, seed)
        out["batch"]["target_queries_per_s"] = 3e6
        out["batch"]["loadavg"] = load_average()
        out["vertices"] = bench_vertices(10 if quick else 30, 3 if quick else 7, seed)
        if "casadi" in available_backends():
            out["qrqp_failure_study"] = qrqp_failure_study(200 if quick else 1000, seed + 7)
    return out


def _fmt_t(t: float) -> str:
    if not np.isfinite(t):
        return "-"
    return f"{t * 1e6:9.1f} us" if t < 1e-3 else f"{t * 1e3:9.3f} ms"


def print_table(res: dict[str, Any]) -> None:
    m = res["machine"]
    print(
        f"machine: {m['platform']} | {m['processor']} | {m['cpu_count']} CPUs | "
        f"python {m['python']} numpy {m['numpy']} cvxpy {m['cvxpy']} casadi {m['casadi']}"
    )
    print(f"inputs: {res['inputs']}{' (quick)' if res['quick'] else ''}\n")
    print(
        f"{'backend':<12} {'solver':<14} {'call (median)':>14} {'solve (median)':>15} "
        f"{'max rel err':>12} {'fails':>6}"
    )
    for r in res["solvers"]:
        print(
            f"{r['backend']:<12} {str(r['solver']):<14} {_fmt_t(r['median_call_s']):>14} "
            f"{_fmt_t(r['median_solve_s']):>15} {r['max_rel_err']:12.1e} {r['failures']:6d}"
        )
    print()
    if "closed_form_vs_clarabel" in res:
        c = res["closed_form_vs_clarabel"]
        lo, hi = c["ratio_call_range"]
        print(
            f"closed form vs CVXPY/Clarabel (parameterized), public call interleaved: "
            f"{_fmt_t(c['closed_form_call_s']).strip()} vs {_fmt_t(c['clarabel_call_s']).strip()}"
            f" = {c['ratio_call']:.0f}x (rounds {lo:.0f}-{hi:.0f}x; target >= "
            f"{c['target_call']}x), load {c['loadavg']}; solve only {c['ratio_solve']:.0f}x "
            f"(target >= {c['target_solve']}x)"
        )
    b = res["batch"]
    print(
        f"batched closed form: {b['queries_per_s']:.3g} queries/s on {b['queries']} problems "
        f"(target >= {b['target_queries_per_s']:.0e}), max rel err {b['max_rel_err']:.1e}"
    )
    v = res["vertices"]
    if v.get("available"):
        for k in VERTEX_CASES:
            c = v[k]
            lo, hi = c["ratio_range"]
            print(
                f"exact vertices vs pycapacity, {c['robot']} {c['m']}x{c['n']}: "
                f"{_fmt_t(c['ours_s']).strip()} vs {_fmt_t(c['pycapacity_s']).strip()} = "
                f"{c['ratio']:.1f}x (rounds {lo:.1f}-{hi:.1f}x; target >= {c['target']:.0f}x); "
                f"same vertex set {c['same_vertex_set']} (max rel distance "
                f"{c['max_rel_vertex_distance']:.1e}); load {c['loadavg']}"
            )
    else:
        print("exact vertices vs pycapacity: pycapacity not installed")
    if "generated_vs_interpreted_qrqp" in res:
        g = res["generated_vs_interpreted_qrqp"]
        print(
            f"generated vs interpreted CasADi qrqp: {g['ratio_call']:.2f}x per call, "
            f"{g['ratio_solve']:.2f}x solve only (>1 = generated faster)"
        )
        mp = g["mapped"]
        print(
            f"  mapped over 2000 QPs (no Python in the loop): interpreted "
            f"{mp['qrqp_us_per_qp']:.2f} us/QP, generated {mp['qrqp_codegen_us_per_qp']:.2f} "
            f"us/QP = {mp['ratio']:.2f}x, max |dx| {mp['max_abs_diff_x']:.1e}"
        )
    if "qrqp_failure_study" in res:
        f = res["qrqp_failure_study"]
        rates = ", ".join(f"{k} {v}/{f['problems']}" for k, v in f["failures"].items())
        print(f"qrqp failures on random LPs: {rates}")


def _jsonable(x: Any) -> Any:
    """Plain JSON (NaN/inf become null, numpy scalars become Python numbers)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer inputs and repeats")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import warnings

    warnings.simplefilter("ignore")
    res = run(args.quick, args.seed)
    if args.json:
        print(json.dumps(_jsonable(res), allow_nan=False))
    else:
        print_table(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
