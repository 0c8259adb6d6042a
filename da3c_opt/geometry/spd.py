"""Geometry of the manifold of symmetric positive-definite (SPD) matrices.

The paper (Sec. III-B, ``eqn:null_space_geometry_tracking``) compares the WFME ``M^f_k`` with the
nominal task ellipsoid ``M_t`` on the SPD manifold with the affine-invariant metric
(Pennec 2006, Jaquier 2018):

    <U, V>_A      = tr(A⁻¹ U A⁻¹ V)                           (metric at base A)
    Log_A(X)      = A^½ logm(A^-½ X A^-½) A^½                  (logarithm map, tangent at A)
    Exp_A(V)      = A^½ expm(A^-½ V A^-½) A^½                  (exponential map)
    d(A, B)       = ‖logm(A^-½ B A^-½)‖_F = ‖Log_A(B)‖_A       (geodesic distance)

``d`` is invariant under congruence: d(G A Gᵀ, G B Gᵀ) = d(A, B) for any invertible G.

Mandel vectorisation (footnote in Sec. III-B): for a symmetric (m, m) matrix ``E``,
``mandel(E)`` is the k = m(m+1)/2 vector of the diagonal followed by √2 × the off-diagonal
entries, super-diagonal by super-diagonal (the order of Jaquier's ``symmat2vec``):

    m = 2: [e11, e22, √2 e12]                       (the paper's footnote)
    m = 3: [e11, e22, e33, √2 e12, √2 e23, √2 e13]
    m = 6: diagonal (6), then offset 1 (5 entries e12 … e56), offset 2 (e13 … e46), … offset 5 (e16)

so that ``‖mandel(E)‖₂ = ‖E‖_F`` (an isometry) and ``mandel(A)·mandel(B) = tr(A B)``.
The order is available as :func:`mandel_indices`.

All matrices here are unit-agnostic (the WFME carries N², the nominal ellipsoid is unitless).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_spd, as_vector
from da3c_opt.errors import InvalidInputError

SQRT2 = float(np.sqrt(2.0))


# ----------------------------------------------------------------------------- Mandel
@cache
def mandel_indices(m: int) -> tuple[tuple[int, int], ...]:
    """The (row, col) pairs of an (m, m) symmetric matrix in Mandel order (length m(m+1)/2).

    Diagonal first, then the off-diagonal entries super-diagonal by super-diagonal:
    (0,0) … (m-1,m-1), (0,1), (1,2), … (m-2,m-1), (0,2), … , (0,m-1).
    """
    if m < 1:
        raise InvalidInputError("m", "a positive matrix size", m)
    pairs = [(i, i) for i in range(m)]
    for off in range(1, m):
        pairs.extend((i, i + off) for i in range(m - off))
    return tuple(pairs)


@cache
def mandel_index_arrays(m: int) -> tuple[Any, Any, FloatArray]:
    """(rows, cols, weights) arrays of :func:`mandel_indices`: ``mandel(E) = E[rows, cols] * w``
    with w = 1 on the diagonal and √2 off it."""
    pairs = mandel_indices(m)
    rows = np.array([p[0] for p in pairs], dtype=np.intp)
    cols = np.array([p[1] for p in pairs], dtype=np.intp)
    w = np.where(rows == cols, 1.0, SQRT2)
    return rows, cols, w


def mandel_size(m: int) -> int:
    """k = m(m+1)/2, the length of the Mandel vector of an (m, m) matrix."""
    return m * (m + 1) // 2


def mandel_dim(k: int) -> int:
    """The matrix size m with m(m+1)/2 = k (raises if k is not triangular)."""
    m = int(round((np.sqrt(8 * k + 1) - 1) / 2))
    if m < 1 or mandel_size(m) != k:
        raise InvalidInputError("v", f"a vector of length m(m+1)/2 (1, 3, 6, 10, ...), got {k}", k)
    return m


def mandel(M: Any) -> FloatArray:
    """Mandel vector of a symmetric matrix (footnote in Sec. III-B).

    Args:
        M: (m, m) symmetric matrix (symmetric to 1e-9 relative), or a stack (..., m, m) of them.

    Returns:
        (k,) vector, k = m(m+1)/2 (or (..., k) for a stack): diagonal, then √2 × off-diagonals
        in the order of :func:`mandel_indices`.

    Raises:
        InvalidInputError: not square, not finite or not symmetric.
    """
    arr = as_array(M, "M")
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise InvalidInputError("M", f"a square (m, m) matrix, got shape {arr.shape}", M)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, np.swapaxes(arr, -1, -2), atol=1e-9 * scale, rtol=0.0):
        raise InvalidInputError("M", "a symmetric matrix", M)
    return _mandel(0.5 * (arr + np.swapaxes(arr, -1, -2)))


def _mandel(M: FloatArray) -> FloatArray:
    """The kernel of :func:`mandel` for a symmetric (..., m, m) array (upper triangle read)."""
    rows, cols, w = mandel_index_arrays(M.shape[-1])
    return M[..., rows, cols] * w


def unmandel(v: Any) -> FloatArray:
    """Inverse of :func:`mandel`: the (m, m) symmetric matrix of a (k,) Mandel vector.

    Raises:
        InvalidInputError: not a finite 1-D vector of triangular length k = m(m+1)/2.
    """
    vec = as_vector(v, "v")
    m = mandel_dim(vec.size)
    rows, cols, w = mandel_index_arrays(m)
    out = np.zeros((m, m))
    vals = vec / w
    out[rows, cols] = vals
    out[cols, rows] = vals
    return out


# ----------------------------------------------------------------------------- matrix functions
def _eig_fn(S: FloatArray, fn: Any) -> FloatArray:
    """f(S) for a symmetric S through its eigen-decomposition (result symmetrised)."""
    w, V = np.linalg.eigh(S)
    out = (V * fn(w)) @ V.T
    return 0.5 * (out + out.T)


def _sqrt_and_isqrt(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    w, V = np.linalg.eigh(A)
    s = np.sqrt(w)
    return (V * s) @ V.T, (V / s) @ V.T


def _symmetric(value: Any, name: str, size: int) -> FloatArray:
    arr = as_array(value, name, ndim=2)
    if arr.shape != (size, size):
        raise InvalidInputError(name, f"shape ({size}, {size}), got {arr.shape}", value)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, atol=1e-9 * scale, rtol=0.0):
        raise InvalidInputError(name, "a symmetric matrix (a tangent vector)", value)
    return 0.5 * (arr + arr.T)


# ----------------------------------------------------------------------------- maps
def log_map(base: Any, X: Any) -> FloatArray:
    """Affine-invariant logarithm map Log_base(X) = A^½ logm(A^-½ X A^-½) A^½.

    The tangent vector at ``base`` pointing to ``X`` along the geodesic; used for
    ``\\dot M^f_k = Log_{M^f_k}(M_t)`` in ``eqn:null_space_geometry_tracking``.

    Args:
        base: (m, m) SPD matrix A (the base point).
        X: (m, m) SPD matrix (same units as ``base``).

    Returns:
        (m, m) symmetric matrix (same units as the inputs).

    Raises:
        InvalidInputError: a matrix is not SPD or the shapes differ.
    """
    A = as_spd(base, "base")
    return _log_map(A, as_spd(X, "X", size=A.shape[0]))


def _log_map(A: FloatArray, B: FloatArray) -> FloatArray:
    """The kernel of :func:`log_map` for symmetric SPD A, B (as :func:`as_spd` returns them)."""
    s, si = _sqrt_and_isqrt(A)
    inner = _eig_fn(si @ B @ si, np.log)
    out = s @ inner @ s
    return 0.5 * (out + out.T)


def exp_map(base: Any, V: Any) -> FloatArray:
    """Affine-invariant exponential map Exp_base(V) = A^½ expm(A^-½ V A^-½) A^½.

    Args:
        base: (m, m) SPD matrix A.
        V: (m, m) symmetric tangent vector at A.

    Returns:
        (m, m) SPD matrix.

    Raises:
        InvalidInputError: ``base`` not SPD, ``V`` not symmetric/finite or of another size.
    """
    A = as_spd(base, "base")
    T = _symmetric(V, "V", A.shape[0])
    s, si = _sqrt_and_isqrt(A)
    inner = si @ T @ si
    if float(np.max(np.abs(np.linalg.eigvalsh(inner)))) > 700.0:
        raise InvalidInputError("V", "a tangent vector small enough that expm stays finite", V)
    out = s @ _eig_fn(inner, np.exp) @ s
    return 0.5 * (out + out.T)


def distance(A: Any, B: Any) -> float:
    """Affine-invariant geodesic distance d(A, B) = ‖logm(A^-½ B A^-½)‖_F (unitless).

    Equal to sqrt(Σ log² λ_i) with λ the generalised eigenvalues of (B, A); symmetric in A, B
    and invariant under A, B → G A Gᵀ, G B Gᵀ.

    Raises:
        InvalidInputError: a matrix is not SPD or the shapes differ.
    """
    Am = as_spd(A, "A")
    return _distance(Am, as_spd(B, "B", size=Am.shape[0]))


def _distance(A: FloatArray, B: FloatArray) -> float:
    """The kernel of :func:`distance` for symmetric SPD A, B (as :func:`as_spd` returns them)."""
    _, si = _sqrt_and_isqrt(A)
    lam = np.linalg.eigvalsh(si @ B @ si)
    return float(np.sqrt(np.sum(np.log(lam) ** 2)))


def inner_product(base: Any, U: Any, V: Any) -> float:
    """Affine-invariant metric <U, V>_A = tr(A⁻¹ U A⁻¹ V) at base point A."""
    A = as_spd(base, "base")
    m = A.shape[0]
    Uu = _symmetric(U, "U", m)
    Vv = _symmetric(V, "V", m)
    Ai = np.linalg.inv(A)
    return float(np.trace(Ai @ Uu @ Ai @ Vv))


__all__ = [
    "distance",
    "exp_map",
    "inner_product",
    "log_map",
    "mandel",
    "mandel_dim",
    "mandel_index_arrays",
    "mandel_indices",
    "mandel_size",
    "unmandel",
]
