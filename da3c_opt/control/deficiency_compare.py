"""Every deficiency backend on the built-in capability problems: time and error vs the exact one.

For each problem the robot's force polytope P (with its bias) gives three commands along the
problem's direction d with α* the exact boundary distance (``eq:maximum_force``): 0.5 α* d
(inside), α* d (on the boundary) and 1.5 α* d (outside); δ = 5 % of the largest centred box's
half-widths (``max_box``), µ = 1. Each (backend, solver) solves each command ``repeat`` times;
the row reports the median time and the worst error of the applied force against ``exact``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from da3c_opt.control.deficiency_problem import (
    available_deficiency_solvers,
    deficiency,
    tolerance,
)
from da3c_opt.errors import Da3cError

#: command scales relative to the boundary distance: inside, on, outside
COMMAND_SCALES = (0.5, 1.0, 1.5)
MU = 1.0
DELTA_FRACTION = 0.05


@dataclass(frozen=True)
class DeficiencyRow:
    """One (problem, backend, solver) entry: median solve time [s], worst relative error of the
    applied force against the exact one over the three commands, status."""

    problem: str
    m: int
    backend: str
    solver: str | None
    median_time: float | None
    rel_error: float | None
    status: str
    ok: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def deficiency_cases(J: Any, tau_max: Any, bias: Any, direction: Any) -> tuple[Any, Any, list[Any]]:
    """(polytope, δ, commands) of one problem (module doc)."""
    from da3c_opt.capability import max_box, max_force_along
    from da3c_opt.geometry import force_polytope

    P = force_polytope(J, tau_max, bias)
    alpha = max_force_along(J, tau_max, direction, bias)
    delta = DELTA_FRACTION * max_box(J, tau_max, bias).half_widths
    return P, delta, [s * np.asarray(alpha.force) for s in COMMAND_SCALES]


def compare_case(
    name: str,
    P: Any,
    delta: Any,
    commands: Sequence[Any],
    repeat: int,
    pairs: Sequence[tuple[str, str | None]] | None = None,
) -> list[DeficiencyRow]:
    """Rows of every (backend, solver) pair on one problem's commands."""
    pairs = list(pairs) if pairs is not None else available_deficiency_solvers()
    refs = [deficiency(F, P, delta, MU).F_applied for F in commands]
    scale = 1.0 + max(float(np.abs(F).max()) for F in commands) + float(np.abs(P.b).max())
    rows = []
    for backend, solver in pairs:
        times: list[float] = []
        err = 0.0
        try:
            deficiency(commands[-1], P, delta, MU, backend=backend, solver=solver)  # build/compile
            for F, ref in zip(commands, refs, strict=True):
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    r = deficiency(F, P, delta, MU, backend=backend, solver=solver)
                    times.append(time.perf_counter() - t0)
                err = max(err, float(np.abs(r.F_applied - ref).max()) / scale)
        except Da3cError as exc:
            rows.append(
                DeficiencyRow(
                    name, P.dim, backend, solver, None, None, f"{type(exc).__name__}: {exc}", False
                )
            )
            continue
        ok = err <= tolerance(solver) or backend == "exact"
        rows.append(
            DeficiencyRow(
                name, P.dim, backend, solver, statistics.median(times), err, "optimal", ok
            )
        )
    return rows


__all__ = ["COMMAND_SCALES", "DeficiencyRow", "compare_case", "deficiency_cases"]
