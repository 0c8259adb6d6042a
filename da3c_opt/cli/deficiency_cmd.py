"""``da3c compare-solvers --deficiency``: every deficiency backend on the built-in problems.

See :mod:`da3c_opt.control.deficiency_compare` for the cases; with ``--json`` one JSON object on
stdout, otherwise an aligned table.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from da3c_opt.errors import InvalidInputError


def run_compare_deficiency(
    args: argparse.Namespace,
    quiet: Callable[[bool], Any],
    emit_json: Callable[[dict[str, Any]], None],
    info: Callable[[str], None],
) -> int:
    """Solve the deficiency cases of every problem with every backend; exit 1 with ``--strict``
    when an entry failed or is outside its tolerance. ``quiet``, ``emit_json`` and ``info`` are
    the output helpers of the calling command (stdout to stderr, one JSON object, a note)."""
    from da3c_opt.control.deficiency_compare import compare_case, deficiency_cases
    from da3c_opt.problems import builtin_problems, load

    if args.repeat < 1:
        raise InvalidInputError("--repeat", "an integer >= 1", args.repeat)
    rows = []
    with quiet(True):
        problems = [load(s) for s in (args.problems or builtin_problems())]
        for prob in problems:
            x = prob.build()
            P, delta, commands = deficiency_cases(x.J, x.tau_max, x.bias, x.direction)
            info(f"  {prob.name}: m = {P.dim}, {P.A.shape[0]} polytope rows")
            rows.extend(compare_case(prob.name, P, delta, commands, args.repeat))
    failed = [r for r in rows if not r.ok]
    if args.json:
        emit_json(
            {"repeat": args.repeat, "rows": [r.to_dict() for r in rows], "n_failed": len(failed)}
        )
    else:
        head = ["problem", "m", "backend", "solver", "median µs", "rel err", "status"]
        body = [
            [
                r.problem,
                str(r.m),
                r.backend,
                r.solver or "-",
                "-" if r.median_time is None else f"{r.median_time * 1e6:.1f}",
                "-" if r.rel_error is None else f"{r.rel_error:.1e}",
                r.status if r.ok or r.status != "optimal" else "optimal, outside tolerance",
            ]
            for r in rows
        ]
        w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
        for line in [head, ["-" * k for k in w], *body]:
            print("  ".join(c.ljust(k) for c, k in zip(line, w, strict=True)).rstrip())
        print(
            f"\n{len(rows) - len(failed)} of {len(rows)} entries agree with the exact "
            "projection within their tolerance."
        )
    return 1 if (args.strict and failed) else 0
