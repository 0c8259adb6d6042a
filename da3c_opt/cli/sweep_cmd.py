"""``da3c sweep SPEC``: a Monte-Carlo parameter sweep on a local process pool or on Ray.

Output: ``OUT/results.csv`` (one row per run, appended as runs finish), ``OUT/summary.json``,
``OUT/sweep.png``; re-running the same command resumes (runs already in the table are skipped).
With ``--json`` exactly one JSON object is printed on stdout (the summary with the paths).
A resume with a changed spec is refused (``--new`` starts a separate run); a spec's ``imports``
run code and are honoured only with ``--allow-imports``, never with ``--dry-run``, which streams
its listing (a spec of millions of runs is never held in memory).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep (Monte-Carlo campaign) locally or on Ray",
        description="Run the sweep described by SPEC (a TOML file, or the name of a shipped "
        "spec) and write one table row per run. Re-running resumes.",
    )
    p.add_argument("spec", nargs="?", help="sweep spec (TOML file or shipped spec name)")
    p.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="executor (default local)"
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (HOST:PORT, ray://HOST:PORT or auto); default: a local "
        "Ray instance",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes / Ray CPUs (default: all)"
    )
    p.add_argument(
        "--out", default=None, help="output directory (default da3c_out/sweeps/<spec name>)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    p.add_argument(
        "--new",
        action="store_true",
        help="start a separate run in a fresh directory (OUT-2, OUT-3, ...) instead of resuming",
    )
    p.add_argument(
        "--allow-imports",
        action="store_true",
        help="honour the spec's imports (imports RUN CODE: only for specs you trust; never "
        "with --dry-run)",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw the figure")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--dry-run", action="store_true", help="validate the spec and list the runs, run nothing"
    )
    p.add_argument(
        "--list-targets", action="store_true", help="list the targets and their parameters"
    )
    p.set_defaults(func=run)


def _list_targets(as_json: bool) -> int:
    from da3c_opt.sweep import available_targets, get_target

    info: dict[str, dict[str, Any]] = {}
    for name in available_targets():
        t = get_target(name)
        info[name] = {
            "description": t.description,
            "parameters": {
                k: {"type": p.describe(), "default": t.defaults[k], "doc": p.doc}
                for k, p in t.parameters.items()
            },
            "metrics": list(t.metrics),
        }
    if as_json:
        print(json.dumps(info))
        return 0
    for name, d in info.items():
        print(f"{name}: {d['description']}")
        for k, v in d["parameters"].items():
            print(f"    {k:<22} {v['type']:<40} default {v['default']!r}  {v['doc']}")
        print(f"    metrics: {', '.join(d['metrics'])}")
    return 0


def _dry_run(spec: Any, as_json: bool) -> int:
    """List the runs, streaming (one run in memory at a time)."""
    import itertools
    import sys

    from da3c_opt.sweep.spec import iter_runs

    n = spec.n_runs
    if not as_json:
        print(f"sweep {spec.name}: target {spec.target}, {n} runs")
        for r in itertools.islice(iter_runs(spec), 20):
            print(f"  {r.index:>5} {r.run_id} {r.params}")
        if n > 20:
            print(f"  ... {n - 20} more")
        return 0
    head = json.dumps({"name": spec.name, "target": spec.target, "n_runs": n})
    out = sys.stdout
    out.write(head[:-1] + ', "runs": [')
    for r in iter_runs(spec):
        item = {"index": r.index, "run_id": r.run_id, "seed": r.seed, "params": r.params}
        out.write(("" if r.index == 0 else ", ") + json.dumps(item))
    out.write("]}\n")
    return 0


def run(args: argparse.Namespace) -> int:
    from da3c_opt.errors import ScenarioError
    from da3c_opt.sweep import load_spec, run_sweep

    if args.list_targets:
        return _list_targets(args.json)
    if not args.spec:
        raise ScenarioError("spec", "a sweep spec file (da3c sweep SPEC)")
    spec = load_spec(args.spec, allow_imports=args.allow_imports and not args.dry_run)
    out = Path(args.out) if args.out else Path("da3c_out") / "sweeps" / spec.name
    if args.dry_run:
        return _dry_run(spec, args.json)
    summary = run_sweep(
        spec,
        out,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        retry_failed=args.retry_failed,
        plot=not args.no_plot,
        new=args.new,
    )
    if args.json:
        print(json.dumps(summary.to_dict()))
    else:
        print(summary.format())
    return 0
