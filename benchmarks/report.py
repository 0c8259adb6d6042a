"""One benchmark report: every benchmark of the project, side by side with its peers, in one run.

    python -m benchmarks [--quick] [--json] [--markdown FILE] [--only SECTION ...]
    da3c bench [--quick] [--json] [--markdown FILE] [--only SECTION ...]

Sections (each reuses the functions of the per-topic benchmark scripts in this directory, so the
numbers are the same as theirs; each script keeps its own command line):

* ``capability`` (``capability.py``): closed form vs CVXPY with every installed solver and vs
  CasADi (interpreted and generated qrqp), the batched closed form, exact vertices vs
  ``pycapacity``;
* ``manipulability`` (``manipulability.py``): the force-manipulability Jacobian, generated C vs
  the numeric pinocchio path, interpreted CasADi and n pinocchio calls;
* ``tracking`` (``tracking.py``): one null-space tracking step (velocity law and QP), the QP
  solvers side by side;
* ``control`` (``control.py``): one full DA3C controller step per robot;
* ``sim`` (``control.py``): real-time factor of the numeric team simulator on E2;
* ``engines`` (``team_engines.py``): real-time factor of the team simulator's generated engine
  against its Python engine on every configuration family (E2 box/polytope/paper/robust/delayed
  lossy bus, E4, E3 with and without the optimisation), cold (compile included) and warm;
* ``pybullet`` (``pybullet_e5.py``): real-time factor of DIRECT-mode E5 runs
  (``da3c_opt.experiments.e5.run_e5``, the loop ``da3c demo`` runs) against the same run on
  the validated path and the engine limits (world only; world and couplings).

The result is one table of rows ``metric, ours, peer, ratio, target, met?`` with the machine
noted (CPU model, cores, load average at start and end, numpy/BLAS). Timings are wall clock on
whatever machine runs this; on a shared machine they are noisy (the load average is printed so a
reader can tell). A section that fails is reported as a row with its error, never hidden.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import os
import platform
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # the per-topic scripts import each other by plain name
    sys.path.insert(0, str(HERE))

TARGETS = {
    "capability_ratio": 300.0,  # closed-form solve vs CVXPY/Clarabel solve, times faster
    "capability_call_ratio": 90.0,  # closed-form public call vs CVXPY/Clarabel call (interleaved)
    "batch_qps": 3e6,  # batched closed form, queries per second
    "jacobian_ratio": 5.0,  # generated force-manipulability Jacobian vs numeric, times faster
    "step_us": 100.0,  # one controller step, microseconds (upper bound)
    "sim_rtf": 100.0,  # numeric team simulator, times real time
    "pybullet_rtf": 15.0,  # PyBullet DIRECT-mode E5 (da3c demo), times real time
    "engine_rtf": 300.0,  # generated team engine, every configuration, times real time
}


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the report.

    Attributes:
        section: benchmark section name.
        metric: what is measured.
        unit: unit of ``ours`` and ``peer`` (``"s"``, ``"queries/s"``, ``"x real time"``).
        ours: our measurement (``None`` if it could not be measured).
        peer_name: the alternative measured in the same run (``""`` if none).
        peer: the peer's measurement, same unit.
        ratio: how many times better ours is than the peer (> 1 = ours better).
        target: the target in words (``""`` if none).
        met: whether the target is met (``None`` if there is no target or no number).
        note: anything else (vertex-set agreement, errors).
    """

    section: str
    metric: str
    unit: str
    ours: float | None
    peer_name: str = ""
    peer: float | None = None
    ratio: float | None = None
    target: str = ""
    met: bool | None = None
    note: str = ""


# --------------------------------------------------------------------------- machine


def machine_info() -> dict[str, Any]:
    """CPU model (``/proc/cpuinfo``), cores, load average, Python, numpy and its BLAS."""
    import numpy as np

    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count() or 0
    blas = "unknown"
    with contextlib.suppress(Exception):
        cfg = np.show_config(mode="dicts")  # type: ignore[call-arg]
        b = cfg["Build Dependencies"]["blas"]
        blas = f"{b.get('name')} {b.get('version')}"
        oc = b.get("openblas configuration")
        if oc:
            blas += f" ({oc.split('MAX_THREADS')[0].strip()})"
    threads = {
        k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS") if k in os.environ
    }
    try:
        load = list(os.getloadavg())
    except OSError:
        load = []
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "load_average_start": load,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "blas": blas,
        "blas_threads_env": threads,
    }


# --------------------------------------------------------------------------- helpers


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence Python- and C-level stdout (solver banners) and warnings inside a section."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _fin(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _ratio(peer: Any, ours: Any) -> float | None:
    """peer / ours for times (how many times faster ours is)."""
    p, o = _fin(peer), _fin(ours)
    return p / o if p is not None and o is not None and o > 0 else None


def _at_least(value: float | None, target: float) -> bool | None:
    return None if value is None else value >= target


# --------------------------------------------------------------------------- sections


def section_capability(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``capability.py``: closed form vs every solver, batch, vertices vs pycapacity."""
    import capability as cap  # benchmarks/capability.py

    res = cap.run(quick, seed=0)
    rows: list[Row] = []
    by = {(r["backend"], r["solver"]): r for r in res["solvers"]}
    cf = by[("closed_form", None)]
    for (backend, solver), r in by.items():
        if backend == "closed_form":
            continue
        name = f"{backend}/{solver}"
        call, solve = (
            _ratio(r["median_call_s"], cf["median_call_s"]),
            _ratio(r["median_solve_s"], cf["median_solve_s"]),
        )
        err = f"max rel err {r['max_rel_err']:.1e}, failures {r['failures']}"
        if (backend, solver) == ("cvxpy", "CLARABEL"):  # the target peer: both levels
            inter = res.get("closed_form_vs_clarabel", {})
            for level, key, ratio, target in (
                ("public call", "median_call_s", inter.get("ratio_call", call), "call"),
                ("solve only", "median_solve_s", solve, "solve"),
            ):
                tgt = TARGETS["capability_call_ratio" if target == "call" else "capability_ratio"]
                note = err
                if target == "call" and "loadavg" in inter:
                    lo, hi = inter["ratio_call_range"]
                    note += f"; interleaved, rounds {lo:.0f}-{hi:.0f}x, load {inter['loadavg']}"
                ours = inter.get("closed_form_call_s", cf[key]) if target == "call" else cf[key]
                peer = inter.get("clarabel_call_s", r[key]) if target == "call" else r[key]
                rows.append(
                    Row(
                        "capability",
                        f"directional max force, closed form, {level}",
                        "s",
                        _fin(ours),
                        name,
                        _fin(peer),
                        _fin(ratio),
                        f">= {tgt:.0f}x",
                        _at_least(_fin(ratio), tgt),
                        note,
                    )
                )
            continue
        solve_note = "" if solve is None else f"solve only {solve:.0f}x; "
        rows.append(
            Row(
                "capability",
                "directional max force, closed form, public call",
                "s",
                _fin(cf["median_call_s"]),
                name,
                _fin(r["median_call_s"]),
                call,
                note=solve_note + err,
            )
        )
    g = res.get("generated_vs_interpreted_qrqp")
    if g:
        mp = g["mapped"]
        rows.append(
            Row(
                "capability",
                "CasADi qrqp generated C, mapped over 2000 QPs (per QP)",
                "s",
                _fin(mp["qrqp_codegen_us_per_qp"] * 1e-6),
                "casadi/qrqp interpreted",
                _fin(mp["qrqp_us_per_qp"] * 1e-6),
                _fin(mp["ratio"]),
                note=f"max |dx| {mp['max_abs_diff_x']:.1e}",
            )
        )
    b = res["batch"]
    qps = _fin(b["queries_per_s"])
    one = _fin(1.0 / cf["median_call_s"]) if cf["median_call_s"] > 0 else None
    rows.append(
        Row(
            "capability",
            f"batched closed form ({b['queries']} queries)",
            "queries/s",
            qps,
            "closed form, one public call at a time",
            one,
            qps / one if qps is not None and one else None,
            f">= {TARGETS['batch_qps']:.0e} queries/s",
            _at_least(qps, TARGETS["batch_qps"]),
            f"max rel err {b['max_rel_err']:.1e}",
        )
    )
    v = res["vertices"]
    if v.get("available"):
        for c in (v[k] for k in cap.VERTEX_CASES):
            lo, hi = c["ratio_range"]
            rows.append(
                Row(
                    "capability",
                    f"exact force-polytope vertices ({c['robot']} {c['m']}x{c['n']}, "
                    f"{c['problems']} problems)",
                    "s",
                    _fin(c["ours_s"]),
                    "pycapacity.robot.force_polytope",
                    _fin(c["pycapacity_s"]),
                    _fin(c["ratio"]),
                    f">= {c['target']:.0f}x",
                    _at_least(_fin(c["ratio"]), c["target"]),
                    f"same vertex set {c['same_vertex_set']}; interleaved, rounds "
                    f"{lo:.1f}-{hi:.1f}x, load {c['loadavg']}",
                )
            )
    else:
        rows.append(
            Row("capability", "exact force-polytope vertices", "s", None, note="no pycapacity")
        )
    f = res.get("qrqp_failure_study")
    if f:
        rates = ", ".join(f"{k} {n}/{f['problems']}" for k, n in f["failures"].items())
        rows.append(Row("capability", "qrqp failures on random LPs", "", None, note=rates))
    return res, rows


def section_manipulability(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``manipulability.py``: force-manipulability Jacobian, generated vs the numeric path."""
    import manipulability as man  # benchmarks/manipulability.py

    res = man.bench_jacobian(quick)
    rows: list[Row] = []
    t = TARGETS["jacobian_ratio"]
    for robot, r in res.items():
        gen = r["api_us"]["generated"]
        for peer in ("numeric", "pinocchio", "casadi"):
            ratio = _ratio(r["api_us"][peer], gen)
            primary = peer == "numeric"
            label = {
                "numeric": "numeric pinocchio path",
                "pinocchio": "n pinocchio calls for dJ/dq",
                "casadi": "interpreted CasADi",
            }[peer]
            rows.append(
                Row(
                    "manipulability",
                    f"force-manip. Jacobian {robot}, generated C, public call",
                    "s",
                    _fin(gen * 1e-6),
                    label,
                    _fin(r["api_us"][peer] * 1e-6),
                    ratio,
                    f">= {t:.0f}x" if primary else "",
                    _at_least(ratio, t) if primary else None,
                    f"max rel diff {r['max_rel_diff_vs_numeric']['generated']:.1e}"
                    if primary
                    else "",
                )
            )
        k = r["kernel_us"]
        rows.append(
            Row(
                "manipulability",
                f"force-manip. Jacobian {robot}, generated C, kernel only",
                "s",
                _fin(k["generated"] * 1e-6),
                "numeric kernel",
                _fin(k["numeric"] * 1e-6),
                _ratio(k["numeric"], k["generated"]),
            )
        )
    return res, rows


def section_tracking(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``tracking.py``: one tracking step, velocity law and QP; the QP solvers side by side."""
    import tracking as trk  # benchmarks/tracking.py

    res = trk.bench_tracking_step(quick)
    rows: list[Row] = []
    for robot, r in res.items():
        if r.get("law_generated_s") is not None:
            rows.append(
                Row(
                    "tracking",
                    f"velocity-law tracking step {robot}, generated Jacobian",
                    "s",
                    _fin(r["law_generated_s"]),
                    "numeric Jacobian",
                    _fin(r["law_numeric_s"]),
                    _ratio(r["law_numeric_s"], r["law_generated_s"]),
                )
            )
        sv = r["solvers"]
        if "daqp" in sv:
            for s, v in sv.items():
                if s == "daqp":
                    continue
                rows.append(
                    Row(
                        "tracking",
                        f"tracking QP solve {robot}, daqp",
                        "s",
                        _fin(sv["daqp"]["median_s"]),
                        s,
                        _fin(v["median_s"]),
                        _ratio(v["median_s"], sv["daqp"]["median_s"]),
                        note=f"{s} failures {v['failures']}/{r['count']}, "
                        f"max |dx| {v['max_dev']:.1e}",
                    )
                )
        rows.append(
            Row(
                "tracking",
                f"full QP tracking step {robot} (build + daqp)",
                "s",
                _fin(r["qp_step_daqp_s"]),
            )
        )
    return res, rows


def section_control(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``control.py``: one full controller step per robot, every case."""
    import control as ctl  # benchmarks/control.py

    n, repeat = (500, 3) if quick else (4000, 5)
    steps = {**ctl.planar_cases(n, repeat), **ctl.spatial_cases(n, repeat)}
    t = TARGETS["step_us"]
    rows = [
        Row(
            "control",
            f"controller step: {name}",
            "s",
            _fin(r["median_us"] * 1e-6),
            target=f"< {t:.0f} us",
            met=r["median_us"] < t,
            note=f"best block {r['min_us']:.1f} us",
        )
        for name, r in steps.items()
    ]
    return {"step_us": steps, "steps_per_case": n, "repeat": repeat}, rows


def section_sim(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``control.py``: real-time factor of ``team.loop.simulate`` on E2 (and a bare loop)."""
    import control as ctl  # benchmarks/control.py

    duration = 4.0 if quick else 30.0
    res = {
        "sim_realtime": ctl.bench_sim_realtime(duration),
        "minimal_e2_loop_box": ctl.minimal_e2_loop(duration, "box"),
    }
    bare = _fin(res["minimal_e2_loop_box"]["real_time_factor"])
    rows: list[Row] = []
    t = TARGETS["sim_rtf"]
    variants = [v for v in res["sim_realtime"] if isinstance(res["sim_realtime"][v], dict)]
    for variant in variants:
        r = res["sim_realtime"][variant]
        if "real_time_factor" not in r:
            continue
        rtf = _fin(r["real_time_factor"])
        rows.append(
            Row(
                "sim",
                f"numeric team sim E2 ({variant}, {duration:g} s, 3 robots, 500 Hz)",
                "x real time",
                rtf,
                "bare 3-robot loop (no logging, Euler)",
                bare,
                rtf / bare if rtf is not None and bare else None,
                f">= {t:.0f}x",
                _at_least(rtf, t),
                f"{100 * r['controller_share']:.0f} % of wall time in controller steps"
                if r.get("controller_share")
                else "",
            )
        )
    return res, rows


def section_engines(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``team_engines.py``: the generated team engine against the Python engine, per
    configuration: cold (fresh cache: build, compile, run) and warm (cached library, new
    process), each against the Python engine's real-time factor in the same run."""
    import team_engines as te  # benchmarks/team_engines.py

    duration, py_duration = (5.0, 1.0) if quick else (60.0, 10.0)
    res = te.measure(duration, py_duration)
    t = TARGETS["engine_rtf"]
    load = "load {:.2f} to {:.2f}".format(res["load_before"][0], res["load_after"][0])
    rows: list[Row] = []
    for case in te.CASES:
        r = res[case]
        py = _fin(r["python"]["real_time_factor"])
        for kind in ("generated cold", "generated warm"):
            ours = _fin(r[kind]["real_time_factor"])
            hot = _fin(r[kind]["hot_real_time_factor"])
            rows.append(
                Row(
                    "engines",
                    f"team sim {case}, {kind} ({duration:g} s; python {py_duration:g} s)",
                    "x real time",
                    ours,
                    "python engine",
                    py,
                    ours / py if ours is not None and py else None,
                    target=f">= {t:.0f}x",
                    met=_at_least(ours, t),
                    note=f"again in the same process {hot:.0f}x; {load}" if hot else load,
                )
            )
    return res, rows


def section_pybullet(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``pybullet_e5.py``: E5's real-time factor (the loop ``da3c demo`` runs) against the
    validated path and the engine limits, interleaved in one run."""
    import pybullet_e5 as pb5  # benchmarks/pybullet_e5.py

    duration, rounds = (2.0, 1) if quick else (10.0, 3)
    res = pb5.run(duration, rounds)
    t = TARGETS["pybullet_rtf"]
    fast, val = res["fast"], res["validated"]
    limits = (
        ("world only", "engine"),
        ("world + couplings", "engine+coupling"),
        ("world + couplings + robots' joint reads and commands", "engine+coupling+io"),
    )
    load = f"median of {rounds}; load {res['load_average_start'][0]:.2f}"
    rows: list[Row] = []
    for clock, key in (("wall clock", "wall_rtf"), ("CPU time", "cpu_rtf")):
        ours = _fin(fast[key])
        # (metric, value, peer name, peer value, target, note): the loop against the validated
        # path, then each engine limit against the loop (ratio: the share of it reached)
        specs = [
            (
                f"E5 team (da3c demo loop), DIRECT, {duration:g} s, {clock}",
                ours,
                "the same run on the validated path",
                _fin(val[key]),
                f">= {t:.0f}x",
                load,
            ),
            (
                f"E5 team loop, controllers and motion laws compiled (engine auto), {clock}",
                ours,
                "the same loop robot by robot in Python (engine python)",
                _fin(res["python-engine"][key]),
                "-",
                "ratio: the speed-up of the compiled step",
            ),
        ] + [
            (
                f"E5 engine limit ({name}, no controller), {clock}",
                _fin(res[k][key]),
                "the E5 team loop",
                ours,
                "",
                "ratio: the share of this limit the loop reaches",
            )
            for name, k in limits
        ]
        for metric, value, peer_name, peer, target, note in specs:
            ratio = value / peer if value is not None and peer else None
            if target == "":  # a limit row: the loop's share of the limit
                ratio = peer / value if value and peer is not None else None
            rows.append(
                Row(
                    "pybullet",
                    metric,
                    "x real time",
                    value,
                    peer_name,
                    peer,
                    ratio,
                    target="" if target == "-" else target,
                    met=_at_least(value, t) if target not in ("", "-") else None,
                    note=note,
                )
            )
    return res, rows


def section_team(quick: bool) -> tuple[dict[str, Any], list[Row]]:
    """``capability_team.py``: team polytope / maximum, motion polytopes, deficiency backends."""
    import capability_team as ct  # benchmarks/capability_team.py

    res = ct.run(quick)
    rows = [
        Row(
            "team",
            r["metric"],
            "s",
            r.get("ours"),
            r.get("peer_name", ""),
            r.get("peer"),
            r.get("ratio"),
        )
        for r in res["rows"]
    ]
    return res, rows


#: name -> section function(quick) -> (raw result, rows); the order of the report
SECTIONS: dict[str, Callable[[bool], tuple[dict[str, Any], list[Row]]]] = {
    "capability": section_capability,
    "team": section_team,
    "manipulability": section_manipulability,
    "tracking": section_tracking,
    "control": section_control,
    "sim": section_sim,
    "engines": section_engines,
    "pybullet": section_pybullet,
}


# --------------------------------------------------------------------------- report


@dataclasses.dataclass(frozen=True)
class Report:
    """The whole report: machine, rows, raw section results, errors, timings."""

    machine: dict[str, Any]
    rows: tuple[Row, ...]
    raw: dict[str, Any]
    errors: dict[str, str]
    section_seconds: dict[str, float]
    quick: bool

    def to_dict(self) -> dict[str, Any]:
        return _jsonable(
            {
                "machine": self.machine,
                "quick": self.quick,
                "rows": [dataclasses.asdict(r) for r in self.rows],
                "errors": self.errors,
                "section_seconds": self.section_seconds,
                "sections": self.raw,
            }
        )

    @property
    def missed(self) -> list[Row]:
        return [r for r in self.rows if r.met is False]


def run_report(
    quick: bool = False,
    only: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Report:
    """Run the sections (all, or ``only``) and collect their rows.

    Raises:
        KeyError: an unknown section name (the CLI checks names first).
    """
    names = list(only) if only else list(SECTIONS)
    for n in names:
        if n not in SECTIONS:
            raise KeyError(n)
    machine = machine_info()
    rows: list[Row] = []
    raw: dict[str, Any] = {}
    errors: dict[str, str] = {}
    secs: dict[str, float] = {}
    for name in names:
        if progress:
            progress(name)
        t0 = time.perf_counter()
        try:
            with _quiet():
                raw[name], section_rows = SECTIONS[name](quick)
            rows.extend(section_rows)
        except Exception as exc:  # one failing section must not hide the others
            last = traceback.extract_tb(exc.__traceback__)[-1]
            errors[name] = f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"
            rows.append(Row(name, f"{name} section failed", "", None, note=errors[name]))
        secs[name] = time.perf_counter() - t0
    with contextlib.suppress(OSError):
        machine["load_average_end"] = list(os.getloadavg())
    return Report(machine, tuple(rows), raw, errors, secs, quick)


def _fmt(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    if unit == "s":
        if value < 1e-3:
            return f"{value * 1e6:.1f} us"
        if value < 1.0:
            return f"{value * 1e3:.2f} ms"
        return f"{value:.2f} s"
    if unit == "queries/s":
        return f"{value:.3g} q/s"
    if unit == "x real time":
        return f"{value:.1f}x RT"
    return f"{value:.3g}"


def _cells(r: Row) -> list[str]:
    met = {True: "yes", False: "NO", None: ""}[r.met]
    peer = f"{_fmt(r.peer, r.unit)} ({r.peer_name})" if r.peer_name else ""
    ratio = "" if r.ratio is None else f"{r.ratio:.1f}x"
    return [r.metric, _fmt(r.ours, r.unit), peer, ratio, r.target, met, r.note]


HEADER = ["metric", "ours", "peer (same run)", "ratio", "target", "met?", "note"]


def machine_line(m: dict[str, Any]) -> str:
    load = ", ".join(f"{x:.2f}" for x in m.get("load_average_start", []))
    end = ", ".join(f"{x:.2f}" for x in m.get("load_average_end", []))
    return (
        f"{m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable), load average "
        f"{load} at start, {end} at end; {m['platform']}; Python {m['python']}, numpy "
        f"{m['numpy']}, BLAS {m['blas']}"
    )


def format_text(rep: Report) -> str:
    lines = [f"machine: {machine_line(rep.machine)}"]
    lines.append(
        "ratio = how many times better ours is than the peer (times: peer / ours); "
        + ("quick run" if rep.quick else "full run")
        + "; wall-clock timings, noisy on a shared machine"
    )
    cells = [HEADER] + [_cells(r) for r in rep.rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(HEADER) - 1)]
    section = None
    for i, c in enumerate(cells):
        if i > 0 and rep.rows[i - 1].section != section:
            section = rep.rows[i - 1].section
            lines.append(f"-- {section}")
        lines.append(
            "  ".join(x.ljust(w) for x, w in zip(c[:-1], widths, strict=True)) + "  " + c[-1]
        )
    missed = rep.missed
    lines.append(
        f"targets: {sum(r.met is True for r in rep.rows)} met, {len(missed)} missed"
        + (": " + "; ".join(r.metric for r in missed) if missed else "")
    )
    if rep.errors:
        lines.append("failed sections: " + "; ".join(f"{k}: {v}" for k, v in rep.errors.items()))
    return "\n".join(lines)


def format_markdown(rep: Report) -> str:
    def esc(s: str) -> str:
        return s.replace("|", "\\|")

    out = [
        f"Machine: {machine_line(rep.machine)}.",
        "",
        f"{'Quick' if rep.quick else 'Full'} run; section times: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in rep.section_seconds.items())
        + ". Ratio = how many times better ours is than the peer measured in the same run.",
        "",
        "| section | " + " | ".join(HEADER) + " |",
        "|" + "---|" * (len(HEADER) + 1),
    ]
    for r in rep.rows:
        out.append("| " + " | ".join(esc(x) for x in [r.section, *_cells(r)]) + " |")
    missed = rep.missed
    out.append("")
    out.append(
        f"Targets: {sum(r.met is True for r in rep.rows)} met, {len(missed)} missed"
        + (" (" + "; ".join(r.metric for r in missed) + ")" if missed else "")
        + "."
    )
    if rep.errors:
        out.append("")
        out.append("Failed sections: " + "; ".join(f"{k}: {v}" for k, v in rep.errors.items()))
    return "\n".join(out) + "\n"


def _jsonable(x: Any) -> Any:
    """Plain JSON: NaN/inf become null, numpy scalars and arrays become Python values."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if hasattr(x, "tolist"):  # numpy scalar or array
        return _jsonable(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, int):
        return x
    return str(x)


MARK_BEGIN = "<!-- bench:begin (generated by `da3c bench --markdown docs/performance.md`) -->"
MARK_END = "<!-- bench:end -->"


def write_markdown(rep: Report, path: str | Path) -> Path:
    """Write the table into ``path``: between the bench markers if the file has them (the rest
    of the page is kept), else as the whole file."""
    p = Path(path)
    table = format_markdown(rep)
    if p.exists():
        text = p.read_text()
        if MARK_BEGIN in text and MARK_END in text:
            head, rest = text.split(MARK_BEGIN, 1)
            _, tail = rest.split(MARK_END, 1)
            p.write_text(f"{head}{MARK_BEGIN}\n{table}{MARK_END}{tail}")
            return p
    p.write_text(f"# Performance\n\n{MARK_BEGIN}\n{table}{MARK_END}\n")
    return p


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``python -m benchmarks`` and ``da3c bench``."""
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test / CI)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--markdown", metavar="FILE", default=None, help="also write the table as markdown here"
    )
    parser.add_argument(
        "--only",
        action="append",
        choices=sorted(SECTIONS),
        default=None,
        help="run only this section (repeatable)",
    )


def run_cli(args: argparse.Namespace) -> int:
    """Run the report as the parsed ``args`` ask; exit code 0 (targets missed are reported,
    not an error)."""

    def progress(name: str) -> None:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)

    rep = run_report(args.quick, args.only, progress)
    if args.markdown:
        write_markdown(rep, args.markdown)
        print(f"bench: markdown table written to {args.markdown}", file=sys.stderr)
    if args.json:
        print(json.dumps(rep.to_dict(), allow_nan=False))
    else:
        print(format_text(rep))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description=__doc__.split("\n")[0]
    )
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
