"""Geometry: force polytopes, ellipsoids and SPD-manifold maps."""

from da3c_opt.geometry.ellipsoids import Ellipsoid, wfme, wfme_matrix
from da3c_opt.geometry.polytopes import ForcePolytope, force_polytope

__all__ = ["Ellipsoid", "ForcePolytope", "force_polytope", "wfme", "wfme_matrix"]
