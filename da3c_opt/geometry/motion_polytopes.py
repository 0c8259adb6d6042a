"""Velocity and acceleration polytopes and ellipsoids (the pycapacity set, exact).

Velocity polytope: the task velocities ẋ = J q̇ reachable with dq_min <= q̇ <= dq_max,

    V = J · [dq_min, dq_max]        (m,) [m/s, rad/s];

acceleration polytope: the task accelerations ẍ = J M⁻¹ (τ − b) reachable with
tau_min <= τ <= tau_max at rest-velocity terms b = C q̇ + G (the J̇ q̇ term is left out, as
pycapacity does):

    A = J M⁻¹ · [tau_min − b, tau_max − b]        (m,) [m/s², rad/s²].

Both are linear images of a box (zonotopes): their vertices are among the images of the box's 2ⁿ
corners, reduced by :func:`~da3c_opt.geometry.polytope_ops.hull` (exact vertices and irredundant
facets). Ellipsoids: {ẋ : ẋᵀ (J W² Jᵀ)⁻¹ ẋ <= 1}, W = diag(dq_max), and
{ẍ : ẍᵀ (J M⁻¹ W_τ² M⁻ᵀ Jᵀ)⁻¹ ẍ <= 1}, W_τ = diag(tau_max).
"""

from __future__ import annotations

from itertools import product
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_vector, as_spd, as_vector
from da3c_opt.errors import InvalidInputError, UnboundedError
from da3c_opt.geometry.ellipsoids import Ellipsoid, ellipsoid_from_matrix
from da3c_opt.geometry.polytope_ops import Polytope, hull
from da3c_opt.geometry.polytopes import check_jacobian

#: largest joint count whose 2ⁿ box corners are enumerated
MAX_JOINTS = 16


def _bounds(n: int, hi: Any, lo: Any, name: str) -> tuple[FloatArray, FloatArray]:
    h = as_positive_vector(hi, f"{name}_max", n)
    lo_v = -h if lo is None else as_vector(lo, f"{name}_min", n)
    if np.any(lo_v >= h):
        raise InvalidInputError(f"{name}_min", f"{name}_min < {name}_max on every joint", lo)
    return lo_v, h


def box_image(T: FloatArray, lo: FloatArray, hi: FloatArray) -> Polytope:
    """{T u : lo <= u <= hi} for T (m, n): the hull of the images of the 2ⁿ corners."""
    m, n = T.shape
    if n > MAX_JOINTS:
        raise InvalidInputError("J", f"at most {MAX_JOINTS} joints (2^n box corners), got {n}")
    if np.linalg.matrix_rank(T) < m:
        raise UnboundedError("J", f"rank < {m}: the polytope is lower-dimensional (degenerate)")
    pattern = np.array(list(product((0.0, 1.0), repeat=n)))  # (2^n, n)
    corners = lo + pattern * (hi - lo)
    return hull(corners @ T.T)


def velocity_polytope(J: Any, dq_max: Any, dq_min: Any = None) -> Polytope:
    """Task velocities J q̇ with dq_min <= q̇ <= dq_max (default dq_min = −dq_max).

    Args:
        J: (m, n) task Jacobian; dq_max, dq_min: (n,) joint velocity limits [rad/s] / [m/s].

    Returns:
        :class:`Polytope` with ``vertices`` (k, m), ``A``, ``b``, ``volume``.
    """
    Jm = check_jacobian(J)
    lo, hi = _bounds(Jm.shape[1], dq_max, dq_min, "dq")
    return box_image(Jm, lo, hi)


def _jminv(J: Any, M: Any) -> FloatArray:
    Jm = check_jacobian(J)
    Mm = as_spd(M, "M", Jm.shape[1])
    return np.asarray(np.linalg.solve(Mm, Jm.T).T, dtype=float)  # J M⁻¹ (M symmetric)


def acceleration_polytope(
    J: Any, M: Any, tau_max: Any, bias: Any = None, tau_min: Any = None
) -> Polytope:
    """Task accelerations J M⁻¹ (τ − bias) with tau_min <= τ <= tau_max.

    Args:
        J: (m, n); M: (n, n) joint-space inertia [kg·m²]; tau_max, tau_min: (n,) [N·m];
        bias: (n,) C q̇ + G [N·m] (default 0).
    """
    T = _jminv(J, M)
    n = T.shape[1]
    lo, hi = _bounds(n, tau_max, tau_min, "tau")
    b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
    return box_image(T, lo - b, hi - b)


def velocity_ellipsoid(J: Any, dq_max: Any) -> Ellipsoid:
    """{J q̇ : ‖q̇ / dq_max‖ <= 1}: matrix J diag(dq_max)² Jᵀ [(m/s)²]."""
    Jm = check_jacobian(J)
    w = as_positive_vector(dq_max, "dq_max", Jm.shape[1])
    return ellipsoid_from_matrix((Jm * w**2) @ Jm.T)


def acceleration_ellipsoid(J: Any, M: Any, tau_max: Any) -> Ellipsoid:
    """{J M⁻¹ τ : ‖τ / tau_max‖ <= 1}: matrix J M⁻¹ diag(tau_max)² M⁻ᵀ Jᵀ."""
    T = _jminv(J, M)
    w = as_positive_vector(tau_max, "tau_max", T.shape[1])
    return ellipsoid_from_matrix((T * w**2) @ T.T)


__all__ = [
    "acceleration_ellipsoid",
    "acceleration_polytope",
    "box_image",
    "velocity_ellipsoid",
    "velocity_polytope",
]
