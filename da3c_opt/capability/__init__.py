"""Force capability: directional maximum force (``eq:maximum_force``) and the per-axis box.

Backends register themselves in :mod:`da3c_opt.capability.registry`; optional ones (cvxpy,
casadi) are declared lazily: listed when their package is installed, imported on first use.
"""

from da3c_opt.capability import closed_form_backend as _closed_form_backend  # noqa: F401
from da3c_opt.capability.api import agreement, capability_from_robot, max_force_along
from da3c_opt.capability.box import BoxResult, max_box
from da3c_opt.capability.closed_form import max_force_along_batch, max_force_closed_form
from da3c_opt.capability.registry import (
    available_backends,
    available_solvers,
    get_backend,
    register_lazy_backend,
)
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.capability.team import (
    TeamCapabilityResult,
    TeamPolytope,
    team_max_box,
    team_max_wrench_along,
    team_wrench_polytope,
)

# optional backends, imported on first use (see registry.register_lazy_backend)
register_lazy_backend("cvxpy", "da3c_opt.capability.cvxpy_backend", "cvxpy")
register_lazy_backend("casadi", "da3c_opt.capability.casadi_backend", "casadi")

__all__ = [
    "BoxResult",
    "CapabilityResult",
    "TeamCapabilityResult",
    "TeamPolytope",
    "agreement",
    "available_backends",
    "available_solvers",
    "capability_from_robot",
    "get_backend",
    "max_box",
    "max_force_along",
    "max_force_along_batch",
    "max_force_closed_form",
    "team_max_box",
    "team_max_wrench_along",
    "team_wrench_polytope",
]
