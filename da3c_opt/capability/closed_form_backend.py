"""Registers the closed-form ratio test as the ``closed_form`` backend."""

from __future__ import annotations

from da3c_opt.capability.closed_form import closed_form_result
from da3c_opt.capability.problem import DirectionalProblem
from da3c_opt.capability.registry import Backend, register_backend
from da3c_opt.capability.result import CapabilityResult


def _solve(p: DirectionalProblem, solver: str | None, two_sided: bool) -> CapabilityResult:
    return closed_form_result(p, two_sided)


register_backend(
    Backend(
        name="closed_form",
        solvers=lambda: [None],
        default_solver=None,
        solve=_solve,
        tolerance=lambda solver: 1e-12,
    )
)
