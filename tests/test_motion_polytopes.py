"""Velocity/acceleration polytopes and ellipsoids, and the polytope operations, against
pycapacity, qhull and LPs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from da3c_opt.errors import InfeasibleError
from da3c_opt.geometry import chebyshev_ball, hull, intersection, minimal_hrep, minkowski_sum
from da3c_opt.geometry.motion_polytopes import (
    acceleration_ellipsoid,
    acceleration_polytope,
    velocity_ellipsoid,
    velocity_polytope,
)
from da3c_opt.robots import load

pycapacity = pytest.importorskip("pycapacity.robot")
SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _same_set(V: np.ndarray, W: np.ndarray, tol: float) -> bool:
    D = np.max(np.abs(V[:, None, :] - W[None, :, :]), axis=2)
    return bool(np.all(D.min(axis=1) <= tol) and np.all(D.min(axis=0) <= tol))


def _extreme(V: np.ndarray) -> np.ndarray:
    """The points of V not in the convex hull of the others (one feasibility LP each)."""
    keep = []
    for i in range(V.shape[0]):
        others = np.delete(V, i, axis=0)
        res = linprog(
            np.zeros(others.shape[0]),
            A_eq=np.vstack([others.T, np.ones(others.shape[0])]),
            b_eq=np.r_[V[i], 1.0],
            bounds=[(0, None)] * others.shape[0],
            method="highs",
        )
        keep.append(res.status == 2)
    return V[np.array(keep)]


def _pyc_vertices(P) -> np.ndarray:
    """pycapacity's points reduced to the extreme ones (qhull's list, then an LP check: it
    keeps points on edges and faces of degenerate polytopes)."""
    V = np.asarray(P.vertices, dtype=float).T
    return _extreme(V[ConvexHull(V).vertices])


@SETTINGS
@given(seed=st.integers(0, 10_000), m=st.sampled_from([2, 3]))
def test_velocity_polytope_matches_pycapacity(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(m, 7))
    J = rng.normal(size=(m, n))
    hi = rng.uniform(0.5, 2.0, n)
    lo = -rng.uniform(0.5, 2.0, n)
    ours = velocity_polytope(J, hi, lo)
    ref = _pyc_vertices(pycapacity.velocity_polytope(J, hi[:, None], lo[:, None]))
    assert _same_set(ours.vertices, ref, 1e-8 * (1 + np.abs(ref).max()))
    assert ours.volume == pytest.approx(ConvexHull(ref).volume, rel=1e-9)
    d = rng.normal(size=m)  # support value = LP over the joint box
    lp = linprog(-(J.T @ d), bounds=list(zip(lo, hi, strict=True)), method="highs")
    assert ours.support(d)[0] * np.linalg.norm(d) == pytest.approx(-lp.fun, rel=1e-9)


@SETTINGS
@given(seed=st.integers(0, 10_000))
def test_acceleration_polytope_matches_pycapacity(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m = 5, 3
    J = rng.normal(size=(m, n))
    L = rng.normal(size=(n, n))
    M = L @ L.T + n * np.eye(n)
    hi = rng.uniform(1, 3, n)
    lo = -rng.uniform(1, 3, n)
    b = 0.3 * rng.normal(size=n)
    ours = acceleration_polytope(J, M, hi, bias=b, tau_min=lo)
    pyc = pycapacity.acceleration_polytope(J, M, hi[:, None], lo[:, None], t_bias=b[:, None])
    ref = _pyc_vertices(pyc)
    assert _same_set(ours.vertices, ref, 1e-8 * (1 + np.abs(ref).max()))


def test_ellipsoids_match_pycapacity_on_the_panda() -> None:
    panda = load("panda")
    q = panda.q_home
    J = panda.task_jacobian(q)
    dq = np.full(panda.n, 2.0)
    ours = velocity_ellipsoid(J, dq)
    ref = pycapacity.velocity_ellipsoid(J, dq)
    assert np.allclose(np.sort(ours.axes), np.sort(ref.radii), rtol=1e-10)
    M = panda.mass_matrix(q)
    ours_a = acceleration_ellipsoid(J, M, panda.tau_max)
    ref_a = pycapacity.acceleration_ellipsoid(J, M, panda.tau_max)
    assert np.allclose(np.sort(ours_a.axes), np.sort(ref_a.radii), rtol=1e-8)
    P = velocity_polytope(J, dq)
    rng = np.random.default_rng(0)
    for _ in range(20):  # the ellipsoid (box's inscribed sphere image) sits inside the polytope
        u = rng.normal(size=3)
        assert ours.radius_along(u) <= P.ray_max(u) * (1 + 1e-9) * np.sqrt(panda.n)


@SETTINGS
@given(seed=st.integers(0, 10_000))
def test_minkowski_intersection_minimal_hrep_chebyshev(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P = hull(rng.normal(size=(12, 3)))
    Q = hull(rng.normal(size=(9, 3)) + 0.2)
    S = minkowski_sum(P, Q)
    sums = (P.vertices[:, None] + Q.vertices[None]).reshape(-1, 3)
    assert S.volume == pytest.approx(ConvexHull(sums).volume, rel=1e-9)
    # intersection: empty exactly when scipy's LP finds no common point; else its vertices
    # satisfy both and its volume is at most either's
    A2, b2 = np.vstack([P.A, Q.A]), np.concatenate([P.b, Q.b])
    lp = linprog(np.zeros(3), A_ub=A2, b_ub=b2, bounds=[(None, None)] * 3, method="highs")
    if lp.status == 2:
        with pytest.raises(InfeasibleError):
            intersection(P, Q)
    else:
        inter = intersection(P, Q)
        tol = 1e-9
        assert np.all(P.A @ inter.vertices.T <= P.b[:, None] + tol)
        assert np.all(Q.A @ inter.vertices.T <= Q.b[:, None] + tol)
        assert inter.volume <= min(P.volume, Q.volume) + 1e-12
    # minimal H-rep: adding redundant rows (shifted copies, scaled copies) changes nothing
    A = np.vstack([P.A, P.A[:3] * 2.0, P.A[:2]])
    b = np.concatenate([P.b, P.b[:3] * 2.0 + 0.5, P.b[:2] + 1.0])
    Am, bm = minimal_hrep(A, b)
    assert Am.shape[0] == P.A.shape[0]
    key = lambda A, b: {tuple(np.round(np.r_[a, c], 8)) for a, c in zip(A, b, strict=True)}  # noqa: E731
    assert key(Am, bm) == key(P.A, P.b)
    c, r = chebyshev_ball(P.A, P.b)
    assert np.all(P.A @ c + r <= P.b + 1e-9)  # inside, touching at least one facet
    assert np.min(P.b - P.A @ c) == pytest.approx(r, abs=1e-9)


def test_box_corners_brute_force() -> None:
    J = np.array([[1.0, 0.5, -0.2], [0.0, 1.0, 0.3]])
    P = velocity_polytope(J, [1.0, 2.0, 0.5])
    corners = np.array(list(itertools.product((-1, 1), (-2, 2), (-0.5, 0.5)))) @ J.T
    assert _same_set(P.vertices, corners[ConvexHull(corners).vertices], 1e-12)


@pytest.mark.parametrize("name", ["panda", "iiwa14", "planar4_a"])
def test_builtin_robots_match_pycapacity(name: str) -> None:
    r = load(name)
    q = r.q_home
    J = r.task_jacobian(q)
    dq = np.where(np.isfinite(r.v_max), r.v_max, 2.0)
    ours = velocity_polytope(J, dq)
    ref = _pyc_vertices(pycapacity.velocity_polytope(J, dq[:, None], -dq[:, None]))
    assert _same_set(ours.vertices, ref, 1e-8 * (1 + np.abs(ref).max()))
    M = r.mass_matrix(q)
    g = r.gravity_torque(q)
    acc = acceleration_polytope(J, M, r.tau_max, bias=g)
    pyc = pycapacity.acceleration_polytope(
        J, M, r.tau_max[:, None], -r.tau_max[:, None], t_bias=g[:, None]
    )
    ref_a = _pyc_vertices(pyc)
    assert _same_set(acc.vertices, ref_a, 1e-8 * (1 + np.abs(ref_a).max()))
    assert acc.volume == pytest.approx(ConvexHull(ref_a).volume, rel=1e-9)


def test_hull_drops_points_on_edges_and_faces() -> None:
    cube = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    extra = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.2, -1.0, 0.3]])
    H = hull(np.vstack([cube, extra]))
    assert _same_set(H.vertices, cube, 1e-12)
    assert H.A.shape == (6, 3) and H.volume == pytest.approx(8.0)


def test_section_through_the_origin() -> None:
    from da3c_opt.geometry.polytope_ops import section

    cube = hull(np.array(list(itertools.product((-1.0, 2.0), (-1.0, 1.0), (-3.0, 1.0)))))
    S = section(cube, (0, 1))
    assert S.volume == pytest.approx(3.0 * 2.0)
    octa = hull(np.vstack([np.eye(3), -np.eye(3)]))
    assert section(octa, (0, 2)).volume == pytest.approx(2.0)  # the diamond |x| + |z| <= 1
    assert section(octa, (1,)).volume == pytest.approx(2.0)
