"""Real-time factor of the team simulator's two engines, python vs generated, in one run, on
every configuration family the generated engine covers: E2 (box and polytope saturation; the
paper law and the tuned preset's robust law; a 100 ms delayed bus with 0.5 drop), E4 (events),
E3 (arms, with and without the null-space optimisation, box and polytope saturation; the tuned
preset on the delayed bus).

Every figure is one ``simulate(...)`` at 500 Hz, each in a fresh Python process so that nothing
is cached in memory. The generated engine runs ``--duration`` simulated seconds; the Python
engine runs ``--python-duration`` (default 10 s: it runs at about real time, and its cost per
step is constant along a run) and its real-time factor is that of its own run — the table says
both durations:

* ``python``: the reference engine (``engine="python"``);
* ``generated cold``: a fresh, empty code cache (``DA3C_CACHE``): building the chunk function,
  generating and compiling its C, and the run;
* ``generated warm``: the same cache, now holding the library (a new process: the library is
  found by its layout, :mod:`da3c_opt.symbolic.step_cache`, with no graph built), and the run;
* ``hot``: each generated process runs the same simulation a second time (nothing left to
  build; for ``python`` the one run is repeated in the figure).

Each generated figure also gives its parts (``parts``, from :data:`da3c_opt.symbolic.step_cache.
TIMES`): ``key_s`` (the cache key: hashing the package's files), ``graph_s`` (building the
expression graph and generating its C), ``compile_s`` (gcc), ``load_s`` (verifying and loading
the library); the rest of ``wall_s`` is the run. ``import_s`` is the process's import of the
package, before the timed call (not in ``wall_s``); ``lazy_import_s`` / ``lazy_import_cpu_s``
the wall / CPU time, inside the timed call, of the modules imported on first use (for E3 the
arm models and pinocchio, ~0.2 s of CPU), and ``cpu_real_time_factor_without_imports`` the CPU
figure without them. ``cpu_s``: the CPU time of
the process and its children (gcc) over the same call, and ``cpu_real_time_factor`` the
simulated time per CPU second, which depends less on the other jobs of a shared machine than
the wall-clock figure. The load average is printed before and after.

    python benchmarks/team_engines.py [--duration 60] [--python-duration 10] [--only e3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from typing import Any

#: case -> (scenario, null-space optimisation, preset or "", saturation or "", delay [s], drop)
CASES = {
    "e2 box": ("e2", False, "", "", 0.0, 0.0),
    "e2 polytope": ("e2", False, "", "polytope", 0.0, 0.0),
    "e2 tuned": ("e2", False, "tuned", "", 0.0, 0.0),
    "e2 tuned bus": ("e2", False, "tuned", "", 0.1, 0.5),
    "e4": ("e4", False, "", "", 0.0, 0.0),
    "e3 without": ("e3", False, "", "", 0.0, 0.0),
    "e3 with": ("e3", True, "", "", 0.0, 0.0),
    "e3 poly without": ("e3", False, "", "polytope", 0.0, 0.0),
    "e3 poly with": ("e3", True, "", "polytope", 0.0, 0.0),
    "e3 tuned bus": ("e3", True, "tuned", "", 0.1, 0.5),
}

_RUN = """
import json, resource, sys, time
t_start = time.perf_counter()
def cpu():  # this process's and its children's (gcc's) CPU time [s]
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime
from da3c_opt.evaluation.presets import apply_preset
from da3c_opt.symbolic import step_cache
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import BusSpec, load_scenario
name, opt, preset, sat, delay, drop, dur, engine = sys.argv[1:9]
sc = load_scenario(name)
if preset:
    sc = apply_preset(sc, preset)
bus = BusSpec(delay=float(delay), drop=float(drop), seed=1)
walls, cpus, parts = [], [], {}
import_s = time.perf_counter() - t_start
import builtins
_import, _depth, lazy = builtins.__import__, [0], [0.0, 0.0]
def timed_import(*a, **k):  # the modules the call imports on first use: their wall and CPU time
    if _depth[0]:
        return _import(*a, **k)
    _depth[0], t, c = 1, time.perf_counter(), cpu()
    try:
        return _import(*a, **k)
    finally:
        _depth[0] = 0
        lazy[0] += time.perf_counter() - t
        lazy[1] += cpu() - c
builtins.__import__ = timed_import
for _ in range(1 if engine == "python" else 2):  # the second call: nothing left to build
    t0, c0 = time.perf_counter(), cpu()
    run = simulate(sc, "v", optimise=opt == "1", duration=float(dur), engine=engine,
                   saturation=sat or None, bus=bus)
    walls.append(time.perf_counter() - t0)
    cpus.append(cpu() - c0)
    if not parts:
        parts = dict(step_cache.TIMES)
        lazy_s, lazy_cpu_s = lazy
print(json.dumps({"wall_s": walls[0], "hot_wall_s": walls[-1], "messages": run.messages,
                  "cpu_s": cpus[0], "hot_cpu_s": cpus[-1], "import_s": import_s,
                  "lazy_import_s": lazy_s, "lazy_import_cpu_s": lazy_cpu_s, "parts": parts}))
"""


def _one(case: tuple[Any, ...], duration: float, engine: str, cache: str) -> dict[str, Any]:
    env = {**os.environ, "DA3C_CACHE": cache}
    name, optimise, preset, sat, delay, drop = case
    cfg = [name, "1" if optimise else "0", preset, sat, str(delay), str(drop)]
    args = [sys.executable, "-c", _RUN, *cfg, str(duration), engine]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    r: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    r["duration_s"] = duration
    r["real_time_factor"] = duration / r["wall_s"]
    r["hot_real_time_factor"] = duration / r["hot_wall_s"]
    r["cpu_real_time_factor"] = duration / r["cpu_s"]  # simulated s per CPU s (gcc's included)
    # the same without the modules imported on first use inside the call (pinocchio for E3)
    r["cpu_real_time_factor_without_imports"] = duration / (r["cpu_s"] - r["lazy_import_cpu_s"])
    return r


def measure(duration: float, python_duration: float, only: str = "") -> dict[str, Any]:
    """{case: {engine: {duration_s, wall_s, real_time_factor, hot_wall_s,
    hot_real_time_factor, messages}}} for the cases whose name contains ``only``, and the
    load averages."""
    result: dict[str, Any] = {"load_before": os.getloadavg(), "duration_s": duration}
    result["python_duration_s"] = python_duration
    for case, cfg in CASES.items():
        if only not in case:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            cache = os.path.join(tmp, "cache")
            os.mkdir(cache, 0o700)
            result[case] = {
                "python": _one(cfg, python_duration, "python", cache),
                "generated cold": _one(cfg, duration, "generated", cache),
                "generated warm": _one(cfg, duration, "generated", cache),
            }
    result["load_after"] = os.getloadavg()
    return result


def _parts(r: dict[str, Any]) -> str:
    """The per-part times of a generated run, e.g. ``; graph 0.13 s, gcc 2.38 s, run 0.09 s``."""
    parts = r.get("parts") or {}
    if not parts:
        return ""
    names = (("key_s", "key"), ("graph_s", "graph and C source"), ("compile_s", "gcc"))
    names += (("load_s", "load"),)
    got = [(label, parts[k]) for k, label in names if k in parts]
    rest = r["wall_s"] - sum(v for _, v in got)
    text = ", ".join(f"{label} {v:.3f} s" for label, v in [*got, ("run", rest)])
    return f"; {'hit' if parts.get('hit') else 'miss'}: {text}"


def format_text(result: dict[str, Any]) -> str:
    """The lines of a :func:`measure` result: one per case and engine, with the load."""
    lines = ["load average before: {:.2f} {:.2f} {:.2f}".format(*result["load_before"])]
    for case in CASES:
        for engine, r in result.get(case, {}).items():
            lines.append(
                f"  {case:<15s} {engine:<15s} {r['wall_s']:8.2f} s for {r['duration_s']:g} s"
                f" simulated: {r['real_time_factor']:7.1f}x real time; again in the same"
                f" process {r['hot_wall_s']:6.2f} s: {r['hot_real_time_factor']:7.1f}x"
                f" ({r['messages']} messages); CPU {r['cpu_s']:.2f} s:"
                f" {r['cpu_real_time_factor']:.1f}x, without the {r['lazy_import_cpu_s']:.3f} s"
                f" of imports on first use {r['cpu_real_time_factor_without_imports']:.1f}x"
                f"{_parts(r)}"
            )
    lines.append("load average after: {:.2f} {:.2f} {:.2f}".format(*result["load_after"]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s per generated run")
    ap.add_argument("--python-duration", type=float, default=10.0, help="simulated s, python")
    ap.add_argument("--only", default="", help="only the cases whose name contains this")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    result = measure(args.duration, args.python_duration, args.only)
    if args.json:
        print(json.dumps(result))
        return 0
    print(format_text(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
