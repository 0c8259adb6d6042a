"""Geometry: force polytopes, ellipsoids and SPD-manifold maps."""

from da3c_opt.geometry.ellipsoids import Ellipsoid, wfme, wfme_matrix
from da3c_opt.geometry.motion_polytopes import (
    acceleration_ellipsoid,
    acceleration_polytope,
    velocity_ellipsoid,
    velocity_polytope,
)
from da3c_opt.geometry.polytope_ops import (
    Polytope,
    chebyshev_ball,
    hull,
    intersection,
    minimal_hrep,
    minkowski_sum,
)
from da3c_opt.geometry.polytopes import ForcePolytope, force_polytope
from da3c_opt.geometry.spd import distance, exp_map, log_map, mandel, unmandel
from da3c_opt.geometry.task_ellipsoid import (
    NominalTaskEllipsoid,
    nominal_task_ellipsoid,
    nominal_task_ellipsoid_full,
)

__all__ = [
    "acceleration_ellipsoid",
    "acceleration_polytope",
    "velocity_ellipsoid",
    "velocity_polytope",
    "Ellipsoid",
    "ForcePolytope",
    "NominalTaskEllipsoid",
    "Polytope",
    "chebyshev_ball",
    "distance",
    "exp_map",
    "force_polytope",
    "hull",
    "intersection",
    "log_map",
    "mandel",
    "minimal_hrep",
    "minkowski_sum",
    "nominal_task_ellipsoid",
    "nominal_task_ellipsoid_full",
    "unmandel",
    "wfme",
    "wfme_matrix",
]
