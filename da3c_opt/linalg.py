"""Small dense linear algebra shared by the package: the damped pseudo-inverse.

One implementation of J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (the damped least-squares inverse of the
velocity laws, ``eqn:null_space_geometry_tracking``) for the tracking law, the admittance
controller, the E1/E5 motion laws and :mod:`da3c_opt.robots.ik`.
"""

from __future__ import annotations

import numpy as np

from da3c_opt._validate import FloatArray


def _inv3(A: FloatArray, shift: float = 0.0) -> FloatArray:
    """Inverse of the 3×3 matrix A + shift·I by the adjugate (cofactors from cross products of
    the rows), in plain floats; several times faster than ``np.linalg.inv`` on one small
    matrix."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = A.tolist()
    if shift:
        a0 += shift
        b1 += shift
        c2 += shift
    bc = (b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0)
    ca = (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0)
    ab = (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
    det = a0 * bc[0] + a1 * bc[1] + a2 * bc[2]
    # the transpose of the cofactor rows, each entry divided by det (one flat list: NumPy
    # need not discover a nested shape)
    return np.array(
        [
            bc[0] / det,
            ca[0] / det,
            ab[0] / det,
            bc[1] / det,
            ca[1] / det,
            ab[1] / det,
            bc[2] / det,
            ca[2] / det,
            ab[2] / det,
        ]
    ).reshape(3, 3)


def damped_pinv(A: FloatArray, damping: float) -> FloatArray:
    """Damped pseudo-inverse Aᵀ (A Aᵀ + λ² I)⁻¹ = V diag(σ / (σ² + λ²)) Uᵀ of A (p, r) → (r, p).

    Args:
        A: (p, r) finite matrix (a task Jacobian [m/rad], or any other).
        damping: λ >= 0 in the units of A. λ > 0: finite for any A (the normal equations, the
            3×3 case by the adjugate); λ = 0: the Moore-Penrose pseudo-inverse by the SVD
            (singular values below 1e-12 σ_max dropped), finite as well.
    """
    if damping > 0:
        G = A @ A.T
        lam2 = damping * damping
        if G.shape == (3, 3):  # SPD, well conditioned by the damping
            return np.asarray(A.T @ _inv3(G, lam2))
        G.flat[:: G.shape[0] + 1] += lam2
        return np.asarray(A.T @ np.linalg.inv(G))
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    inv = np.zeros_like(s)
    np.divide(1.0, s, out=inv, where=s > 1e-12 * (s.max() if s.size else 0.0))
    return np.asarray((Vt.T * inv) @ U.T, dtype=float)


__all__ = ["damped_pinv"]
