"""Registers the closed-form ratio test as the ``closed_form`` backend."""

from __future__ import annotations

import time

from da3c_opt.capability.closed_form import solve_closed_form
from da3c_opt.capability.problem import DirectionalProblem
from da3c_opt.capability.registry import Backend, register_backend
from da3c_opt.capability.result import CapabilityResult


def _solve(p: DirectionalProblem, solver: str | None, two_sided: bool) -> CapabilityResult:
    t0 = time.perf_counter()
    alpha, j = solve_closed_form(p, two_sided)
    dt = time.perf_counter() - t0
    return CapabilityResult(alpha * p.d, abs(alpha), j, "optimal", "closed_form", None, dt)


register_backend(
    Backend(
        name="closed_form",
        solvers=lambda: [None],
        default_solver=None,
        solve=_solve,
        tolerance=lambda solver: 1e-12,
    )
)
