"""Sweep throughput (runs per second) with 1 and 2 workers, local pool and Ray, on this machine.

Two workloads: ``capability_planar`` (300 runs of ~0.3 ms: measures the executor's overhead) and
a short E2 sweep (16 runs of 5 s simulated, ~0.5-1 s each: measures scaling). Prints one line per
measurement and a JSON list at the end. Timings depend on the machine's load: run it on an idle
machine for numbers to quote.

    python sweeps/throughput.py [--skip-ray] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    from da3c_opt.sweep import load_spec, run_sweep, spec_from_dict
    from da3c_opt.sweep.ray_backend import ray_available

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--skip-ray", action="store_true")
    ap.add_argument("--out", default=None, help="scratch directory (default: a temporary one)")
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp(prefix="da3c_sweep_tp_"))
    cap = load_spec(HERE / "capability_planar.toml")
    e2d = tomllib.loads((HERE / "e2_robustness.toml").read_text())
    e2d["samples"], e2d["name"] = 8, "e2_short"
    e2d["base"]["duration"] = 5.0
    e2 = spec_from_dict(e2d)
    backends = ["local"] + ([] if args.skip_ray or not ray_available() else ["ray"])
    results = []
    for spec in (cap, e2):
        for backend in backends:
            for workers in (1, 2):
                out = root / f"{spec.name}_{backend}_{workers}"
                shutil.rmtree(out, ignore_errors=True)
                s = run_sweep(
                    spec, out, backend=backend, workers=workers, progress=False, plot=False
                )
                row = {
                    "sweep": spec.name,
                    "backend": backend,
                    "workers": workers,
                    "runs": s.n_executed,
                    "wall_s": round(s.wall_time_s, 3),
                    "runs_per_s": round(s.throughput, 2),
                    "steady_runs_per_s": round(s.steady_throughput, 2),
                }
                results.append(row)
                print(row, file=sys.stderr, flush=True)
    print(json.dumps(results))
    return 0


if __name__ == "__main__":  # required: the spawn-based pool re-imports the main module
    sys.exit(main())
