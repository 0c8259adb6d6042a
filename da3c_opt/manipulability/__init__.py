"""Null-space force-manipulability tracking (paper Sec. III)."""

from da3c_opt.manipulability.jacobian import (
    ForceManipulability,
    force_manipulability,
    force_manipulability_jacobian,
)
from da3c_opt.manipulability.qp import (
    TrackingQPResult,
    build_tracking_qp,
    nullspace_tracking_qp,
    solve_tracking_qp,
)
from da3c_opt.manipulability.tracking import (
    TrackingStep,
    nullspace_tracking_velocity,
    scale_target,
)

__all__ = [
    "ForceManipulability",
    "TrackingQPResult",
    "TrackingStep",
    "build_tracking_qp",
    "force_manipulability",
    "force_manipulability_jacobian",
    "nullspace_tracking_qp",
    "nullspace_tracking_velocity",
    "scale_target",
    "solve_tracking_qp",
]
