"""Paired study of the delay-aware message exchanges (``docs/robust-adaptation.md``, section
"Delay: what the lag costs and what helps").

Every random team of :func:`da3c_opt.reliability.random_case` (seeds ``seed0`` … ``seed0 + n − 1``)
is run on every bus of the grid (delay × drop), so each variant sees the same teams on the
same buses. A variant is ``adaptation:exchange[:key=value,...]`` with the ``[controller]`` keys
of a scenario (e.g. ``robust:hold:message_hold=0.02``). The metric is the campaign's: the mean
over the run of (|e_x| + |e_y|)/2 with e = ẋ_o − (mean of the robots' reference copies) [m/s].

    python benchmarks/delay_study.py --n 100 --duration 2 --delays 0,0.1 --drops 0,0.5 \\
        --variants robust:paper robust:hold --out study.json

Prints one JSON line per (variant, delay, drop) with the p50/p99/max of the error over the
teams that completed, the stopped and violating counts, and writes every team's error to
``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import Any

import numpy as np

#: overrides that are parameters of the adaptation law, not ``[controller]`` fields
LAW_KEYS = ("sigma", "nu", "kappa", "leak_window")


def parse_variant(text: str) -> tuple[str, str, dict[str, float]]:
    """(adaptation, exchange, controller overrides) of ``adaptation:exchange[:k=v,...]``."""
    parts = text.split(":")
    extra: dict[str, float] = {}
    if len(parts) > 2 and parts[2]:
        for item in parts[2].split(","):
            k, v = item.split("=", 1)
            extra[k] = float(v)
    return parts[0], parts[1] if len(parts) > 1 else "paper", extra


def run_one(
    seed: int, duration: float, delay: float, drop: float, variant: str, engine: str
) -> dict[str, Any]:
    """One team on one bus with one variant: {"error", "status", "arms", "delay", "drop"}.
    ``delay`` NaN: the bus drawn by the team's seed from delays (0, 0.1) and drops (0, 0.5),
    as ``da3c reliability safety --delays 0,0.1 --drops 0,0.5`` draws it."""
    from da3c_opt.errors import Da3cError
    from da3c_opt.reliability import check_safety, random_case, simulate_perturbed

    adaptation, exchange, extra = parse_variant(variant)
    case = random_case(seed, duration, delays=(0.0, 0.1), drops=(0.0, 0.5))
    sc = case.scenario
    law = tuple((k, v) for k, v in extra.items() if k in LAW_KEYS)
    keys = {k: v for k, v in extra.items() if k not in LAW_KEYS}
    ctrl = dataclasses.replace(
        sc.controller, adaptation=adaptation, exchange=exchange, adaptation_params=law, **keys
    )
    if math.isnan(delay):
        delay, drop = float(case.params["delay"]), float(case.params["drop"])
    bus = dataclasses.replace(sc.bus, delay=delay, drop=drop)
    case = dataclasses.replace(case, scenario=dataclasses.replace(sc, controller=ctrl, bus=bus))
    try:
        pr = simulate_perturbed(case, truncate=True, engine=engine)
    except Da3cError as exc:
        return {"error": math.inf, "status": f"error: {str(exc)[:80]}", "delay": delay}
    rep = check_safety(pr)
    err = 0.5 * (rep.mean_abs_error[0] + rep.mean_abs_error[1])
    status = "violation" if not rep.ok else ("stopped" if pr.error else "ok")
    out = {"error": float(err), "status": status, "arms": bool(case.params["arms"])}
    return {**out, "delay": delay, "drop": drop}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--delays", default="0,0.1")
    ap.add_argument("--drops", default="0,0.5")
    ap.add_argument("--variants", nargs="+", default=["robust:paper"])
    ap.add_argument("--engine", default="auto")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seeds", default=None, help="comma-separated seeds instead of --n")
    ap.add_argument("--drawn", action="store_true", help="each team's drawn bus (run_one)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    delays = [float(v) for v in args.delays.split(",")]
    drops = [float(v) for v in args.drops.split(",")]
    if args.drawn:
        delays, drops = [math.nan], [math.nan]
    seeds = (
        [int(s) for s in args.seeds.split(",")]
        if args.seeds
        else list(range(args.seed0, args.seed0 + args.n))
    )
    jobs = [
        (s, args.duration, dl, dr, v, args.engine)
        for v in args.variants
        for dl in delays
        for dr in drops
        for s in seeds
    ]
    if args.workers > 1:
        from multiprocessing import Pool

        with Pool(args.workers) as pool:
            results = pool.starmap(run_one, jobs, chunksize=4)
    else:
        results = [run_one(*j) for j in jobs]
    table: dict[str, Any] = {}
    for job, res in zip(jobs, results, strict=True):
        s, _, dl, dr, v, _ = job
        table.setdefault(f"{v}|{dl:g}|{dr:g}", {})[s] = res
    if args.drawn:  # regroup by the drawn delay
        drawn: dict[str, Any] = {}
        for key, rows in table.items():
            v = key.split("|")[0]
            for s, r in rows.items():
                drawn.setdefault(f"{v}|{r['delay']:g}|nan", {})[s] = r
        table = drawn
    for key, rows in table.items():
        v, dl, dr = key.split("|")
        ok = [r["error"] for r in rows.values() if r["status"] == "ok"]
        a = np.asarray(ok) if ok else np.asarray([math.inf])
        line = {
            "variant": v,
            "delay": float(dl),
            "drop": float(dr),
            "teams": len(rows),
            "stopped": sum(r["status"].startswith(("error", "stopped")) for r in rows.values()),
            "violating": sum(r["status"] == "violation" for r in rows.values()),
            "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)),
            "max": float(a.max()),
        }
        print(json.dumps(line), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({k: {str(s): r for s, r in v.items()} for k, v in table.items()}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
