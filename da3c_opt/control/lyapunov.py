"""Lyapunov equation and the Lyapunov function of Appendix B (``sec:lyapunov_stability``).

P is the unique SPD solution of P A* + A*ᵀ P = −Q (stated after ``eqn:adaptive_law``), and

    V(e, K̃) = eᵀ P e + Σ_k [ tr(K̃_xkᵀ Γ_xk⁻¹ K̃_xk) + tr(K̃_rkᵀ Γ_rk⁻¹ K̃_rk)
                         + tr(K̃_nkᵀ Γ_nk⁻¹ K̃_nk) + tr(W̃_φkᵀ Γ_φk⁻¹ W̃_φk)
                         + tr(K̃_fkᵀ Γ_fk⁻¹ K̃_fk) ],

whose derivative along the error dynamics ``eqn:error_dynamics`` is −eᵀ Q e <= 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from da3c_opt._validate import FloatArray, as_array, as_spd, as_vector
from da3c_opt.errors import InvalidInputError


def check_hurwitz(A_star: Any, name: str = "A_star") -> FloatArray:
    """Return A* (d, d) after checking every eigenvalue has a strictly negative real part."""
    A = as_array(A_star, name, ndim=2)
    if A.shape[0] != A.shape[1]:
        raise InvalidInputError(name, f"a square matrix, got {A.shape}", A_star)
    eig = np.linalg.eigvals(A)
    if np.max(eig.real) >= 0.0:
        raise InvalidInputError(
            name,
            f"a Hurwitz matrix (largest eigenvalue real part {np.max(eig.real):.3g} >= 0; "
            "a reference model needs strictly positive friction mu_l, mu_r)",
            A_star,
        )
    return A


def solve_lyapunov(A_star: Any, Q: Any) -> FloatArray:
    """P (d, d), the SPD solution of P A* + A*ᵀ P = −Q (scipy ``solve_continuous_lyapunov``).

    Raises:
        InvalidInputError: A* not Hurwitz, Q not SPD or of the wrong size.
    """
    A = check_hurwitz(A_star)
    Qm = as_spd(Q, "Q", A.shape[0])
    # scipy solves X Aᵀ-form: a X + X aᴴ = q; with a = A*ᵀ this is A*ᵀ P + P A* = −Q.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Qm)
    P = 0.5 * (P + P.T)
    return as_spd(P, "P")


def gamma_inverse(gamma: Any, size: int, name: str) -> FloatArray:
    """Γ⁻¹ (size, size) of an adaptation gain given as a positive scalar or an SPD matrix."""
    if np.ndim(gamma) == 0:
        g = float(gamma)
        if not np.isfinite(g) or g <= 0.0:
            raise InvalidInputError(name, "a positive scalar or an SPD matrix", gamma)
        return np.eye(size) / g
    return np.asarray(np.linalg.inv(as_spd(gamma, name, size)), dtype=float)


def trace_term(K_tilde: Any, gamma: Any, name: str = "K_tilde") -> float:
    """tr(K̃ᵀ Γ⁻¹ K̃) for K̃ (r, c) and Γ (r, r) (scalar or SPD)."""
    K = as_array(K_tilde, name, ndim=2, allow_empty=True)
    if K.size == 0:
        return 0.0
    Gi = gamma_inverse(gamma, K.shape[0], "gamma")
    return float(np.trace(K.T @ Gi @ K))


def lyapunov_function(
    e: Any,
    P: Any,
    gain_errors: list[tuple[Any, Any]] | tuple[tuple[Any, Any], ...] = (),
) -> float:
    """V = eᵀ P e + Σ tr(K̃ᵀ Γ⁻¹ K̃) over the given (K̃, Γ) pairs (Appendix B).

    Args:
        e: (d,) tracking error ẋ_o − ẋ_o* [m/s, rad/s].
        P: (d, d) SPD solution of the Lyapunov equation.
        gain_errors: (K̃, Γ) pairs, every robot's five gain errors with their adaptation gains.
    """
    ev = as_vector(e, "e")
    Pm = as_spd(P, "P", ev.shape[0])
    return float(ev @ Pm @ ev) + sum(trace_term(K, g) for K, g in gain_errors)


__all__ = ["check_hurwitz", "gamma_inverse", "lyapunov_function", "solve_lyapunov", "trace_term"]
