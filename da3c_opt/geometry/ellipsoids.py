"""Ellipsoids: the weighted force manipulability ellipsoid (WFME).

WFME (the equation after ``eqn:torque_limit``; ``M^f_k``):

    Fᵀ J Wᵀ W Jᵀ F <= 1,   W = diag(1 / tau_max),   M^f = (J Wᵀ W Jᵀ)⁻¹

so the ellipsoid is {F : Fᵀ (M^f)⁻¹ F <= 1}: its semi-axes have lengths sqrt(eig(M^f)) [N] along
the eigenvectors of M^f. It is inscribed in the force polytope with zero bias (a conservative
approximation of it, paper Fig. 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_positive_vector
from da3c_opt.errors import InvalidInputError, UnboundedError
from da3c_opt.geometry.polytopes import check_jacobian


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid {F : Fᵀ M⁻¹ F <= 1} centred at the origin.

    Attributes:
        matrix: (m, m) SPD matrix M [N²].
        axes: (m,) semi-axis lengths sqrt(eig(M)) [N], ascending.
        directions: (m, m) unit axis directions as columns (matching ``axes``).
    """

    matrix: FloatArray
    axes: FloatArray
    directions: FloatArray

    def radius_along(self, direction: Any) -> float:
        """Distance [N] from the centre to the surface along ``direction``: 1/sqrt(dᵀ M⁻¹ d)."""
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        return float(1.0 / np.sqrt(d @ np.linalg.solve(self.matrix, d)))

    def boundary(self, num: int = 64) -> FloatArray:
        """Points on the surface: (num, 2) for m = 2, (num*num, 3) for m = 3."""
        L = self.directions * self.axes
        m = self.matrix.shape[0]
        if m == 2:
            t = np.linspace(0, 2 * np.pi, num)
            return np.stack([np.cos(t), np.sin(t)], axis=1) @ L.T
        if m == 3:
            u, v = np.meshgrid(np.linspace(0, 2 * np.pi, num), np.linspace(0, np.pi, num))
            s = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
            return s.reshape(-1, 3) @ L.T
        raise ValueError("boundary points only for m = 2 or 3")


def ellipsoid_from_matrix(M: FloatArray) -> Ellipsoid:
    """Wrap an SPD matrix as an :class:`Ellipsoid` (eigen-decomposition)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return Ellipsoid(matrix=M, axes=np.sqrt(np.clip(w, 0.0, None)), directions=V)


def wfme_matrix(J: Any, tau_max: Any, damping: float = 0.0) -> FloatArray:
    """M^f = (J Wᵀ W Jᵀ + damping² I)⁻¹, shape (m, m) [N²] (paper ``M^f_k``).

    Computed scaled, so that limits far from 1 N·m neither overflow nor underflow on the way:
    with c = min(tau_max) and W_c = diag(c / tau_max) (entries in (0, 1]),
    M^f = c² (J W_c² Jᵀ + (c·damping)² I)⁻¹. Singularity is a relative test on that scaled
    matrix (smallest singular value <= 1e-14 × largest), so a tiny but full-rank problem is not
    called singular.

    Args:
        J: (m, n) task Jacobian.
        tau_max: (n,) torque limits [N·m].
        damping: Tikhonov damping [1/N] that keeps M^f finite at singularities (default 0).

    Raises:
        UnboundedError: J W² Jᵀ is singular and ``damping`` is 0.
        InvalidInputError: ``tau_max``: M^f itself (entries ~ tau_max² [N²]) is outside the float
            range (limits below ~1e-150 or above ~1e150 N·m).
    """
    Jm = check_jacobian(J)
    m, n = Jm.shape
    tau = as_positive_vector(tau_max, "tau_max", n)
    lam = as_positive_scalar(damping, "damping", allow_zero=True)
    c = float(np.min(tau))
    with np.errstate(under="ignore"):
        JWc = Jm * (c / tau)  # c J Wᵀ, entries <= |J|
        A = JWc @ JWc.T + (c * lam) ** 2 * np.eye(m)
    if not np.all(np.isfinite(A)):
        raise InvalidInputError("damping", "a damping whose square times tau_max² is finite", lam)
    s = np.linalg.svd(A, compute_uv=False)
    if not s[0] > 0.0 or s[-1] <= 1e-14 * s[0]:
        raise UnboundedError(
            "J", "J W² Jᵀ is singular: the WFME is unbounded (pass damping > 0 to regularise)"
        )
    with np.errstate(over="ignore", under="ignore"):
        M = (c * np.linalg.inv(A)) * c
        M = 0.5 * (M + M.T)
        w = np.linalg.eigvalsh(M) if np.all(np.isfinite(M)) else np.array([np.nan])
    if not (np.all(np.isfinite(w)) and w[0] >= np.finfo(float).tiny):
        raise InvalidInputError(
            "tau_max",
            f"limits whose squares are within the float range: the WFME matrix (~ tau_max² "
            f"[N²], min(tau_max) = {c:.3g}) {'overflows' if c > 1.0 else 'underflows'}",
            None,
        )
    return M


def wfme(J: Any, tau_max: Any, damping: float = 0.0) -> Ellipsoid:
    """The weighted force manipulability ellipsoid as an :class:`Ellipsoid` (matrix and axes)."""
    return ellipsoid_from_matrix(wfme_matrix(J, tau_max, damping))
