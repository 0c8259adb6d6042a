"""Backend registry for the directional capability (the qpsolvers pattern).

Each backend module registers a :class:`Backend` at import; optional backends are imported in a
try block by :mod:`da3c_opt.capability`, so a missing package only removes its backend from
:func:`available_backends`.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass

from da3c_opt.capability.problem import DirectionalProblem
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.errors import UnknownNameError

#: solve(problem, solver, two_sided) -> CapabilityResult
SolveFn = Callable[[DirectionalProblem, "str | None", bool], CapabilityResult]


@dataclass(frozen=True)
class Backend:
    """A capability backend.

    Attributes:
        name: registry key (``"closed_form"``, ``"cvxpy"``, ``"casadi"`` ...).
        solvers: returns the solver names installed for this backend (``[None]`` if it has none).
        default_solver: solver used when none is given.
        solve: solves a validated :class:`DirectionalProblem`.
        tolerance: documented relative agreement with the closed form, per solver
            (``solver -> rtol``); used by tests and ``compare-solvers``.
    """

    name: str
    solvers: Callable[[], list[str | None]]
    default_solver: str | None
    solve: SolveFn
    tolerance: Callable[[str | None], float]


_BACKENDS: dict[str, Backend] = {}
#: optional backends imported on first use: name -> (module, required package)
_LAZY: dict[str, tuple[str, str]] = {}


def register_backend(backend: Backend) -> None:
    """Add (or replace) a backend."""
    _BACKENDS[backend.name] = backend


def register_lazy_backend(name: str, module: str, requires: str) -> None:
    """Declare an optional backend whose ``module`` registers it on import.

    It is listed by :func:`available_backends` when package ``requires`` is installed and imported
    only when first used, so ``import da3c_opt`` stays fast (cvxpy and casadi take ~1 s to import).
    """
    if importlib.util.find_spec(requires) is not None:
        _LAZY[name] = (module, requires)


def _load_lazy(name: str) -> None:
    module, _ = _LAZY.pop(name)
    try:
        importlib.import_module(module)
    except ImportError:  # pragma: no cover - a broken install of the optional package
        return


def available_backends() -> list[str]:
    """Names of the backends whose packages are installed."""
    return list(_BACKENDS) + [n for n in _LAZY if n not in _BACKENDS]


def get_backend(name: str) -> Backend:
    """The backend ``name``; raises :class:`UnknownNameError` listing the available ones."""
    if name not in _BACKENDS and name in _LAZY:
        _load_lazy(name)
    if name not in _BACKENDS:
        raise UnknownNameError("backend", str(name), available_backends())
    return _BACKENDS[name]


def available_solvers(backend: str) -> list[str | None]:
    """Installed solvers of ``backend``."""
    return get_backend(backend).solvers()
