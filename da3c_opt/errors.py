"""Exception tree of da3c_opt.

Every error raised at a public boundary is a :class:`Da3cError` subclass. Each carries the
offending data as attributes so that callers can react programmatically, and its message names
the argument and what was expected.
"""

from __future__ import annotations

from typing import Any


class Da3cError(Exception):
    """Base class of every error raised by da3c_opt."""


class InvalidInputError(Da3cError, ValueError):
    """An argument has the wrong shape, type, value or is not finite.

    Attributes:
        argument: name of the offending argument (or field of a file).
        value: the offending value (may be ``None`` when too large to keep).
        expected: what was expected, in words.
    """

    def __init__(self, argument: str, expected: str, value: Any = None) -> None:
        self.argument = argument
        self.expected = expected
        self.value = value
        super().__init__(f"{argument}: expected {expected}")


class InfeasibleError(Da3cError):
    """A problem has no feasible point, e.g. the bias torque already exceeds the limits.

    Attributes:
        argument: the argument that makes the problem infeasible.
        detail: extra data (e.g. the violating joints).
    """

    def __init__(self, argument: str, message: str, detail: Any = None) -> None:
        self.argument = argument
        self.detail = detail
        super().__init__(f"{argument}: {message}")


class UnboundedError(Da3cError):
    """A problem is unbounded, e.g. a rank-deficient Jacobian lets a force grow without limit.

    Attributes:
        argument: the argument responsible.
        direction: the direction of unboundedness when known.
    """

    def __init__(self, argument: str, message: str, direction: Any = None) -> None:
        self.argument = argument
        self.direction = direction
        super().__init__(f"{argument}: {message}")


class SolverError(Da3cError):
    """A numerical solver is unknown, missing or failed.

    Attributes:
        backend: the backend name (``"cvxpy"``, ``"casadi"`` ...).
        solver: the solver name.
        status: the solver's own status string when available.
    """

    def __init__(
        self,
        message: str,
        backend: str | None = None,
        solver: str | None = None,
        status: Any = None,
    ) -> None:
        self.backend = backend
        self.solver = solver
        self.status = status
        super().__init__(message)


class CodegenError(Da3cError):
    """Generating, compiling or loading C code failed.

    Attributes:
        source: path of the generated source, when one exists.
        output: the compiler's output.
    """

    def __init__(self, message: str, source: Any = None, output: str = "") -> None:
        self.source = source
        self.output = output
        super().__init__(message)


class OutputError(Da3cError):
    """An output file or directory cannot be written safely or at all (a symbolic link, a file
    where a directory is expected, permission denied, disk full, read-only file system).

    Attributes:
        path: the path concerned.
        reason: what went wrong, in words.
    """

    def __init__(self, path: Any, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class DivergenceError(Da3cError):
    """A simulation or controller produced a physically absurd value (it diverged).

    Attributes:
        robot: the robot (or object) concerned.
        quantity: what diverged (``"nominal force"``, ``"object speed"`` ...).
        t: simulated time [s].
    """

    def __init__(self, robot: str, quantity: str, t: float, detail: str) -> None:
        self.robot = robot
        self.quantity = quantity
        self.t = t
        super().__init__(f"{robot}: {quantity} at t = {t:.6g} s: {detail}")


class UnknownNameError(InvalidInputError):
    """A name (robot, backend, solver, scenario ...) is not known.

    Attributes:
        argument: which kind of name.
        value: the unknown name.
        known: the names that are known.
    """

    def __init__(self, argument: str, value: str, known: list[str] | tuple[str, ...]) -> None:
        self.known = list(known)
        super().__init__(argument, f"one of {sorted(self.known)}, got {value!r}", value)


class ScenarioError(InvalidInputError):
    """A problem or scenario file is malformed (unknown keys, missing values, bad types)."""


__all__ = [
    "CodegenError",
    "Da3cError",
    "DivergenceError",
    "InfeasibleError",
    "InvalidInputError",
    "OutputError",
    "ScenarioError",
    "SolverError",
    "UnboundedError",
    "UnknownNameError",
]
