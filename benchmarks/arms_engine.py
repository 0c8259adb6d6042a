"""Real-time factor of the team simulator's two engines on the scenarios with arms (E3, with and
without the null-space optimisation, box and polytope saturation) and on E4, python vs
generated, in one run.

Every figure is one ``simulate(...)`` of ``--duration`` simulated seconds at 500 Hz, each in a
fresh Python process so that nothing is cached in memory:

* ``python``: the reference engine (``engine="python"``);
* ``generated cold``: a fresh, empty code cache (``DA3C_CACHE``): building the chunk function,
  generating and compiling its C, and the run;
* ``generated warm``: the same cache, now holding the library (a new process: the chunk
  function is built again and the cached library loaded), and the run;
* ``hot``: each generated process runs the same simulation a second time (nothing left to
  build; for ``python`` the one run is repeated in the figure).

The machine is shared: the load average is printed before and after.

    python benchmarks/arms_engine.py [--duration 60] [--case "e3 poly with" ...] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from typing import Any

CASES = {
    "e3 without": ("e3", False, "box"),
    "e3 with": ("e3", True, "box"),
    "e3 poly without": ("e3", False, "polytope"),
    "e3 poly with": ("e3", True, "polytope"),
    "e4": ("e4", False, "box"),
}

_RUN = """
import json, sys, time
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario
sc = load_scenario(sys.argv[1])
opt, dur, engine, sat = sys.argv[2] == "1", float(sys.argv[3]), sys.argv[4], sys.argv[5]
walls = []
for _ in range(1 if engine == "python" else 2):  # the second call: nothing left to build
    t0 = time.perf_counter()
    run = simulate(sc, "v", optimise=opt, saturation=sat, duration=dur, engine=engine)
    walls.append(time.perf_counter() - t0)
print(json.dumps({"wall_s": walls[0], "hot_wall_s": walls[-1], "messages": run.messages}))
"""


def _one(case: tuple[str, bool, str], duration: float, engine: str, cache: str) -> dict[str, Any]:
    name, optimise, saturation = case
    env = {**os.environ, "DA3C_CACHE": cache}
    opt = "1" if optimise else "0"
    args = [sys.executable, "-c", _RUN, name, opt, str(duration), engine, saturation]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    r: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    r["real_time_factor"] = duration / r["wall_s"]
    r["hot_real_time_factor"] = duration / r["hot_wall_s"]
    return r


def measure(duration: float, cases: list[str] | None = None) -> dict[str, Any]:
    """{case: {engine: {wall_s, real_time_factor, hot_wall_s, hot_real_time_factor,
    messages}}} of ``cases`` (default: all of :data:`CASES`) and the load averages."""
    result: dict[str, Any] = {"load_before": os.getloadavg(), "duration_s": duration}
    for case in cases or list(CASES):
        spec = CASES[case]
        with tempfile.TemporaryDirectory() as tmp:
            cache = os.path.join(tmp, "cache")
            os.mkdir(cache, 0o700)
            result[case] = {
                "python": _one(spec, duration, "python", cache),
                "generated cold": _one(spec, duration, "generated", cache),
                "generated warm": _one(spec, duration, "generated", cache),
            }
    result["load_after"] = os.getloadavg()
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--case", action="append", choices=list(CASES), help="only these cases")
    args = ap.parse_args(argv)
    result = measure(args.duration, args.case)
    if args.json:
        print(json.dumps(result))
        return 0
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*result["load_before"]))
    for case in args.case or list(CASES):
        for engine, r in result[case].items():
            print(
                f"  {case:<15s} {engine:<15s} {r['wall_s']:8.2f} s for {args.duration:.0f} s"
                f" simulated: {r['real_time_factor']:7.1f}x real time; again in the same"
                f" process {r['hot_wall_s']:6.2f} s: {r['hot_real_time_factor']:7.1f}x"
                f" ({r['messages']} messages)"
            )
    print("load average after: {:.2f} {:.2f} {:.2f}".format(*result["load_after"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
