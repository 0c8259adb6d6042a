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

from dataclasses import dataclass, field
from functools import cache
from itertools import combinations, product
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_direction, as_positive_vector, as_vector
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError

#: relative tolerance used for rank decisions, feasibility of candidate vertices and deduplication
RTOL = 1e-9


def check_jacobian(J: Any, name: str = "J") -> FloatArray:
    """A finite (m, n) task Jacobian with 1 <= m <= 6."""
    arr = as_array(J, name, ndim=2)
    if not 1 <= arr.shape[0] <= 6:
        raise InvalidInputError(name, f"a (m, n) Jacobian with 1 <= m <= 6, got {arr.shape}", J)
    return arr


def torque_bounds(
    n: int, tau_max: Any, bias: Any = None, tau_min: Any = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validated (tau_lo, tau_hi, bias), each (n,) [N·m]; tau_lo defaults to −tau_max."""
    hi = as_positive_vector(tau_max, "tau_max", n)
    if tau_min is None:
        lo = -hi
    else:
        lo = as_vector(tau_min, "tau_min", n)
        if np.any(lo >= hi):
            raise InvalidInputError("tau_min", "tau_min < tau_max on every joint", tau_min)
    b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
    return lo, hi, b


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


@cache
def _active_sets(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    combos = np.array(list(combinations(range(n), m)), dtype=np.intp).reshape(-1, m)
    patterns = np.array(list(product((0, 1), repeat=m)), dtype=np.intp).reshape(-1, m)
    return combos, patterns


def dedupe_rows(points: FloatArray, tol: float) -> FloatArray:
    """Remove rows within ``tol`` (inf-norm) of an earlier row; keeps the first of each cluster."""
    pts = points
    if pts.shape[0] <= 1:
        return pts
    if pts.shape[0] > 2000:  # coarse pass first to bound the pairwise matrix
        _, idx = np.unique(np.round(pts / tol), axis=0, return_index=True)
        pts = pts[np.sort(idx)]
    close = np.max(np.abs(pts[:, None, :] - pts[None, :, :]), axis=2) <= tol
    # keep row j iff the first row within tol of it is j itself (no earlier near-duplicate)
    return pts[close.argmax(axis=0) == np.arange(pts.shape[0])]


def enumerate_vertices(
    J: FloatArray, lo: FloatArray, hi: FloatArray, bias: FloatArray
) -> FloatArray:
    """Exact vertices (k, m) of {F : lo <= Jᵀ F + bias <= hi} by active-set enumeration.

    Assumes validated inputs, rank(J) = m and a non-empty polytope.
    """
    m, n = J.shape
    combos, patterns = _active_sets(n, m)
    JT = J.T  # (n, m)
    M = JT[combos]  # (C, m, m): rows of Jᵀ of the chosen joints
    # reject (near-)singular choices by the Hadamard ratio |det M| / prod(row norms) in [0, 1],
    # a scale-invariant measure of the rows' linear independence (cheaper than an SVD)
    rown = np.sqrt(np.einsum("cij,cij->ci", M, M)).prod(axis=1)
    det = np.linalg.det(M)
    ok = np.abs(det) > 1e-10 * rown
    combos = combos[ok]
    if combos.shape[0] == 0:
        return np.zeros((0, m))
    # B[c, :, p] = bound pattern p for combo c: lo - bias where the pattern is 0, hi - bias at 1
    B = (lo - bias)[combos][:, :, None] + (hi - lo)[combos][:, :, None] * patterns.T[None]
    F = np.linalg.inv(M[ok]) @ B  # (C, m, P); inv + matmul beats batched solve here
    F = np.transpose(F, (0, 2, 1)).reshape(-1, m)  # (C*P, m)
    tau = F @ J + bias  # (K, n)
    tol = 1e-8 * max(1.0, float(np.abs(hi).max()), float(np.abs(lo).max()))
    feas = (np.abs(tau - 0.5 * (hi + lo)) <= 0.5 * (hi - lo) + tol).all(axis=1)
    V = F[feas]
    fscale = max(1.0, float(np.max(np.abs(V)))) if V.size else 1.0
    return dedupe_rows(V, 1e-7 * fscale)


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
    Jm = check_jacobian(J)
    m, n = Jm.shape
    lo, hi, b = torque_bounds(n, tau_max, bias, tau_min)
    s = np.linalg.svd(Jm, compute_uv=False)
    if s.size < m or s[-1] <= RTOL * max(1.0, s[0]):
        _, _, vt = np.linalg.svd(Jm.T)
        raise UnboundedError(
            "J",
            f"rank(J) < {m}: the polytope is unbounded (a force in the null space of Jᵀ costs no "
            "torque)",
            direction=vt[-1],
        )
    if np.any((b > hi) | (b < lo)):
        # origin infeasible: the polytope may still be non-empty; decide with an LP
        from scipy.optimize import linprog

        res = linprog(
            np.zeros(m),
            A_ub=np.vstack([Jm.T, -Jm.T]),
            b_ub=np.concatenate([hi - b, b - lo]),
            bounds=[(None, None)] * m,
            method="highs",
        )
        if res.status == 2:
            check_bias_feasible(lo, hi, b)
    A = np.vstack([Jm.T, -Jm.T])
    bb = np.concatenate([hi - b, b - lo])
    return ForcePolytope(J=Jm, tau_lo=lo, tau_hi=hi, bias=b, A=A, b=bb)
