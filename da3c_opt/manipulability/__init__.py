"""Null-space force-manipulability tracking (paper Sec. III)."""

from da3c_opt.manipulability.jacobian import (
    ForceManipulability,
    force_manipulability,
    force_manipulability_jacobian,
)

__all__ = ["ForceManipulability", "force_manipulability", "force_manipulability_jacobian"]
