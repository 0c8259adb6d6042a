"""Force polytope (paper ``eqn:torque_limit``, with the bias of ``eqn:dynamics_constraint``).

The set of end-effector forces F (m,) [N] (or wrenches [N, N·m]) a robot can exert with its joint
torques inside their limits while it moves with (q, q̇, q̈):

    tau_min <= J(q)^T F + b <= tau_max,     b = H(q) q̈ + C(q, q̇) q̇ + G(q)

(the paper writes |H q̈ + C + G + Jᵀ F| <= tau_max, i.e. tau_min = -tau_max; we follow its sign
convention: the joint torque needed is the bias plus Jᵀ F.)

Exact vertices are enumerated by active sets: every vertex of an m-dimensional polytope lies on m
linearly independent active constraints, here m joints each at its lower or upper limit. For
every choice of m joints (C(n, m) of them) and every of the 2^m bound patterns the linear system
J_Sᵀ F = bound_S − b_S is solved, vectorised over all choices; the feasible solutions, deduplicated,
are exactly the vertex set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from itertools import combinations, product
from typing import Any

import numpy as np

from da3c_opt._validate import (
    OUT_OF_RANGE,
    FloatArray,
    as_array,
    as_direction,
    as_vector,
    float_list,
    not_finite_error,
)
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError

#: relative tolerance used for rank decisions, feasibility of candidate vertices and deduplication
RTOL = 1e-9


def jacobian_and_scale(J: Any, name: str = "J") -> tuple[FloatArray, float]:
    """A finite (m, n) task Jacobian with 1 <= m <= 6, and its Frobenius norm ‖J‖_F (the scale
    of relative rank tests). One reduction (JᵀJ's trace) checks finiteness and gives the scale."""
    if type(J) is np.ndarray and J.dtype == np.float64 and J.ndim == 2 and J.size:
        arr = J
    else:
        arr = as_array(J, name, ndim=2)
    norm = math.sqrt(float(np.vdot(arr, arr)))  # NaN and inf propagate
    if not math.isfinite(norm):
        if not np.isfinite(arr).all():
            raise not_finite_error(arr, name, J)
        big = float(np.abs(arr).max())  # finite but |J|² overflows: scale first
        norm = big * math.sqrt(float(np.square(arr / big).sum()))
    if not 1 <= arr.shape[0] <= 6:
        raise InvalidInputError(name, f"a (m, n) Jacobian with 1 <= m <= 6, got {arr.shape}", J)
    return arr, norm


def check_jacobian(J: Any, name: str = "J") -> FloatArray:
    """A finite (m, n) task Jacobian with 1 <= m <= 6."""
    return jacobian_and_scale(J, name)[0]


def torque_limits(
    n: int, tau_max: Any, bias: Any = None, tau_min: Any = None
) -> tuple[list[float], list[float], list[float]]:
    """Validated (tau_lo, tau_hi, bias) as lists of n floats [N·m]; tau_lo defaults to −tau_max.

    Limits may be (n,) vectors or (n, 1) columns (pycapacity's convention). Limits so large
    that tau_hi − tau_lo overflows are refused as out of range.
    """
    hi = float_list(tau_max, "tau_max", n, column=True)
    if min(hi) <= 0.0:
        raise InvalidInputError("tau_max", "strictly positive entries", tau_max)
    if tau_min is None:
        lo = [-h for h in hi]
    else:
        lo = float_list(tau_min, "tau_min", n, column=True)
        if any(lo_i >= hi_i for lo_i, hi_i in zip(lo, hi, strict=True)):
            raise InvalidInputError("tau_min", "tau_min < tau_max on every joint", tau_min)
    if not math.isfinite(sum(hi) - sum(lo)):  # >= every tau_hi_i − tau_lo_i
        raise InvalidInputError("tau_max" if tau_min is None else "tau_min", OUT_OF_RANGE, tau_max)
    b = [0.0] * n if bias is None else float_list(bias, "bias", n)
    return lo, hi, b


def torque_bounds(
    n: int, tau_max: Any, bias: Any = None, tau_min: Any = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`torque_limits` as arrays (tau_lo, tau_hi, bias), each (n,) [N·m]."""
    lo, hi, b = torque_limits(n, tau_max, bias, tau_min)
    return np.array(lo), np.array(hi), np.array(b)


def bias_feasible(lo: list[float], hi: list[float], bias: list[float]) -> None:
    """:func:`check_bias_feasible` on lists of floats (the same error, a Python-level test)."""
    for lo_i, hi_i, b_i in zip(lo, hi, bias, strict=True):
        if b_i > hi_i or b_i < lo_i:
            check_bias_feasible(np.array(lo), np.array(hi), np.array(bias))


def check_bias_feasible(lo: FloatArray, hi: FloatArray, bias: FloatArray) -> None:
    """Raise :class:`InfeasibleError` when the bias alone leaves the torque box.

    With the bias outside the limits the robot cannot even perform the motion with zero
    end-effector force; the directional capability measured from F = 0 is then undefined.
    """
    if not ((bias > hi).any() or (bias < lo).any()):
        return
    bad = np.flatnonzero((bias > hi) | (bias < lo))
    if bad.size:
        raise InfeasibleError(
            "bias",
            f"the dynamics bias H q̈ + C + G already exceeds the torque limits at joint(s) "
            f"{bad.tolist()} (bias {bias[bad].round(6).tolist()}, limits "
            f"[{lo[bad].round(6).tolist()}, {hi[bad].round(6).tolist()}])",
            detail=bad.tolist(),
        )


@dataclass(frozen=True)
class _ActiveSets:
    """Index tables of the active-set enumeration for n joints, m of them at a bound."""

    combos: np.ndarray  # (C, m) the joints at a bound
    free: np.ndarray  # (C, n − m) the other joints
    patterns: np.ndarray  # (m, 2^m) 0 = lower, 1 = upper bound
    bound_index: np.ndarray  # (C, m, 2^m) into [lower bounds (n), upper bounds (n)]
    full_index: np.ndarray  # (C, 2^m, n) the same for every joint (free joints: lower bound)
    free_lo: np.ndarray  # (C, n − m, 1) index of the free joints' lower bounds in the same
    free_hi: np.ndarray  # and of their upper bounds
    widen: np.ndarray  # (2n,) −1 at lower, +1 at upper bounds (the feasibility tolerance)
    shift1: np.ndarray  # (C, m) combos cyclically shifted by 1 and 2 (3×3 adjugate, m = 3)
    shift2: np.ndarray
    free_shift1: np.ndarray  # (C, n − m) the same for the free joints (n − m = 3)
    free_shift2: np.ndarray


def _shifts(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The columns of ``idx`` cyclically shifted by 1 and by 2."""
    roll = np.roll(np.arange(idx.shape[1]), -1)
    return idx[:, roll], idx[:, roll[roll]]


@cache
def _active_sets(n: int, m: int) -> _ActiveSets:
    combos = np.array(list(combinations(range(n), m)), dtype=np.intp).reshape(-1, m)
    free = np.array(
        [[i for i in range(n) if i not in c] for c in combos.tolist()], dtype=np.intp
    ).reshape(combos.shape[0], n - m)
    patterns = np.array(list(product((0.0, 1.0), repeat=m))).reshape(-1, m).T.copy()
    bound_index = combos[:, :, None] + n * patterns.astype(np.intp)[None]
    full_index = np.broadcast_to(np.arange(n), (combos.shape[0], patterns.shape[1], n)).copy()
    rows = np.arange(combos.shape[0])[:, None]
    for s in range(m):
        full_index[rows, :, combos[:, s : s + 1]] = bound_index[:, s : s + 1, :]
    widen = np.concatenate((-np.ones(n), np.ones(n)))
    return _ActiveSets(
        combos,
        free,
        patterns,
        bound_index,
        full_index,
        free[:, :, None],
        free[:, :, None] + n,
        widen,
        *_shifts(combos),
        *_shifts(free),
    )


def _block_inverses(
    X: FloatArray, idx: np.ndarray, thresh: FloatArray, shift1: np.ndarray, shift2: np.ndarray
) -> tuple[FloatArray, np.ndarray]:
    """(B⁻¹ (C, k, k), mask (C,) of det(B)² > thresh) of the blocks B_c = X[idx[c]] (k rows of
    X (n, k) each); where the mask is false the inverse is of no use (the identity's).

    k = 1 and k = 3 in closed form (1 / x; the adjugate by cross products: column j of B⁻¹ is
    r_{j+1} × r_{j+2} / det, with ``shift1``, ``shift2`` = ``idx`` cyclically shifted by 1, 2),
    LAPACK otherwise.
    """
    k = X.shape[1]
    if k == 1:
        det = X[idx[:, 0], 0]
        ok = det * det > thresh
        return (1.0 / np.where(ok, det, 1.0))[:, None, None], ok
    if k == 3:
        Xa, Xb = X[:, [1, 2, 0]], X[:, [2, 0, 1]]
        cof = (
            Xa[shift1] * Xb[shift2] - Xb[shift1] * Xa[shift2]
        )  # (C, 3, 3), row j = r_{j+1} × r_{j+2}
        det = np.einsum("ij,ij->i", X[idx[:, 0]], cof[:, 0])
        ok = det * det > thresh
        return cof.transpose(0, 2, 1) / np.where(ok, det, 1.0)[:, None, None], ok
    B = X[idx]
    det = np.linalg.det(B)
    ok = det * det > thresh
    if ok.all():
        return np.linalg.inv(B), ok  # inv + matmul beats a batched solve here
    return np.linalg.inv(np.where(ok[:, None, None], B, np.eye(k))), ok


def _direct_candidates(
    JT: FloatArray, bounds: FloatArray, wide: FloatArray, sets: _ActiveSets
) -> FloatArray:
    """Feasible active-set solutions (K, m), (combo, pattern) order, by inverting every m × m
    block M = Jᵀ[S] (the form for n − m >= m).

    A block is regular when its Hadamard ratio |det M| / ∏ (row norms), a scale-invariant measure
    in [0, 1] of the rows' linear independence, exceeds 1e-10. F = M⁻¹ (bound_S − b_S) for every
    bound pattern; the free joints' torques Jᵀ[free] F are tested against their limits ``wide``.
    """
    n, m = JT.shape
    rn = np.einsum("ij,ij->i", JT, JT)  # squared row norms of Jᵀ
    big = float(rn.max())
    if not 1e-40 < big < 1e40:  # ∏ of m squared norms would over/underflow: solve for J / σ
        scale = float(np.abs(JT).max())  # > 0: rank(J) = m
        return _direct_candidates(JT * (1.0 / scale), bounds, wide, sets) * (1.0 / scale)
    sq = rn[sets.combos].prod(axis=1)  # ∏ squared row norms of M
    Minv, ok = _block_inverses(JT, sets.combos, 1e-20 * sq, sets.shift1, sets.shift2)
    FF = Minv @ bounds[sets.bound_index]  # (C, m, P): the candidate forces
    if n > m:
        tau = JT[sets.free] @ FF  # (C, n − m, P): τ_free − bias of the free joints
        feas = ((tau >= wide[sets.free_lo]) & (tau <= wide[sets.free_hi])).all(axis=1)
        c, p = np.nonzero(feas & ok[:, None])
    else:  # square J: every pattern of the one choice is a vertex
        c, p = np.nonzero(np.broadcast_to(ok[:, None], FF.shape[::2]))
    return FF[c, :, p]


def _null_space_candidates(
    J: FloatArray, bounds: FloatArray, wide: FloatArray, sets: _ActiveSets
) -> FloatArray:
    """The same candidates as :func:`_direct_candidates` through the null space of J (the form
    for 2 <= k = n − m < m: k × k blocks instead of m × m).

    With J = U Σ Vᵀ and N = V[:, m:] (n, k) an orthonormal basis of null(J), every torque
    t = Jᵀ F satisfies Nᵀ t = 0. Joints S at their bounds fix t_S, so the free joints carry
    t_F = −N_F⁻ᵀ N_Sᵀ t_S (linear in the bound pattern: one product for all patterns); only the
    feasible candidates get F = (Jᵀ)⁺ t = U Σ⁻¹ V[:, :m]ᵀ t. The regularity test is the
    Hadamard ratio of :func:`_direct_candidates`: |det Jᵀ[S]| = ∏σ · |det N_F| (complementary
    minors of the orthogonal basis [V[:, :m], N]), computed on J / σ_max (scale-free).
    """
    m, n = J.shape
    k = n - m
    U, s, Vt = np.linalg.svd(J)
    N = Vt[m:].T
    JTs = J.T * (1.0 / s[0])
    sq = np.einsum("ij,ij->i", JTs, JTs)[sets.combos].prod(axis=1)  # ∏_S ‖row of Jᵀ‖² / σ₀^2m
    ps2 = float(np.prod(s * (1.0 / s[0]))) ** 2  # ∏σ² / σ₀^2m
    thresh = np.where(sq > 0.0, (1e-20 / ps2) * sq, np.inf)  # a zero row is singular
    Ninv, ok = _block_inverses(N, sets.free, thresh, sets.free_shift1, sets.free_shift2)
    W = -np.einsum("cji,csj->cis", Ninv, N[sets.combos])  # (C, k, m): t_F = W t_S
    rlo = bounds[:n]
    C, P = sets.combos.shape[0], sets.patterns.shape[1]
    base = np.einsum("cis,cs->ci", W, rlo[sets.combos])  # t_F at the all-lower pattern
    slope = W * (bounds[n:] - rlo)[sets.combos][:, None, :]
    tF = (slope.reshape(C * k, m) @ sets.patterns).reshape(C, k, P) + base[:, :, None]
    feas = ((tF >= wide[sets.free_lo]) & (tF <= wide[sets.free_hi])).all(axis=1)
    c, p = np.nonzero(feas & ok[:, None])
    T = bounds[sets.full_index[c, p]]  # (K, n): t_S at the bounds ...
    T[np.arange(c.size)[:, None], sets.free[c]] = tF[c, :, p]  # ... and t_F
    return T @ ((U * (1.0 / s)) @ Vt[:m]).T


def _close_pairs(pts: FloatArray, tol: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Index pairs (i, j), i < j, of rows within ``tol`` (inf-norm); ``None`` when there are none.

    One sort of every column decides the common case: when some coordinate's sorted values are
    more than ``tol`` apart, no two rows are within ``tol``. Otherwise the candidates are the
    neighbours within ``tol`` in the coordinate with the fewest such gaps (a pair within tol in
    inf-norm is within tol in every coordinate), filtered by the other coordinates one at a time.
    Memory O(k·m + pairs): no (k, k) or (k, k, m) temporaries.
    """
    k, m = pts.shape
    if k < 2:
        return None
    srt = np.sort(pts, axis=0)
    gaps = srt[1:] - srt[:-1]  # (k − 1, m)
    if gaps.min(axis=0).max() > tol:
        return None
    c = int((gaps <= tol).sum(axis=0).argmin())
    order = np.argsort(pts[:, c], kind="stable")
    s = pts[order, c]
    reach = np.searchsorted(s, s + tol, side="right") - np.arange(1, k + 1)
    first = np.repeat(np.arange(k), reach)  # positions in sorted order
    offset = np.arange(first.size) - np.repeat(np.cumsum(reach) - reach, reach) + 1
    i, j = order[first], order[first + offset]
    for col in range(m):
        keep = np.abs(pts[i, col] - pts[j, col]) <= tol
        i, j = i[keep], j[keep]
    return (np.minimum(i, j), np.maximum(i, j)) if i.size else None


def dedupe_rows(points: FloatArray, tol: float) -> FloatArray:
    """Remove every row within ``tol`` (inf-norm) of an earlier row; keeps the first of each
    cluster. Exact for any input; costs one sort when the first coordinate separates the rows."""
    if points.shape[0] <= 1:
        return points
    pairs = _close_pairs(points, tol)
    if pairs is None:
        return points
    drop = np.zeros(points.shape[0], dtype=bool)
    drop[pairs[1]] = True
    return points[~drop]


def enumerate_vertices(
    J: FloatArray, lo: FloatArray, hi: FloatArray, bias: FloatArray
) -> FloatArray:
    """Exact vertices (k, m) of {F : lo <= Jᵀ F + bias <= hi} by active-set enumeration.

    For each choice S of m joints with linearly independent rows of Jᵀ and each bound pattern,
    F = (J_Sᵀ)⁻¹ (bound_S − b_S) puts the joints of S exactly at their bounds, so only the
    n − m free joints are tested: τ_free = J_freeᵀ F + b_free within their limits (widened by
    1e-8 max |limit|). Rows are in (choice, pattern) order, duplicates removed. Assumes
    validated inputs, rank(J) = m and a non-empty polytope.
    """
    m, n = J.shape
    sets = _active_sets(n, m)
    bounds = np.concatenate((lo - bias, hi - bias))  # (2n,) bound − bias: lower, then upper
    wide = bounds + (1e-8 * max(float(hi.max()), -float(lo.min()))) * sets.widen
    if 1 < n - m < m:  # measured: for n − m = 1 the m × m inverses cost less than the SVD
        V = _null_space_candidates(J, bounds, wide, sets)
    else:
        V = _direct_candidates(J.T, bounds, wide, sets)
    # relative to the polytope's size (a huge J gives vertices of size 1e-6 that are distinct)
    return dedupe_rows(V, 1e-7 * float(np.abs(V).max())) if V.size else V


@dataclass(frozen=True)
class ForcePolytope:
    """Force polytope {F : A F <= b} with its exact vertices.

    Attributes:
        J: (m, n) task Jacobian.
        tau_lo, tau_hi: (n,) torque bounds [N·m].
        bias: (n,) dynamics bias H q̈ + C + G [N·m].
        A: (2n, m) and b: (2n,): the H-representation [Jᵀ; −Jᵀ] F <= [tau_hi − bias; bias − tau_lo].
    """

    J: FloatArray
    tau_lo: FloatArray
    tau_hi: FloatArray
    bias: FloatArray
    A: FloatArray
    b: FloatArray
    _vertices: list[FloatArray] = field(default_factory=list, repr=False, compare=False)

    @property
    def dim(self) -> int:
        """Task-space dimension m."""
        return int(self.J.shape[0])

    @property
    def vertices(self) -> FloatArray:
        """Exact vertices (k, m) [N], one row per vertex (computed once, then cached)."""
        if not self._vertices:
            self._vertices.append(enumerate_vertices(self.J, self.tau_lo, self.tau_hi, self.bias))
        return self._vertices[0]

    def contains(self, F: Any, tol: float = 1e-9) -> bool:
        """Whether F (m,) satisfies every torque limit to ``tol`` [N·m]."""
        f = as_vector(F, "F", self.dim)
        return bool(np.all(self.A @ f <= self.b + tol))

    def support(self, direction: Any) -> tuple[float, FloatArray]:
        """Support function along ``direction`` (m,): (max dᵀF over the polytope, the maximiser).

        ``direction`` is normalised first, so the value is in [N] along the unit direction.
        """
        d = as_direction(direction, "direction", self.dim)
        V = self.vertices
        vals = V @ d
        i = int(np.argmax(vals))
        return float(vals[i]), V[i].copy()


def _clearly_full_rank(J: FloatArray, norm: float) -> bool:
    """Cheap sufficient test for rank(J) = m with s_min / s_max > 1e-6 (>> :data:`RTOL`).

    With G = J Jᵀ, s_max² <= trace G = ‖J‖_F² and s_min² >= det G / s_max^(2(m−1)), so
    (s_min / s_max)² >= det G / ‖J‖_F^(2m); at that conditioning det G is accurate. When it
    fails (or over/underflows) the SVD decides.
    """
    m = J.shape[0]
    lim = 10.0 ** (150.0 / m)  # ‖J‖_F^(2m) and det G within 1e±300
    if m > J.shape[1] or not 1.0 / lim < norm < lim:
        return False
    return float(np.linalg.det(J @ J.T)) > 1e-12 * norm ** (2 * m)


def _rank_deficient(J: FloatArray) -> bool:
    """rank(J) < m by the relative test s_min <= RTOL · s_max (a tiny but well-conditioned J is
    full rank, J = 0 is not)."""
    s = np.linalg.svd(J, compute_uv=False)
    return bool(s.size < J.shape[0] or s[-1] <= RTOL * s[0])


def force_polytope(J: Any, tau_max: Any, bias: Any = None, tau_min: Any = None) -> ForcePolytope:
    """Build the force polytope of ``eqn:torque_limit`` / ``eqn:dynamics_constraint``.

    Args:
        J: (m, n) task Jacobian (rows of the world-aligned Jacobian), 1 <= m <= 6.
        tau_max: (n,) upper torque limits [N·m], positive.
        bias: (n,) dynamics bias H q̈ + C q̇ + G [N·m] (default 0).
        tau_min: (n,) lower torque limits [N·m] (default −tau_max).

    Raises:
        InvalidInputError: bad shapes, non-finite values, non-positive limits.
        UnboundedError: rank(J) < m — some force costs no joint torque.
        InfeasibleError: the polytope is empty (the bias leaves no feasible force).
    """
    Jm, scale = jacobian_and_scale(J)
    m, n = Jm.shape
    lo_l, hi_l, b_l = torque_limits(n, tau_max, bias, tau_min)
    if not _clearly_full_rank(Jm, scale) and _rank_deficient(Jm):
        _, _, vt = np.linalg.svd(Jm.T)
        raise UnboundedError(
            "J",
            f"rank(J) < {m}: the polytope is unbounded (a force in the null space of Jᵀ costs no "
            "torque)",
            direction=vt[-1],
        )
    lo, hi, b = np.array(lo_l), np.array(hi_l), np.array(b_l)
    JT = Jm.T
    A = np.concatenate((JT, -JT))
    bb = np.concatenate((hi - b, b - lo))
    if any(b_i > h or b_i < l for l, h, b_i in zip(lo_l, hi_l, b_l, strict=True)):
        # origin infeasible: the polytope may still be non-empty; decide with an LP
        from scipy.optimize import linprog

        res = linprog(np.zeros(m), A_ub=A, b_ub=bb, bounds=[(None, None)] * m, method="highs")
        if res.status == 2:
            check_bias_feasible(lo, hi, b)
    return ForcePolytope(J=Jm, tau_lo=lo, tau_hi=hi, bias=b, A=A, b=bb)
