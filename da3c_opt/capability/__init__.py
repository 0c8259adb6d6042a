"""Force capability: directional maximum force (``eq:maximum_force``) and the per-axis box.

Backends register themselves in :mod:`da3c_opt.capability.registry`; optional ones are imported
in try blocks so that a missing package only removes that backend.
"""

from da3c_opt.capability import closed_form_backend as _closed_form_backend  # noqa: F401
from da3c_opt.capability.api import agreement, capability_from_robot, max_force_along
from da3c_opt.capability.box import BoxResult, max_box
from da3c_opt.capability.closed_form import max_force_along_batch, max_force_closed_form
from da3c_opt.capability.registry import available_backends, available_solvers, get_backend
from da3c_opt.capability.result import CapabilityResult

try:  # optional backend: CVXPY
    from da3c_opt.capability import cvxpy_backend as _cvxpy_backend  # noqa: F401
except ImportError:  # pragma: no cover - depends on the environment
    pass
try:  # optional backend: CasADi (interpreted and generated C)
    from da3c_opt.capability import casadi_backend as _casadi_backend  # noqa: F401
except ImportError:  # pragma: no cover - depends on the environment
    pass

__all__ = [
    "BoxResult",
    "CapabilityResult",
    "agreement",
    "available_backends",
    "available_solvers",
    "capability_from_robot",
    "get_backend",
    "max_box",
    "max_force_along",
    "max_force_along_batch",
    "max_force_closed_form",
]
