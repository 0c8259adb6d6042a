"""``da3c capability``, ``da3c compare-solvers`` and ``da3c polytope``.

- ``da3c capability PROBLEM [--backend B] [--solver S] [--two-sided] [--json]``: the directional
  maximum force of one problem (``eq:maximum_force``).
- ``da3c compare-solvers [PROBLEM ...] [--repeat N] [--backend B ...] [--strict] [--json]``:
  every registered backend and solver on every problem (default: all built-in problems), against
  the exact vertex-set answer.
- ``da3c polytope PROBLEM [--plot FILE.png] [--json]``: the force polytope (exact vertices), the
  WFME and the directional maximum; with ``--plot`` a figure like the paper's Fig. 3.

PROBLEM is a path to a TOML problem file or the name of a built-in problem
(:func:`da3c_opt.problems.builtin_problems`). With ``--json`` exactly one JSON object is printed
on stdout; anything else (progress, solver chatter, notes) goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator, Sequence
from typing import Any

_PROBLEM_HELP = "a problem TOML file or a built-in problem name (see 'da3c compare-solvers --list')"


def register(sub: Any) -> None:
    """Add the three subcommands to the ``da3c`` parser."""
    p = sub.add_parser(
        "capability",
        help="maximum force along a task direction (paper eq:maximum_force)",
        description="Maximum force a robot can exert along the problem's task direction, "
        "given its torque limits and dynamics bias (paper eq:maximum_force).",
    )
    p.add_argument("problem", metavar="PROBLEM", help=_PROBLEM_HELP)
    p.add_argument(
        "--backend", default="closed_form", help="capability backend (default closed_form)"
    )
    p.add_argument("--solver", default=None, help="solver within the backend (default: its own)")
    p.add_argument(
        "--two-sided", action="store_true", help="allow the force against the direction too"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_capability)

    c = sub.add_parser(
        "compare-solvers",
        help="every backend and solver on capability problems: time and error vs exact",
        description="Solve every problem with every registered backend and solver; report the "
        "median solve time and the error against the exact answer (ray-boundary intersection "
        "of the exact vertex set, checked against the closed form).",
    )
    c.add_argument(
        "problems", nargs="*", metavar="PROBLEM", help=_PROBLEM_HELP + " (default: all built-in)"
    )
    c.add_argument("--repeat", type=int, default=20, help="timed solves per entry (default 20)")
    c.add_argument(
        "--backend",
        action="append",
        default=None,
        dest="backends",
        help="only this backend (repeatable; default: every registered backend)",
    )
    c.add_argument("--list", action="store_true", help="list the built-in problems and exit")
    c.add_argument(
        "--strict", action="store_true", help="exit 1 if any entry failed or is outside tolerance"
    )
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument(
        "--deficiency",
        action="store_true",
        help="compare the control-deficiency backends instead (da3c_opt.control.deficiency)",
    )
    c.set_defaults(func=run_compare)

    g = sub.add_parser(
        "polytope",
        help="force polytope, WFME and directional maximum of a problem (optionally a figure)",
        description="Exact force polytope (with the dynamics bias), the bias-free WFME and the "
        "directional maximum of a problem; --plot draws them (6-D problems: the zero-moment "
        "force slice).",
    )
    g.add_argument("problem", metavar="PROBLEM", help=_PROBLEM_HELP)
    g.add_argument("--plot", metavar="FILE.png", default=None, help="write the figure here")
    g.add_argument("--dpi", type=int, default=150, help="figure resolution (default 150)")
    g.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    g.set_defaults(func=run_polytope)


# ---------------------------------------------------------------------------- helpers
@contextlib.contextmanager
def _quiet_stdout(enabled: bool) -> Iterator[None]:
    """Send everything written to stdout (Python and C level) to stderr while enabled."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved: int | None = None
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no real file descriptors (embedded interpreters)
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)


def _emit_json(obj: dict[str, Any]) -> None:
    print(json.dumps(_jsonable(obj), allow_nan=False))


def _jsonable(x: Any) -> Any:
    """Make numpy values JSON-serialisable (non-finite floats become null)."""
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _info(msg: str) -> None:
    print(msg, file=sys.stderr)


def _fmt_vec(v: Any, digits: int = 6) -> str:
    return "[" + ", ".join(f"{float(a):.{digits}g}" for a in v) + "]"


def _row_names(rows: Sequence[int]) -> list[str]:
    from da3c_opt.robots import ROW_NAMES

    return [ROW_NAMES[r] for r in rows]


# ---------------------------------------------------------------------------- capability
def run_capability(args: argparse.Namespace) -> int:
    """``da3c capability``: solve one problem with one backend/solver."""
    from da3c_opt.capability import max_force_along
    from da3c_opt.problems import load

    with _quiet_stdout(True):  # solver chatter (C-level printf) goes to stderr
        prob = load(args.problem)
        x = prob.build()
        two_sided = bool(x.two_sided or args.two_sided)
        res = max_force_along(
            x.J,
            x.tau_max,
            x.direction,
            x.bias,
            backend=args.backend,
            solver=args.solver,
            two_sided=two_sided,
            tau_min=x.tau_min,
        )
        rows = prob.task_rows()
        joints = prob.robot_model().joint_names
    out = {
        "problem": prob.name,
        "source": prob.source,
        "robot": prob.robot_label,
        "rows": list(rows),
        "direction": list(prob.direction),
        "two_sided": two_sided,
        "tau_max": x.tau_max,
        "bias": x.bias,
        "result": res.to_dict(),
    }
    if args.json:
        _emit_json(out)
        return 0
    lj = res.limiting_joint
    joint = f"{lj} ({joints[lj]})" if lj is not None and 0 <= lj < len(joints) else str(lj)
    unit = "N" if max(rows) < 3 else "N / N·m"
    lines = [
        f"problem        {prob.name}   ({prob.source})",
        f"robot          {prob.robot_label}, task rows {' '.join(_row_names(rows))}",
        f"direction      {_fmt_vec(prob.direction)}" + ("  (two-sided)" if two_sided else ""),
        f"backend        {res.backend}" + (f" / {res.solver}" if res.solver else ""),
        f"max force      {res.magnitude:.6g} {unit} along the direction",
        f"force          {_fmt_vec(res.force)} {unit}",
        f"limiting joint {joint}",
        f"status         {res.status}, solve time {res.solve_time * 1e6:.1f} µs",
    ]
    print("\n".join(lines))
    return 0


# ---------------------------------------------------------------------------- compare-solvers
def _fmt_err(v: float | None) -> str:
    return "-" if v is None else f"{v:.2e}"


def format_table(rows: Sequence[Any]) -> str:
    """Aligned text table of :class:`~da3c_opt.capability.compare.ComparisonRow` objects."""
    header = ["problem", "backend", "solver", "median µs", "abs err [N]", "rel err", "status"]
    body = []
    for r in rows:
        status = r.status
        if r.status == "optimal" and not r.ok:
            status = f"optimal, outside tolerance {r.tolerance:.0e}"
        body.append(
            [
                r.problem,
                r.backend,
                "-" if r.solver is None else str(r.solver),
                "-" if r.median_time is None else f"{r.median_time * 1e6:.1f}",
                _fmt_err(r.abs_error),
                _fmt_err(r.rel_error),
                status,
            ]
        )
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(header)
    ]
    right = {3, 4, 5}

    def line(cells: Sequence[str]) -> str:
        parts = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ]
        return "  ".join(parts).rstrip()

    out = [line(header), line(["-" * w for w in widths])]
    out.extend(line(b) for b in body)
    return "\n".join(out)


def run_compare(args: argparse.Namespace) -> int:
    """``da3c compare-solvers``: the comparison table (or JSON)."""
    from da3c_opt.capability.compare import compare_on, solver_pairs, vertex_reference
    from da3c_opt.capability.problem import directional_problem
    from da3c_opt.errors import InvalidInputError
    from da3c_opt.problems import builtin_problems, load

    if args.list:
        names = builtin_problems()
        if args.json:
            _emit_json({"problems": names})
        else:
            print("\n".join(names))
        return 0
    if getattr(args, "deficiency", False):
        from da3c_opt.cli.deficiency_cmd import run_compare_deficiency

        return run_compare_deficiency(args, _quiet_stdout, _emit_json, _info)
    if args.repeat < 1:
        raise InvalidInputError("--repeat", "an integer >= 1", args.repeat)
    specs = args.problems or builtin_problems()
    rows = []
    refs = {}
    with _quiet_stdout(True):  # solver chatter (C-level printf) goes to stderr
        problems = [load(s) for s in specs]  # fail early on a bad file, before any solving
        pairs = solver_pairs(args.backends)
        _info(
            f"da3c compare-solvers: {len(problems)} problem(s) x {len(pairs)} backend/solver "
            f"pair(s), {args.repeat} timed solve(s) each"
        )
        for prob in problems:
            x = prob.build()
            p = directional_problem(x.J, x.tau_max, x.direction, x.bias, x.tau_min)
            ref = vertex_reference(p, x.two_sided)
            refs[prob.name] = ref
            _info(
                f"  {prob.name}: exact |F| = {ref.magnitude:.6g} "
                f"({ref.n_vertices} vertices; closed form agrees to {ref.discrepancy:.1e})"
            )
            rows.extend(compare_on(prob.name, p, x.two_sided, pairs, args.repeat, ref))
    failed = [r for r in rows if not r.ok]
    if args.json:
        _emit_json(
            {
                "repeat": args.repeat,
                "references": {
                    name: {
                        "alpha": ref.alpha,
                        "force": ref.force,
                        "closed_form_alpha": ref.closed_form_alpha,
                        "n_vertices": ref.n_vertices,
                        "discrepancy": ref.discrepancy,
                    }
                    for name, ref in refs.items()
                },
                "rows": [r.to_dict() for r in rows],
                "n_failed": len(failed),
            }
        )
    else:
        print(format_table(rows))
        print(
            f"\n{len(rows) - len(failed)} of {len(rows)} entries solved within their backend's "
            "tolerance of the exact answer (vertex-set ray intersection)."
        )
    return 1 if (args.strict and failed) else 0


# ---------------------------------------------------------------------------- polytope
def run_polytope(args: argparse.Namespace) -> int:
    """``da3c polytope``: polytope, WFME and directional maximum; optional figure."""
    import numpy as np

    from da3c_opt.capability import max_force_along
    from da3c_opt.errors import UnboundedError
    from da3c_opt.geometry import force_polytope, wfme
    from da3c_opt.problems import load

    with _quiet_stdout(True):  # solver chatter (C-level printf) goes to stderr
        prob = load(args.problem)
        x = prob.build()
        rows = prob.task_rows()
        poly = force_polytope(x.J, x.tau_max, x.bias, x.tau_min)
        V = poly.vertices
        try:
            ell = wfme(x.J, x.tau_max)
            ell_out: dict[str, Any] | None = {
                "matrix": ell.matrix,
                "axes": ell.axes,
                "directions": ell.directions,
            }
        except UnboundedError:
            ell_out = None
        res = max_force_along(
            x.J, x.tau_max, x.direction, x.bias, two_sided=x.two_sided, tau_min=x.tau_min
        )
        plot_info = None
        if args.plot is not None:
            from da3c_opt.plots.polytope import plot_problem

            plot_info = plot_problem(prob, args.plot, dpi=args.dpi)
            if plot_info.sliced:
                _info(
                    f"da3c polytope: {len(rows)}-D problem drawn as its slice at zero of rows "
                    f"{_row_names(rows[3:])} (the pure-force part of the wrench polytope)"
                )
            _info(f"da3c polytope: wrote {args.plot}")
    out: dict[str, Any] = {
        "problem": prob.name,
        "robot": prob.robot_label,
        "rows": list(rows),
        "dim": poly.dim,
        "n_vertices": int(V.shape[0]),
        "vertices": V,
        "A": poly.A,
        "b": poly.b,
        "bias": x.bias,
        "wfme": ell_out,
        "max_force": res.to_dict(),
        "plot": None
        if plot_info is None
        else {
            "path": str(plot_info.path),
            "dim": plot_info.dim,
            "sliced": plot_info.sliced,
            "max_force": plot_info.max_force,
            "magnitude": plot_info.magnitude,
        },
    }
    if args.json:
        _emit_json(out)
        return 0
    lo = V.min(axis=0)
    hi = V.max(axis=0)
    lines = [
        f"problem      {prob.name}   ({prob.robot_label}, rows {' '.join(_row_names(rows))})",
        f"polytope     {V.shape[0]} exact vertices, {poly.A.shape[0]} half-spaces",
        f"  extent     min {_fmt_vec(lo, 5)}  max {_fmt_vec(hi, 5)} (vertex bounding box)",
        f"bias         {_fmt_vec(x.bias, 5)} N·m",
        "WFME axes    "
        + ("unbounded" if ell_out is None else _fmt_vec(np.asarray(ell_out["axes"]), 5)),
        f"max force    {res.magnitude:.6g} along {_fmt_vec(prob.direction)}: "
        f"{_fmt_vec(res.force, 5)} (limiting joint {res.limiting_joint})",
    ]
    if plot_info is not None:
        lines.append(
            f"figure       {plot_info.path}" + ("  (force slice)" if plot_info.sliced else "")
        )
    print("\n".join(lines))
    return 0
