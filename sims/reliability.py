"""Reliability of the DA3C team: the safety property over random teams, and faults survived.

Usage::

    python sims/reliability.py [--scenarios 1000] [--duration 2] [--out DIR] [--json]
                               [--workers 1] [--no-safety] [--no-faults]
                               [--t-fault 10] [--fault-duration 30] [--saturations box,polytope]
                               [--docs docs/reliability.md]

Thin wrapper around :mod:`da3c_opt.reliability`. Writes ``safety.csv`` (one row per random
scenario), ``faults.csv`` (one row per fault and saturation mode), ``summary.json`` and
``tables.md`` to ``--out``; with ``--docs`` it also replaces the generated section of that
Markdown file (between ``<!-- BEGIN GENERATED -->`` and ``<!-- END GENERATED -->``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

BEGIN = "<!-- BEGIN GENERATED -->"
END = "<!-- END GENERATED -->"


def _one(job: tuple[int, float, tuple[float, ...]]) -> Any:
    from da3c_opt.reliability import run_random_scenario

    seed, duration, delays = job
    return run_random_scenario(seed, duration, delays=delays)


def run_safety(
    n: int, duration: float, seed0: int, workers: int, delays: tuple[float, ...], progress: bool
) -> list[Any]:
    """The campaign: scenarios seed0 … seed0 + n − 1, in order."""
    from tqdm import tqdm

    jobs = [(seed0 + i, duration, delays) for i in range(n)]
    bar = tqdm(total=n, unit="scenario", file=sys.stderr, disable=not progress, mininterval=1.0)
    out: list[Any] = []
    if workers <= 1:
        for job in jobs:
            out.append(_one(job))
            bar.update(1)
            bar.set_postfix(bad=sum(o.status != "ok" for o in out), refresh=False)
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for o in pool.imap(_one, jobs, chunksize=4):
                out.append(o)
                bar.update(1)
                bar.set_postfix(bad=sum(o.status != "ok" for o in out), refresh=False)
    bar.close()
    return out


def _write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def _groups(outcomes: Sequence[Any]) -> list[tuple[str, Any]]:
    from da3c_opt.reliability import summarise_campaign

    groups: list[tuple[str, Any]] = [("all", summarise_campaign(outcomes))]
    keys = [
        ("arms", lambda p: "arms" if p["arms"] else "fixed polygons"),
        ("saturation", lambda p: p["saturation"]),
        ("delay", lambda p: f"delay {1000 * p['delay']:g} ms"),
    ]
    for _name, key in keys:
        labels = sorted({key(o.params) for o in outcomes})
        for lab in labels:
            sel = [o for o in outcomes if key(o.params) == lab]
            groups.append((lab, summarise_campaign(sel)))
    return groups


def safety_table(outcomes: Sequence[Any], duration: float) -> str:
    lines = [
        f"**Safety property** — {len(outcomes)} random scenarios of {duration:g} s at 500 Hz "
        "(seeds 0 … n − 1 of `random_case`). Violations count the (step, robot) samples with "
        "an applied force outside its set or a joint torque beyond τmax; *errors* are runs a "
        "controller stopped with a `Da3cError` (diverged gains, never an unsafe command). "
        "Tracking error: per-scenario (mean |e_x| + mean |e_y|)/2 against the team's modified "
        "reference [m/s].",
        "",
        "| group | scenarios | ok | violating runs | violating samples | errors (diverged) "
        "| max force ratio | max torque ratio | error mean | p50 | p90 | p99 | max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for lab, s in _groups(outcomes):
        lines.append(
            f"| {lab} | {s.n_scenarios} | {s.n_ok} | {s.n_violation} | {s.violating_samples} "
            f"| {s.n_error} | {s.max_force_ratio:.9f} | {s.max_torque_ratio:.9f} "
            f"| {s.error_mean:.4f} | {s.error_p50:.4f} | {s.error_p90:.4f} "
            f"| {s.error_p99:.4f} | {s.error_max:.4f} |"
        )
    errs = [o for o in outcomes if o.status.startswith("error")]
    if errs:
        lines += ["", f"Runs stopped by an error (first 20 of {len(errs)}; all in safety.csv):", ""]
        for o in errs[:20]:
            p = o.params
            lines.append(
                f"- seed {p['seed']} ({p['n_robots']} robots, "
                f"{'arms' if p['arms'] else 'fixed'}, {p['saturation']}, "
                f"drop {p['drop']:g}, delay {1000 * p['delay']:g} ms): {o.status[:110]}"
            )
    return "\n".join(lines)


def fault_table(results: Sequence[Any], t_fault: float, duration: float) -> str:
    lines = [
        f"**Faults** — the E3 arm team (planar4_a/b/c on E3's circle, 20 kg, friction 0.2), "
        f"fault at t = {t_fault:g} s, run to {duration:g} s. Errors ‖(e_x, e_y)‖ against the "
        "team's modified reference [m/s]: *before* over [t_f/2, t_f) (grasp offset: the "
        "fault-free run after t_f), *after* over [t_f, end], *late* over the last quarter, "
        "*peak* the largest 1-s moving mean after the fault; *deviation* from the unmodified "
        "desired circle after the fault. Ratios ≤ 1 are inside the limits.",
        "",
        "| fault | saturation | error before | error after | late | peak | deviation after "
        "| max force ratio | max torque ratio | messages after t_f | bounded? |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.description} | {r.saturation} | {r.error_before:.4f} | {r.error_after:.4f} "
            f"| {r.error_late:.4f} | {r.peak_error:.4f} | {r.deviation_after:.4f} "
            f"| {r.max_force_ratio:.6f} | {r.max_torque_ratio:.4f} | {r.messages_after} "
            f"| {'yes' if r.bounded else '**no**'} |"
        )
    return "\n".join(lines)


def _machine() -> str:
    try:
        load = os.getloadavg()[0]
        la = f", load average {load:.1f}"
    except OSError:  # pragma: no cover
        la = ""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores{la}"


def _update_docs(path: Path, text: str) -> None:
    old = path.read_text(encoding="utf-8") if path.is_file() else f"{BEGIN}\n{END}\n"
    if BEGIN not in old or END not in old:
        old = old.rstrip() + f"\n\n{BEGIN}\n{END}\n"
    head, rest = old.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenarios", type=int, default=1000, help="random scenarios (default 1000)")
    p.add_argument("--duration", type=float, default=2.0, help="[s] each scenario (default 2)")
    p.add_argument("--seed0", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--delays", default="0,0.05", help="bus delays drawn from [s] (default 0,0.05)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--out", default="da3c_out/reliability", help="output directory")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-safety", action="store_true", help="skip the random scenarios")
    p.add_argument("--no-faults", action="store_true", help="skip the fault runs")
    p.add_argument("--t-fault", type=float, default=10.0, help="[s] fault time (default 10)")
    p.add_argument("--fault-duration", type=float, default=30.0, help="[s] (default 30)")
    p.add_argument("--saturations", default="box,polytope", help="fault runs' saturation modes")
    p.add_argument("--docs", default=None, help="Markdown file whose generated part to replace")
    args = p.parse_args(argv)
    if args.scenarios < 1:
        p.error("--scenarios must be a positive integer")

    from da3c_opt.reliability import run_faults, summarise_campaign

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"machine": _machine()}
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    parts = [
        f"Generated by `python sims/reliability.py {' '.join(argv or sys.argv[1:])}` on {stamp} "
        f"({summary['machine']}; timings are CPU time and noisy on this shared machine)."
    ]
    if not args.no_safety:
        delays = tuple(float(v) for v in args.delays.split(","))
        t0 = time.perf_counter()
        outs = run_safety(
            args.scenarios, args.duration, args.seed0, args.workers, delays, not args.json
        )
        wall = time.perf_counter() - t0
        _write_csv([o.row() for o in outs], out / "safety.csv")
        s = summarise_campaign(outs)
        summary["safety"] = dataclasses.asdict(s) | {"wall_time": wall, "duration": args.duration}
        summary["safety_groups"] = {lab: dataclasses.asdict(g) for lab, g in _groups(outs)}
        parts.append(safety_table(outs, args.duration))
        parts.append(
            f"CPU time {s.cpu_time:.0f} s for {s.n_scenarios} × {args.duration:g} s simulated "
            f"({s.cpu_time / (s.n_scenarios * args.duration):.2f} s CPU per simulated second), "
            f"wall {wall:.0f} s with {args.workers} worker(s)."
        )
    if not args.no_faults:
        sats = tuple(v.strip() for v in args.saturations.split(",") if v.strip())
        from tqdm import tqdm

        n_f = 10 * len(sats)
        bar = tqdm(total=n_f, unit="fault", file=sys.stderr, disable=args.json)
        res = run_faults(
            t_fault=args.t_fault,
            duration=args.fault_duration,
            saturations=sats,
            on_result=lambda r: bar.update(1),
        )
        bar.close()
        _write_csv([dataclasses.asdict(r) for r in res], out / "faults.csv")
        summary["faults"] = [dataclasses.asdict(r) for r in res]
        parts.append(fault_table(res, args.t_fault, args.fault_duration))
    text = "\n\n".join(parts)
    (out / "tables.md").write_text(text + "\n", encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    if args.docs:
        _update_docs(Path(args.docs), text)
    if args.json:
        print(json.dumps(summary, default=str))
    else:
        print(text)
        print(f"\n-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
