"""``da3c reliability safety|faults|summary``: the safety campaign over random teams, the fault
table, and the tables of campaigns joined from their result directories.

Both run on the sweep machinery (:func:`da3c_opt.sweep.run_sweep`, targets of
:mod:`da3c_opt.sweep.target_reliability`): a process pool (``--workers``), a progress bar on
stderr, one table row per run in ``OUT/results.csv``; the same command again resumes (runs
already in the table are skipped). ``--json`` prints exactly one JSON object on stdout::

    da3c reliability safety --scenarios N --duration S --delays 0,0.05,0.1 --drops 0,0.5 \\
        --adaptation robust [--exchange paper] [--seed0 K] [--workers W] [--engine auto|python]
        [--json]
    → {"scenarios", "diverged", "violating_runs", "error": {"p50", "p99", "max"},
       "adaptation", "delays", "drops", "by_delay": {...}, "stopped": [...], ...}

    da3c reliability faults [--faults a,b] [--saturations box,polytope] [--t-fault 10]
        [--duration 30] [--adaptation NAME] [--engine auto|python] [--json]

    da3c reliability summary DIR [DIR ...] [--json] [--teams FILE.csv]
    → Markdown tables (or one JSON object {"campaigns": [...]}) of the campaigns in the
      directories: blocks of seeds joined, each law over the seeds every law finished
      (:func:`da3c_opt.reliability.campaigns.join_campaigns`).

A safety directory grows: the same command with a larger ``--scenarios`` keeps the teams
already run (scenario i keeps its seed) and runs the new ones.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from da3c_opt.errors import InvalidInputError


def register(sub: Any) -> None:
    p = sub.add_parser(
        "reliability",
        help="safety campaign over random teams, and the fault table",
        description="Reliability campaigns of the DA3C team (docs/reliability.md).",
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    s = kinds.add_parser("safety", help="random teams with a delayed / lossy bus")
    s.add_argument("--scenarios", type=int, default=100, help="number of random teams")
    s.add_argument("--duration", type=float, default=2.0, help="simulated time per team [s]")
    s.add_argument("--delays", default="0,0.05", help="bus delays to draw from [s]")
    s.add_argument("--drops", default="0,0.2,0.5", help="drop probabilities to draw from")
    s.add_argument("--seed0", type=int, default=0, help="seed of the first team")
    _common(s)
    s.set_defaults(func=run_safety)
    f = kinds.add_parser("faults", help="faults on E3's arm team")
    f.add_argument("--faults", default=None, help="comma-separated fault names (default all)")
    f.add_argument("--saturations", default="box,polytope", help="box, polytope or both")
    f.add_argument("--t-fault", type=float, default=10.0, help="fault time [s]")
    f.add_argument("--duration", type=float, default=30.0, help="run length [s]")
    _common(f)
    f.set_defaults(func=run_faults)
    m = kinds.add_parser("summary", help="join safety result directories into the tables")
    m.add_argument(
        "directories",
        nargs="+",
        help="output directories of 'reliability safety', or per-team tables (.csv) of --teams",
    )
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    m.add_argument("--teams", default=None, help="also write the per-team table (CSV) here")
    m.set_defaults(func=run_summary)
    p.set_defaults(func=lambda args: _missing_kind())


def _missing_kind() -> int:
    raise InvalidInputError(
        "KIND", "'safety', 'faults' or 'summary' (da3c reliability KIND --help)"
    )


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--adaptation", default="paper", help="paper, projection, sigma, e_mod, ...")
    p.add_argument("--exchange", default="paper", help="paper, discard, compensate")
    p.add_argument(
        "--engine",
        default="auto",
        help="team engine: auto (generated code where it gives the same run), python",
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", default=None, help="output directory (default da3c_out/reliability)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check_names(args: argparse.Namespace) -> None:
    from da3c_opt.control.adaptation import ADAPTATIONS
    from da3c_opt.control.message_age import EXCHANGES

    if args.adaptation not in ADAPTATIONS:
        raise InvalidInputError("--adaptation", f"one of {list(ADAPTATIONS)}", args.adaptation)
    if args.exchange not in EXCHANGES:
        raise InvalidInputError("--exchange", f"one of {list(EXCHANGES)}", args.exchange)
    if args.engine not in ("auto", "python"):
        raise InvalidInputError("--engine", "'auto' or 'python'", args.engine)


def _positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidInputError(name, "a positive, finite number", value)
    return float(value)


def _out(args: argparse.Namespace, kind: str, base: dict[str, Any]) -> Path:
    if args.out:
        return Path(args.out)
    tag = hashlib.sha256(json.dumps(base, sort_keys=True).encode()).hexdigest()[:8]
    return Path("da3c_out") / "reliability" / f"{kind}_{args.adaptation}_{tag}"


def _sweep(spec_data: dict[str, Any], out: Path, args: argparse.Namespace) -> list[Any]:
    from da3c_opt.sweep import read_table, run_sweep, spec_from_dict

    spec = spec_from_dict(spec_data, name=spec_data["name"])
    run_sweep(spec, out, workers=args.workers, progress=not args.no_progress, plot=False)
    return read_table(out / "results.csv")


def _metric(row: Any, name: str) -> float:
    v = row.metric(name)
    return math.nan if v is None else float(v)


def summarise_safety(rows: list[Any]) -> dict[str, Any]:
    """Counts and the error distribution of completed runs, overall and per group
    (:func:`da3c_opt.reliability.campaigns.campaign_tables`), and the failed runs."""
    from da3c_opt.reliability.campaigns import campaign_tables, teams_of_rows

    teams, failed = teams_of_rows(rows)
    out = campaign_tables(teams)
    out["failed_runs"] = failed
    return out


def run_safety(args: argparse.Namespace) -> int:
    from da3c_opt.sweep.target_reliability import parse_list

    _check_names(args)
    if args.scenarios < 1:
        raise InvalidInputError("--scenarios", "a positive number of teams", args.scenarios)
    if args.seed0 < 0:
        raise InvalidInputError("--seed0", "a non-negative seed", args.seed0)
    duration = _positive(args.duration, "--duration")
    delays = parse_list(args.delays, "--delays")
    drops = parse_list(args.drops, "--drops", upper=1.0)
    base = {
        "duration": duration,
        "delays": ",".join(f"{d:g}" for d in delays),
        "drops": ",".join(f"{d:g}" for d in drops),
        "adaptation": args.adaptation,
        "exchange": args.exchange,
        "engine": args.engine,
    }
    spec = {
        "name": "reliability_safety",
        "target": "reliability_safety",
        "seed": 0,
        "samples": 1,
        "base": base,
        "parameters": {
            "scenario": {"grid": list(range(args.seed0, args.seed0 + args.scenarios))},
        },
    }
    out = _out(args, "safety", base)
    rows = _sweep(spec, out, args)
    summary = summarise_safety(rows)
    summary.update(adaptation=args.adaptation, exchange=args.exchange, delays=list(delays))
    summary.update(drops=list(drops), duration=duration, seed0=args.seed0, table=str(out))
    if args.json:
        print(json.dumps(summary))
        return 0
    e = summary["error"]
    print(
        f"{summary['scenarios']} teams of {duration:g} s, adaptation {args.adaptation}, "
        f"delays {list(delays)} s, drops {list(drops)}: {summary['diverged']} diverged, "
        f"{summary['violating_runs']} violating; error p50 {e['p50']}, p99 {e['p99']}, "
        f"max {e['max']} m/s (table {out / 'results.csv'})"
    )
    for d, b in summary["by_delay"].items():
        print(
            f"  delay {d} s: {b['scenarios']} teams, {b['diverged']} diverged, "
            f"{b['violating_runs']} violating, error p99 {b['error']['p99']}"
        )
    return 0


def run_faults(args: argparse.Namespace) -> int:
    from da3c_opt.reliability import FAULTS

    _check_names(args)
    names = list(FAULTS) if args.faults is None else args.faults.split(",")
    for n in names:
        if n not in FAULTS:
            raise InvalidInputError("--faults", f"names from {list(FAULTS)}", n)
    sats = args.saturations.split(",")
    for s in sats:
        if s not in ("box", "polytope"):
            raise InvalidInputError("--saturations", "box and/or polytope", s)
    duration = _positive(args.duration, "--duration")
    t_fault = _positive(args.t_fault, "--t-fault")
    if duration <= t_fault:
        raise InvalidInputError("--duration", f"a run longer than --t-fault {t_fault}", duration)
    base = {"t_fault": t_fault, "duration": duration, "adaptation": args.adaptation}
    base.update(exchange=args.exchange, engine=args.engine)
    spec = {
        "name": "reliability_faults",
        "target": "reliability_fault",
        "seed": 0,
        "samples": 1,
        "base": base,
        "parameters": {"saturation": {"grid": sats}, "fault": {"grid": names}},
    }
    out = _out(args, "faults", base)
    rows = _sweep(spec, out, args)
    table = []
    for r in rows:
        entry: dict[str, Any] = {"fault": r.param("fault"), "saturation": r.param("saturation")}
        entry["status"] = r.status
        if r.status == "ok":
            from da3c_opt.sweep.target_reliability import FAULT_METRICS

            entry.update({m: _metric(r, m) for m in FAULT_METRICS})
            entry["bounded"] = bool(entry["bounded"])
        table.append(entry)
    if args.json:
        print(
            json.dumps(
                {
                    "adaptation": args.adaptation,
                    "exchange": args.exchange,
                    "t_fault": t_fault,
                    "duration": duration,
                    "faults": table,
                }
            )
        )
        return 0
    print(f"faults on E3's arm team, adaptation {args.adaptation}, fault at {t_fault:g} s:")
    for e in table:
        if e["status"] != "ok":
            print(f"  {e['fault']:<18} {e['saturation']:<9} failed")
            continue
        print(
            f"  {e['fault']:<18} {e['saturation']:<9} error before {e['error_before']:.4f} "
            f"after {e['error_after']:.4f} peak {e['peak_error']:.4f} m/s, "
            f"bounded {'yes' if e['bounded'] else 'NO'}"
        )
    return 0


def run_summary(args: argparse.Namespace) -> int:
    from da3c_opt.reliability.campaigns import join_campaigns, markdown, teams_csv
    from da3c_opt.sweep.outdir import write_atomic

    campaigns = join_campaigns(args.directories)
    if args.teams:
        write_atomic(Path(args.teams), teams_csv(args.directories).encode())
    if args.json:
        print(json.dumps({"campaigns": campaigns}))
    else:
        print(markdown(campaigns), end="")
    return 0
