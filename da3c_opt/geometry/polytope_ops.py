"""Convex polytopes in both representations, and the operations on them.

A :class:`Polytope` holds the exact vertices (k, m) of a bounded convex set and an irredundant
H-representation {x : A x <= b} of the same set. Sets that are not full-dimensional (an arm's
force polytope mapped into the 3-D planar object-wrench space is a 2-D polygon there) are handled
in their affine hull: the H-representation then also holds each equality of the hull as a pair of
opposite rows.

Operations (all exact up to floating-point rounding, through qhull and HiGHS):

- :func:`hull` — the polytope spanned by a point set (vertices and facets, via qhull);
- :func:`minkowski_sum` — P ⊕ Q ⊕ ... : the hull of all vertex sums, reduced after each summand
  (the hull of a sum is the hull of the sums of the summands' vertices);
- :func:`intersection` — P ∩ Q from the stacked H-representations (qhull halfspace intersection
  from the Chebyshev centre);
- :func:`minimal_hrep` — remove the redundant rows of any {A x <= b} (one LP per row);
- :func:`chebyshev_ball` — the largest ball inside {A x <= b} (one LP);
- :attr:`Polytope.volume` — the m-dimensional volume (0 for a lower-dimensional set).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from da3c_opt._validate import FloatArray, as_array, as_direction, as_vector
from da3c_opt.errors import InfeasibleError, InvalidInputError, SolverError, UnboundedError

#: relative tolerance of rank decisions and of merging coplanar facets
RANK_TOL = 1e-9
#: candidate vertex sums kept before a Minkowski sum reduces them to a hull (qhull per call
#: ~0.3 ms; 4096 points of 3-D cost about as much)
REDUCE_ABOVE = 4096


@dataclass(frozen=True)
class Polytope:
    """A bounded convex polytope with both representations.

    Attributes:
        vertices: (k, m) exact vertices, one per row (units of the space: [N], [m/s] ...).
        A: (p, m) and b: (p,): irredundant {x : A x <= b}; rows have unit norm.
        rank: affine dimension of the set (m when full-dimensional).
    """

    vertices: FloatArray
    A: FloatArray
    b: FloatArray
    rank: int

    @property
    def dim(self) -> int:
        """Ambient dimension m."""
        return int(self.vertices.shape[1])

    @property
    def volume(self) -> float:
        """m-dimensional volume (0 when the set is lower-dimensional)."""
        if self.rank < self.dim:
            return 0.0
        if self.dim == 1:
            return float(self.vertices.max() - self.vertices.min())
        return float(_qhull(self.vertices - self.vertices.mean(axis=0)).volume)

    def contains(self, x: Any, tol: float = 1e-9) -> bool:
        """Whether x (m,) satisfies A x <= b + tol · (1 + |b|)."""
        v = as_vector(x, "x", self.dim)
        return bool(np.all(self.A @ v <= self.b + tol * (1.0 + np.abs(self.b))))

    def support(self, direction: Any) -> tuple[float, FloatArray]:
        """(max dᵀx over the polytope, a maximising vertex) for the unit ``direction``."""
        d = as_direction(direction, "direction", self.dim)
        vals = self.vertices @ d
        i = int(np.argmax(vals))
        return float(vals[i]), self.vertices[i].copy()

    def ray_max(self, direction: Any) -> float:
        """Largest α >= 0 with α d inside (d normalised); the origin must be inside.

        Raises:
            InfeasibleError: the origin is outside the polytope.
        """
        d = as_direction(direction, "direction", self.dim)
        scale = 1.0 + float(np.abs(self.b).max(initial=0.0))
        if np.any(self.b < -1e-9 * scale):
            raise InfeasibleError("polytope", "the origin is outside the polytope")
        ad = self.A @ d
        pos = ad > 1e-12
        if not pos.any():  # pragma: no cover - impossible for a bounded full-dim set
            raise UnboundedError("direction", "the polytope is unbounded along it", d)
        return float(np.min(np.maximum(self.b[pos], 0.0) / ad[pos]))


def _points(points: Any, name: str) -> FloatArray:
    P = as_array(points, name, ndim=2)
    if P.shape[0] < 1 or not 1 <= P.shape[1] <= 12:
        raise InvalidInputError(
            name, f"a (k, m) point array with k >= 1, 1 <= m <= 12, got {P.shape}"
        )
    return P


class _Hull(NamedTuple):
    """What the callers read of a qhull result, in the input's coordinates."""

    vertices: Any  # (k,) indices into the input points
    equations: FloatArray  # (p, m + 1): [a, c] with a·y + c <= 0 inside
    volume: float


def _qhull(Y: FloatArray) -> _Hull:
    """scipy's ConvexHull of Y (k, m); on a qhull precision error (nearly degenerate 5-D/6-D
    input: "wide merge" / "dupridge") retried with ``Q12``, which accepts the wide facets, on
    the points centred and scaled to unit size (the facets mapped back to Y's coordinates)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        h = ConvexHull(Y)
        return _Hull(h.vertices, h.equations, float(h.volume))
    except QhullError:
        pass
    mu = Y.mean(axis=0)
    s = float(np.abs(Y - mu).max()) or 1.0
    last = ""
    for Z in (Y, (Y - mu) / s):
        try:
            h = ConvexHull(Z, qhull_options="Qx Q12")
        except QhullError as exc:
            last = str(exc).strip().splitlines()[0]
            continue
        if Z is Y:
            return _Hull(h.vertices, h.equations, float(h.volume))
        a, c = h.equations[:, :-1], h.equations[:, -1]  # a·(y − mu)/s + c <= 0
        eq = np.hstack([a, (c * s - a @ mu)[:, None]])
        return _Hull(h.vertices, eq, float(h.volume) * s ** Y.shape[1])
    raise SolverError(
        f"qhull failed on {Y.shape[0]} points in {Y.shape[1]}-D: {last}",
        "qhull",
        None,
        "qhull_error",
    ) from None


def _facets(Y: FloatArray) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray]:
    """(vertex indices, A, b) of the full-dimensional hull of Y (k, r), r >= 1."""
    r = Y.shape[1]
    if r == 1:
        lo, hi = int(np.argmin(Y[:, 0])), int(np.argmax(Y[:, 0]))
        A = np.array([[1.0], [-1.0]])
        return np.array(sorted({lo, hi})), A, np.array([Y[hi, 0], -Y[lo, 0]])
    h = _qhull(Y)
    A = h.equations[:, :-1]
    b = -h.equations[:, -1]
    nrm = np.linalg.norm(A, axis=1)
    A, b = A / nrm[:, None], b / nrm
    scale = 1.0 + float(np.abs(Y).max())
    # triangulated coplanar simplices give (nearly) equal rows: keep one of each
    key = np.round(np.hstack([A, (b / scale)[:, None]]) / 1e-7)
    _, idx = np.unique(key, axis=0, return_index=True)
    idx = np.sort(idx)
    A, b = A[idx], b[idx]
    # keep only extreme points: qhull also lists points in the middle of an edge or a face of
    # a degenerate input (aligned joints) as hull vertices; a point is a vertex iff the normals
    # of the facets through it span the space
    vi = np.asarray(h.vertices)
    act = np.abs(Y[vi] @ A.T - b) <= 1e-9 * scale  # (k, p)
    ranks = np.array([np.linalg.matrix_rank(A[a], tol=1e-7) for a in act])
    return vi[ranks == r], A, b


def hull(points: Any) -> Polytope:
    """The convex hull of ``points`` (k, m) as a :class:`Polytope` (any affine dimension).

    Raises:
        InvalidInputError: not a finite (k, m) array.
    """
    P = _points(points, "points")
    k, m = P.shape
    c = P.mean(axis=0)
    X = P - c
    scale = max(1.0, float(np.abs(P).max()))
    if k == 1 or float(np.abs(X).max()) <= RANK_TOL * scale:
        V = P[:1].copy()
        A = np.vstack([np.eye(m), -np.eye(m)])
        return Polytope(V, A, np.concatenate([V[0], -V[0]]), 0)
    # thin SVD when k >= m: vt is then (m, m) without building a (k, k) U
    _, s, vt = np.linalg.svd(X, full_matrices=k < m)
    s = np.concatenate([s, np.zeros(m - s.size)])
    r = int(np.sum(s > RANK_TOL * max(s[0], scale)))
    U = vt[:r].T  # (m, r) basis of the affine hull's directions
    idx, Ar, br = _facets(X @ U)
    V = P[idx]
    A = Ar @ U.T  # lifted: rows still unit norm (U orthonormal)
    b = br + A @ c
    if r < m:
        N = vt[r:]  # (m - r, m) normals of the affine hull: N x = N c
        A = np.vstack([A, N, -N])
        b = np.concatenate([b, N @ c, -(N @ c)])
    return Polytope(V, A, b, r)


def minkowski_sum(*polytopes: Any) -> Polytope:
    """P_1 ⊕ P_2 ⊕ ... (each a :class:`Polytope`, a ``ForcePolytope`` or a (k, m) vertex array).

    Exact: the hull of all sums of vertices. Candidate sums are accumulated while there are at
    most :data:`REDUCE_ABOVE` of them and reduced to their hull's vertices before the next
    summand otherwise (so the set stays |V(S)| · |V(P_i)| instead of the product of all vertex
    counts; one qhull call costs more than a few thousand extra points).

    Raises:
        InvalidInputError: no summand, or summands of different dimensions.
    """
    if not polytopes:
        raise InvalidInputError("polytopes", "at least one polytope")
    sets = [_vertices_of(p, f"polytopes[{i}]") for i, p in enumerate(polytopes)]
    m = sets[0].shape[1]
    for i, V in enumerate(sets):
        if V.shape[1] != m:
            raise InvalidInputError(f"polytopes[{i}]", f"dimension {m}, got {V.shape[1]}")
    S = sets[0]
    for V in sets[1:]:
        if S.shape[0] * V.shape[0] > REDUCE_ABOVE:  # reduce to the hull's vertices first
            S = hull(S).vertices
        S = (S[:, None, :] + V[None, :, :]).reshape(-1, m)
    return hull(S)


def _vertices_of(p: Any, name: str) -> FloatArray:
    if hasattr(p, "vertices"):
        return _points(p.vertices, name)
    return _points(p, name)


def chebyshev_ball(A: Any, b: Any) -> tuple[FloatArray, float]:
    """Centre (m,) and radius of the largest ball inside {x : A x <= b} (one LP, HiGHS).

    Raises:
        InfeasibleError: the set is empty; UnboundedError: the radius is unbounded.
    """
    from scipy.optimize import linprog

    Am, bv = _hrep(A, b)
    p, m = Am.shape
    nrm = np.linalg.norm(Am, axis=1)
    res = linprog(
        np.r_[np.zeros(m), -1.0],
        A_ub=np.hstack([Am, nrm[:, None]]),
        b_ub=bv,
        bounds=[(None, None)] * m + [(0.0, None)],
        method="highs",
    )
    if res.status == 2:
        raise InfeasibleError("A, b", "the set {A x <= b} is empty")
    if res.status == 3:
        raise UnboundedError("A, b", "the set {A x <= b} contains arbitrarily large balls")
    if res.status != 0:  # pragma: no cover - HiGHS numerical failure
        raise InfeasibleError("A, b", f"Chebyshev LP failed: {res.message}")
    return np.asarray(res.x[:m], dtype=float), float(res.x[m])


def _hrep(A: Any, b: Any) -> tuple[FloatArray, FloatArray]:
    Am = as_array(A, "A", ndim=2)
    bv = as_vector(b, "b", Am.shape[0])
    return Am, bv


def minimal_hrep(A: Any, b: Any) -> tuple[FloatArray, FloatArray]:
    """An irredundant {x : A' x <= b'} equal to {x : A x <= b}, rows normalised to unit norm.

    Row i is redundant when max a_iᵀx subject to the other kept rows does not exceed b_i (one
    HiGHS LP per row). Duplicate rows are merged first; zero rows with b_i >= 0 are dropped.

    Raises:
        InfeasibleError: the set is empty (a zero row with b_i < 0, or infeasible LPs).
    """
    from scipy.optimize import linprog

    Am, bv = _hrep(A, b)
    nrm = np.linalg.norm(Am, axis=1)
    zero = nrm <= 1e-14 * max(1.0, float(nrm.max(initial=0.0)))
    if np.any(bv[zero] < 0):
        raise InfeasibleError("b", "a zero row of A with b_i < 0: the set is empty")
    A1, b1 = Am[~zero] / nrm[~zero, None], bv[~zero] / nrm[~zero]
    _, idx = np.unique(np.round(np.hstack([A1, b1[:, None]]) / 1e-10), axis=0, return_index=True)
    A1, b1 = A1[np.sort(idx)], b1[np.sort(idx)]
    keep = np.ones(A1.shape[0], dtype=bool)
    m = A1.shape[1]
    for i in range(A1.shape[0]):
        keep[i] = False
        others = keep.copy()
        # bound the LP by the row itself relaxed by 1: finite optimum, tells whether it binds
        Ai = np.vstack([A1[others], A1[i]])
        bi = np.concatenate([b1[others], [b1[i] + 1.0]])
        res = linprog(-A1[i], A_ub=Ai, b_ub=bi, bounds=[(None, None)] * m, method="highs")
        if res.status == 2:
            raise InfeasibleError("A, b", "the set {A x <= b} is empty")
        if res.status == 3 or (res.status == 0 and -res.fun > b1[i] + 1e-9 * (1 + abs(b1[i]))):
            keep[i] = True
    return A1[keep], b1[keep]


def intersection(P: Polytope, Q: Polytope) -> Polytope:
    """P ∩ Q (both :class:`Polytope` s of the same dimension).

    Raises:
        InfeasibleError: the intersection is empty or has no interior (touching sets).
    """
    from scipy.spatial import HalfspaceIntersection

    if P.dim != Q.dim:
        raise InvalidInputError("Q", f"a polytope of dimension {P.dim}, got {Q.dim}")
    A = np.vstack([P.A, Q.A])
    b = np.concatenate([P.b, Q.b])
    c, r = chebyshev_ball(A, b)
    scale = 1.0 + float(np.abs(b).max())
    if r <= 1e-9 * scale:
        raise InfeasibleError("Q", "the intersection has no interior (the polytopes only touch)")
    if P.dim == 1:
        lo = float(np.max(-b[A[:, 0] < 0] / -A[A[:, 0] < 0, 0]))
        hi = float(np.min(b[A[:, 0] > 0] / A[A[:, 0] > 0, 0]))
        return hull(np.array([[lo], [hi]]))
    hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), c)
    return hull(hs.intersections)


def section(P: Polytope, keep: Any) -> Polytope:
    """The section of P through the origin along the coordinates ``keep`` (the others zero):
    {y : A[:, keep] y <= b}, e.g. the (fx, fy) section at zero moment of a planar wrench set.

    Raises:
        InfeasibleError: the section is empty or has no interior.
    """
    from scipy.spatial import HalfspaceIntersection

    idx = [int(i) for i in keep]
    if len(idx) < 1 or len(set(idx)) != len(idx) or not all(0 <= i < P.dim for i in idx):
        raise InvalidInputError("keep", f"distinct coordinates in 0..{P.dim - 1}", keep)
    A, b = P.A[:, idx], P.b
    c, r = chebyshev_ball(A, b)
    if r <= 1e-9 * (1.0 + float(np.abs(b).max())):
        raise InfeasibleError("keep", "the section has no interior")
    if len(idx) == 1:
        return hull(np.array([[c[0] - _reach(A, b, c, -1.0)], [c[0] + _reach(A, b, c, 1.0)]]))
    return hull(HalfspaceIntersection(np.hstack([A, -b[:, None]]), c).intersections)


def _reach(A: FloatArray, b: FloatArray, c: FloatArray, sign: float) -> float:
    a = sign * A[:, 0]
    pos = a > 0
    return float(np.min((b[pos] - A[pos] @ c) / a[pos]))


__all__ = [
    "Polytope",
    "chebyshev_ball",
    "hull",
    "intersection",
    "minimal_hrep",
    "minkowski_sum",
    "section",
]
