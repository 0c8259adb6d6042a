"""Exact force-polytope vertices against qhull, H-rep, support and containment."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError
from da3c_opt.geometry import force_polytope, wfme, wfme_matrix
from da3c_opt.robots import load

from conftest import random_problem


def qhull_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Independent vertex set: halfspace intersection (qhull) around the interior point 0."""
    hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), np.zeros(A.shape[1]))
    pts = hs.intersections
    hull = ConvexHull(pts)
    return pts[hull.vertices]


def same_point_sets(P: np.ndarray, Q: np.ndarray, tol: float) -> bool:
    if P.shape != Q.shape:
        return False
    d = np.max(np.abs(P[:, None, :] - Q[None, :, :]), axis=2)
    return bool(np.all(d.min(axis=1) <= tol) and np.all(d.min(axis=0) <= tol))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    m=st.sampled_from([2, 3, 6]),
    extra=st.integers(0, 3),
)
def test_vertices_equal_qhull(seed, m, extra):
    rng = np.random.default_rng(seed)
    n = m + extra if m < 6 else m + min(extra, 2)
    J, tau, bias = random_problem(rng, m, n)
    P = force_polytope(J, tau, bias)
    V = P.vertices
    try:
        W = qhull_vertices(P.A, P.b)
    except QhullError:  # qhull gives up on some nearly degenerate sets: cddlib is the reference
        W = cdd_vertices(P.A, P.b)
    scale = max(1.0, np.abs(W).max())
    assert same_point_sets(V, W, 1e-6 * scale), (V.shape, W.shape)
    # every vertex satisfies the torque limits, and at least m of them are active
    tau_v = V @ J + bias
    assert np.all(tau_v <= tau + 1e-8) and np.all(tau_v >= -tau - 1e-8)
    active = (np.abs(tau_v - tau) < 1e-7) | (np.abs(tau_v + tau) < 1e-7)
    assert np.all(active.sum(axis=1) >= m)


@pytest.mark.parametrize("name", ["panda", "iiwa14", "planar4_a", "mobile_manipulator"])
def test_robot_polytope_with_gravity_and_motion(name):
    r = load(name)
    rng = np.random.default_rng(3)
    q = r.q_home
    dq = 0.3 * rng.normal(size=r.n)
    ddq = 0.3 * rng.normal(size=r.n)
    J = r.task_jacobian(q)
    bias = r.bias_torque(q, dq, ddq)
    P = force_polytope(J, r.tau_max, bias)
    assert same_point_sets(P.vertices, qhull_vertices(P.A, P.b), 1e-6 * np.abs(P.vertices).max())


def test_support_and_contains(rng):
    J, tau, bias = random_problem(rng, 3, 7)
    P = force_polytope(J, tau, bias)
    d = rng.normal(size=3)
    val, arg = P.support(d)
    # support = LP optimum (scipy HiGHS, independent)
    from scipy.optimize import linprog

    res = linprog(-d / np.linalg.norm(d), A_ub=P.A, b_ub=P.b, bounds=[(None, None)] * 3)
    assert val == pytest.approx(-res.fun, rel=1e-8)
    assert P.contains(arg, tol=1e-8)
    assert not P.contains(arg * 1.01, tol=1e-8)
    assert P.contains(np.zeros(3))


def test_wfme_inside_polytope_and_axes(rng):
    J, tau, _ = random_problem(rng, 3, 7)
    E = wfme(J, tau)
    np.testing.assert_allclose(E.matrix, np.linalg.inv(J @ np.diag(tau**-2) @ J.T), rtol=1e-10)
    P = force_polytope(J, tau)
    # the WFME is inscribed in the bias-free polytope: every boundary point is feasible
    assert all(P.contains(p, tol=1e-9) for p in E.boundary(24))
    for k in range(3):
        v = E.directions[:, k] * E.axes[k]
        assert v @ np.linalg.solve(E.matrix, v) == pytest.approx(1.0)


def test_bad_inputs(rng):
    J, tau, bias = random_problem(rng, 3, 7)
    with pytest.raises(InvalidInputError, match="J"):
        force_polytope(J[:, :, None], tau)
    with pytest.raises(InvalidInputError, match="tau_max"):
        force_polytope(J, -tau)
    with pytest.raises(InvalidInputError, match="tau_max"):
        force_polytope(J, tau[:5])
    with pytest.raises(InvalidInputError, match="bias"):
        force_polytope(J, tau, np.full(7, np.nan))
    with pytest.raises(InvalidInputError, match="tau_min"):
        force_polytope(J, tau, tau_min=tau)
    J2 = J.copy()
    J2[2] = J2[0] + J2[1]
    with pytest.raises(UnboundedError, match="rank"):
        force_polytope(J2, tau)
    with pytest.raises(UnboundedError):
        wfme_matrix(J2, tau)
    # bias beyond the limits on a joint whose torque cannot be changed by any force: empty
    Jz = J.copy()
    Jz[:, 0] = 0.0
    b = np.zeros(7)
    b[0] = 2 * tau[0]
    with pytest.raises(InfeasibleError, match="bias"):
        force_polytope(Jz, tau, b)


def cdd_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Independent vertex set by the double-description method (cddlib, exact pivoting)."""
    cdd = pytest.importorskip("cdd")
    mat = cdd.Matrix(np.hstack([b[:, None], -A]).tolist(), number_type="float")
    mat.rep_type = cdd.RepType.INEQUALITY
    gen = np.array(cdd.Polyhedron(mat).get_generators(), dtype=float)
    assert np.all(gen[:, 0] == 1.0)  # bounded: vertices only, no rays
    return gen[:, 1:]


@pytest.mark.parametrize("m, n", [(2, 4), (3, 7), (6, 7), (6, 9)])
def test_vertices_equal_cdd(m, n):
    rng = np.random.default_rng(100 + 10 * m + n)
    for _ in range(5):
        J, tau, bias = random_problem(rng, m, n)
        P = force_polytope(J, tau, bias)
        W = cdd_vertices(P.A, P.b)
        assert same_point_sets(P.vertices, W, 1e-6 * max(1.0, np.abs(W).max()))


# ------------------------------------------------------------------ degenerate polytopes


def _degenerate_problem(seed: int, m: int, n: int, kind: str):
    """A random problem with coinciding torque constraints: a joint copying another (same
    column, limits and bias), a positively scaled copy, a sign-flipped copy, or a zero column.
    Vertices then lie on more than m active constraints and several active sets produce them."""
    rng = np.random.default_rng(seed)
    J, tau, bias = random_problem(rng, m, n)
    j, k = 0, n - 1
    if kind == "copy":
        J[:, k], tau[k], bias[k] = J[:, j], tau[j], bias[j]
    elif kind == "scaled":
        c = rng.uniform(0.2, 5.0)
        J[:, k], tau[k], bias[k] = c * J[:, j], c * tau[j], c * bias[j]
    elif kind == "flipped":
        J[:, k], tau[k], bias[k] = -J[:, j], tau[j], -bias[j]
    else:  # zero column: joint k carries no force; keep rank(J) = m with the others
        J[:, k] = 0.0
    return J, tau, bias


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    m=st.sampled_from([2, 3, 6]),
    kind=st.sampled_from(["copy", "scaled", "flipped", "zero"]),
)
def test_degenerate_vertices_equal_qhull_and_cdd(seed, m, kind):
    n = m + 2
    J, tau, bias = _degenerate_problem(seed, m, n, kind)
    P = force_polytope(J, tau, bias)
    V = P.vertices
    scale = max(1.0, np.abs(V).max())
    # no vertex twice (the enumeration meets each degenerate vertex from several active sets)
    d = np.max(np.abs(V[:, None, :] - V[None, :, :]), axis=2) + np.eye(len(V)) * 1e300
    assert d.min() > 1e-6 * scale
    assert same_point_sets(V, cdd_vertices(P.A, P.b), 1e-6 * scale)
    try:
        W = qhull_vertices(P.A, P.b)
    except QhullError:  # qhull gives up on some degenerate sets ("wide merge"): cdd decided
        return
    assert same_point_sets(V, W, 1e-6 * scale)


def test_degenerate_copy_has_duplicate_candidates():
    """The copied joint really makes the enumeration meet vertices twice (so the dedupe is
    exercised): without it the candidate list holds repeated rows."""
    from da3c_opt.geometry.polytopes import _close_pairs

    J, tau, bias = _degenerate_problem(7, 3, 5, "copy")
    P = force_polytope(J, tau, bias)
    m, n = J.shape
    # all feasible active-set solutions before the dedupe, by brute force
    from itertools import combinations, product

    cands = []
    for S in combinations(range(n), m):
        M = J[:, S].T
        if abs(np.linalg.det(M)) < 1e-9:
            continue
        for pat in product((0, 1), repeat=m):
            rhs = np.where(np.array(pat) == 1, tau[list(S)], -tau[list(S)]) - bias[list(S)]
            F = np.linalg.solve(M, rhs)
            t = F @ J + bias
            if np.all(np.abs(t) <= tau + 1e-9):
                cands.append(F)
    C = np.array(cands)
    assert len(C) > len(P.vertices)
    assert _close_pairs(C, 1e-7) is not None


def _naive_dedupe(P: np.ndarray, tol: float) -> np.ndarray:
    """Reference: keep a row iff no earlier row is within tol (inf-norm), all pairs compared."""
    keep = [
        i for i in range(len(P)) if not any(np.max(np.abs(P[i] - P[j])) <= tol for j in range(i))
    ]
    return P[keep]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    k=st.integers(1, 60),
    m=st.integers(1, 6),
    grid=st.sampled_from([0, 2, 5]),
)
def test_dedupe_rows_equals_pairwise(seed, k, m, grid):
    """Exact dedupe against the all-pairs definition, on rows with planted duplicates, ties in
    single coordinates (``grid``: values on a coarse grid) and near-duplicates within tol."""
    from da3c_opt.geometry.polytopes import dedupe_rows

    rng = np.random.default_rng(seed)
    P = rng.normal(size=(k, m))
    if grid:
        P = np.round(P * grid) / grid
    idx = rng.integers(0, k, size=k // 3)
    P = np.vstack([P, P[idx] + rng.uniform(-0.5e-7, 0.5e-7, size=(len(idx), m))])
    P = P[rng.permutation(len(P))]
    np.testing.assert_array_equal(dedupe_rows(P, 1e-7), _naive_dedupe(P, 1e-7))


@pytest.mark.parametrize("m, n", [(3, 7), (6, 7), (6, 9)])
@pytest.mark.parametrize("c", [1e-300, 1e-60, 1e60, 1e300])
def test_vertices_of_extreme_scaled_jacobians(m, n, c):
    """Vertices of c·J are those of J divided by c, for scales whose products of m squared
    row norms over/underflow (both enumeration forms, the rank test too)."""
    rng = np.random.default_rng(7 + m + n)
    J, tau, bias = random_problem(rng, m, n)
    V = force_polytope(J, tau, bias).vertices
    Vc = force_polytope(c * J, tau, bias).vertices
    assert same_point_sets(Vc * c, V, 1e-9 * np.abs(V).max())
