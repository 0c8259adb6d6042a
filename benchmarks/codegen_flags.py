"""The generated team engine's compile cost against its run time, per gcc optimisation level.

``symbolic.codegen.BASE_FLAGS`` compiles every library with ``-O3``. A lower level would make
the first run of a configuration (and the test suite, which compiles every library it uses
into a fresh cache) cheaper, at the price of every later run. For each case and each level
``-O0 .. -O3``, in a fresh process with an empty cache: the CPU time of gcc for the chunk
library of a 60 s run, and the median wall time of three more 60 s runs with that library
loaded (nothing left to build). Ratios are against ``-O3`` of the same case, measured in the
same invocation.

    python benchmarks/codegen_flags.py [--only e3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from typing import Any

#: case -> (scenario, null-space optimisation, saturation or "")
CASES = {
    "e2 box": ("e2", False, ""),
    "e2 polytope": ("e2", False, "polytope"),
    "e3 without": ("e3", False, ""),
    "e3 poly with": ("e3", True, "polytope"),
}
LEVELS = ("-O0", "-O1", "-O2", "-O3")

_RUN = """
import json, resource, statistics, sys, time
import da3c_opt.symbolic.codegen as cg
cg.BASE_FLAGS = (sys.argv[4], "-fPIC", "-shared")
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario
def gcc_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime
sc = load_scenario(sys.argv[1])
kw = dict(optimise=sys.argv[2] == "1", duration=60.0, engine="generated",
          saturation=sys.argv[3] or None)
c0 = gcc_cpu()
simulate(sc, "v", **kw)
gcc = gcc_cpu() - c0
walls = []
for _ in range(3):
    t0 = time.perf_counter()
    simulate(sc, "v", **kw)
    walls.append(time.perf_counter() - t0)
print(json.dumps({"gcc_cpu_s": gcc, "run_s": statistics.median(walls)}))
"""


def _one(case: tuple[str, bool, str], level: str) -> dict[str, float]:
    name, optimise, sat = case
    with tempfile.TemporaryDirectory() as tmp:
        os.chmod(tmp, 0o700)
        out = subprocess.run(
            [sys.executable, "-c", _RUN, name, "1" if optimise else "0", sat, level],
            env={**os.environ, "DA3C_CACHE": tmp},
            capture_output=True,
            text=True,
            check=True,
        )
    r: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return r


def measure(only: str = "") -> dict[str, Any]:
    """{case: {level: {gcc_cpu_s, run_s, gcc_vs_O3, run_vs_O3}}} and the load averages."""
    result: dict[str, Any] = {"load_before": os.getloadavg()}
    for case, cfg in CASES.items():
        if only not in case:
            continue
        rows = {lv: _one(cfg, lv) for lv in LEVELS}
        ref = rows["-O3"]
        for r in rows.values():
            r["gcc_vs_O3"] = r["gcc_cpu_s"] / ref["gcc_cpu_s"]
            r["run_vs_O3"] = r["run_s"] / ref["run_s"]
        result[case] = rows
    result["load_after"] = os.getloadavg()
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="only the cases whose name contains this")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    res = measure(args.only)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"load average before: {res['load_before']}")
    for case in CASES:
        for lv, r in res.get(case, {}).items():
            print(
                f"  {case:14s} {lv}: gcc {r['gcc_cpu_s']:6.2f} s CPU ({r['gcc_vs_O3']:4.2f}x -O3),"
                f" 60 s run {r['run_s']:6.3f} s ({r['run_vs_O3']:4.2f}x -O3)"
            )
    print(f"load average after: {res['load_after']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
