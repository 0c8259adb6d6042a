"""Public entry points of the directional capability (``eq:maximum_force``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import as_flag
from da3c_opt.capability.problem import directional_problem
from da3c_opt.capability.registry import get_backend
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.errors import UnknownNameError
from da3c_opt.robots.model import RobotModel


def max_force_along(
    J: Any,
    tau_max: Any,
    direction: Any,
    bias: Any = None,
    tau_min: Any = None,
    *,
    backend: str = "closed_form",
    solver: str | None = None,
    two_sided: bool = False,
) -> CapabilityResult:
    """Maximum force a robot can exert along ``direction`` (paper ``eq:maximum_force``).

    Solves max α s.t. tau_min <= Jᵀ (α d) + bias <= tau_max, α >= 0 (same-sense reading of the
    paper's F_t× F = 0; ``two_sided=True`` also allows α < 0 and returns the larger magnitude).

    Args:
        J: (m, n) task Jacobian, 1 <= m <= 6.
        tau_max: (n,) torque limits [N·m] (an (n, 1) column is accepted).
        direction: (m,) task direction (any non-zero length; normalised).
        bias: (n,) dynamics bias H q̈ + C q̇ + G [N·m] (default 0).
        tau_min: (n,) lower torque limits (default −tau_max).
        backend: ``"closed_form"`` (default, exact), ``"cvxpy"``, ``"casadi"``; see
            :func:`available_backends`.
        solver: solver within the backend (see :func:`available_solvers`).
        two_sided: allow the force in either sense of ``direction`` (a boolean).

    Returns:
        :class:`CapabilityResult` with force (m,) [N] and magnitude [N].

    Raises:
        InvalidInputError, InfeasibleError, UnboundedError, UnknownNameError, SolverError.
    """
    be = get_backend(backend)
    if solver is not None and solver not in be.solvers():
        raise UnknownNameError("solver", solver, [s for s in be.solvers() if s is not None])
    two = two_sided if type(two_sided) is bool else as_flag(two_sided, "two_sided")
    p = directional_problem(J, tau_max, direction, bias, tau_min)
    return be.solve(p, solver if solver is not None else be.default_solver, two)


def capability_from_robot(
    robot: RobotModel,
    q: Any,
    dq: Any,
    ddq: Any,
    direction: Any,
    rows: Any = None,
    *,
    backend: str = "closed_form",
    solver: str | None = None,
    two_sided: bool = False,
) -> CapabilityResult:
    """Directional capability of ``robot`` in configuration q [rad] moving with q̇, q̈.

    The bias is ``robot.bias_torque(q, dq, ddq)`` = H q̈ + C q̇ + G and J is the robot's task
    Jacobian (rows ``rows``, default ``robot.task_rows``).
    """
    two = as_flag(two_sided, "two_sided")
    if not isinstance(robot, RobotModel):
        raise UnknownNameError("robot", type(robot).__name__, ["RobotModel"])
    J = robot.task_jacobian(q, rows)
    bias = robot.bias_torque(q, dq, ddq)
    return max_force_along(
        J, robot.tau_max, direction, bias, backend=backend, solver=solver, two_sided=two
    )


def agreement(result: CapabilityResult, reference: CapabilityResult) -> tuple[float, float]:
    """(absolute error [N], relative error) of ``result.force`` against ``reference.force``."""
    err = float(np.linalg.norm(np.asarray(result.force) - np.asarray(reference.force)))
    return err, err / max(reference.magnitude, 1e-300)
