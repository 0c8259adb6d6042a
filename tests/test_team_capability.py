"""Team wrench polytope and team directional maximum against independent references."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from da3c_opt.capability.team import (
    team_max_box,
    team_max_wrench_along,
    team_wrench_polytope,
)
from da3c_opt.control.object_model import grasp_wrench_map
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnknownNameError
from da3c_opt.geometry import force_polytope

SETTINGS = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _team(seed: int, spatial: bool, k: int = 3):
    rng = np.random.default_rng(seed)
    members, raw = [], []
    for _ in range(k):
        m = 3 if spatial else 2
        n = int(rng.integers(m, m + (2 if spatial else 3)))
        J = rng.normal(size=(m, n))
        tau = rng.uniform(0.5, 2.0, n)
        bias = 0.2 * tau * rng.uniform(-1, 1, n)
        G = grasp_wrench_map(0.4 * rng.normal(size=m), planar=not spatial)
        members.append((force_polytope(J, tau, bias), G))
        raw.append((J, tau, bias, G))
    return members, raw


def _vertex_sets_equal(V: np.ndarray, W: np.ndarray, tol: float) -> bool:
    if V.shape != W.shape:
        return False
    D = np.max(np.abs(V[:, None, :] - W[None, :, :]), axis=2)
    return bool(np.all(D.min(axis=1) <= tol) and np.all(D.min(axis=0) <= tol))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), spatial=st.booleans())
def test_team_polytope_equals_brute_force_sum(seed: int, spatial: bool) -> None:
    members, _ = _team(seed, spatial)
    T = team_wrench_polytope(members)
    sums = np.array([sum(c) for c in itertools.product(*[P.vertices @ G.T for P, G in members])])
    rel = 1e-9
    try:
        h = ConvexHull(sums)  # brute force: every vertex sum, then one hull
    except QhullError:  # nearly degenerate 6-D input: qhull needs Q12 (wide facets allowed)
        h = ConvexHull(sums - sums.mean(axis=0), qhull_options="Qx Q12")
        rel = 1e-5  # wide merges: qhull's own volume is good to ~1e-6 only
    ref = sums[h.vertices]
    scale = 1.0 + np.abs(ref).max()
    assert _vertex_sets_equal(T.vertices, ref, 1e-7 * scale)
    assert T.volume == pytest.approx(h.volume, rel=rel)
    # H-rep: every brute-force point inside, every facet touched by a vertex
    assert np.all(T.A @ sums.T <= T.b[:, None] + 1e-9 * scale)
    assert np.allclose(np.max(T.A @ T.vertices.T, axis=1), T.b, atol=1e-9 * scale)


def _reference_lp(raw, d):
    """max α s.t. Σ G_k F_k = α d, -tau <= J^T F + bias <= tau, written from the torques."""
    sizes = [J.shape[0] for J, *_ in raw]
    nx = sum(sizes) + 1
    rows, rhs = [], []
    c0 = 0
    for (J, tau, bias, _), f in zip(raw, sizes, strict=True):
        blk = np.zeros((J.shape[1], nx))
        blk[:, c0 : c0 + f] = J.T
        rows += [blk, -blk]
        rhs += [tau - bias, tau + bias]
        c0 += f
    A_eq = np.hstack([G for *_, G in raw] + [-d[:, None]])
    c = np.zeros(nx)
    c[-1] = -1.0
    res = linprog(
        c,
        A_ub=np.vstack(rows),
        b_ub=np.concatenate(rhs),
        A_eq=A_eq,
        b_eq=np.zeros(d.size),
        bounds=[(None, None)] * (nx - 1) + [(0, None)],
        method="highs",
    )
    assert res.status == 0
    return -res.fun


@SETTINGS
@given(seed=st.integers(0, 10_000), spatial=st.booleans())
def test_team_max_along_matches_linprog(seed: int, spatial: bool) -> None:
    members, raw = _team(seed, spatial)
    rng = np.random.default_rng(seed + 1)
    d = rng.normal(size=6 if spatial else 3)
    d /= np.linalg.norm(d)
    ref = _reference_lp(raw, d)
    for backend in ("exact", "polytope"):
        r = team_max_wrench_along(members, d, backend=backend)
        assert r.magnitude == pytest.approx(ref, rel=1e-7, abs=1e-9)
        assert np.allclose(sum(r.shares), r.wrench, atol=1e-7 * (1 + ref))
        for (P, _), F in zip(members, r.forces, strict=True):
            assert P.contains(F, tol=1e-7)


@pytest.mark.parametrize(
    ("backend", "solver"), [("cvxpy", "CLARABEL"), ("cvxpy", "HIGHS"), ("casadi", "highs")]
)
def test_team_max_along_solver_backends(backend: str, solver: str) -> None:
    members, raw = _team(3, False)
    d = np.array([0.3, -1.0, 0.2]) / np.linalg.norm([0.3, -1.0, 0.2])
    r = team_max_wrench_along(members, d, backend=backend, solver=solver)
    assert r.magnitude == pytest.approx(_reference_lp(raw, d), rel=1e-6)


def test_closed_form_single_robot_square_grasp() -> None:
    rng = np.random.default_rng(5)
    J = rng.normal(size=(3, 5))
    tau = rng.uniform(1, 2, 5)
    G = np.eye(3) + 0.3 * rng.normal(size=(3, 3))  # a square, invertible map
    members = [(force_polytope(J, tau), G)]
    d = np.array([1.0, 2.0, -0.5])
    a = team_max_wrench_along(members, d, backend="closed_form").magnitude
    assert a == pytest.approx(_reference_lp([(J, tau, np.zeros(5), G)], d / np.linalg.norm(d)))
    with pytest.raises(InvalidInputError, match="closed_form"):
        team_max_wrench_along(members * 2, d, backend="closed_form")


def test_team_box_is_inside_and_tight() -> None:
    members, raw = _team(11, False)
    box = team_max_box(members, weights=[1.0, 1.0, 0.1])
    T = team_wrench_polytope(members)
    corners = np.array(list(itertools.product(*[(-h, h) for h in box.half_widths])))
    assert np.all(T.A @ corners.T <= T.b[:, None] + 1e-9)
    bigger = corners * 1.001
    assert np.any(T.A @ bigger.T > T.b[:, None])


def test_errors() -> None:
    members, _ = _team(1, False)
    with pytest.raises(InvalidInputError, match="members"):
        team_wrench_polytope([])
    with pytest.raises(InvalidInputError, match=r"members\[0\]\[1\]"):
        team_wrench_polytope([(members[0][0], np.eye(3))])
    with pytest.raises(UnknownNameError, match="backend"):
        team_max_wrench_along(members, [1, 0, 0], backend="nope")
    J = np.eye(2)
    far = force_polytope(J, [1.0, 1.0], bias=[0.0, 0.0])
    # a robot whose polytope excludes the zero force: the team cannot hold zero wrench
    shifted = type(far)(far.J, far.tau_lo, far.tau_hi, far.bias, far.A, far.b - 1.5)
    with pytest.raises(InfeasibleError):
        team_max_wrench_along([(shifted, np.eye(2))], [1.0, 0.0])


def test_two_spatial_robots_give_a_5d_set_with_exact_support() -> None:
    """Two point contacts cannot make a moment about the line through them: W is 5-D in 6-D."""
    members, _ = _team(7, True, k=2)
    T = team_wrench_polytope(members)
    assert T.polytope.rank == 5
    assert T.volume == 0.0
    sums = np.array([sum(c) for c in itertools.product(*[P.vertices @ G.T for P, G in members])])
    rng = np.random.default_rng(0)
    for _ in range(50):
        d = rng.normal(size=6)
        assert T.polytope.support(d)[0] == pytest.approx(
            np.max(sums @ d) / np.linalg.norm(d), rel=1e-10
        )
    assert np.all(T.A @ sums.T <= T.b[:, None] + 1e-9)


def test_nearly_degenerate_6d_sum_is_handled() -> None:
    """A case where qhull's default options fail (found by hypothesis): the retry with Q12
    gives the same directional maximum as the LP, and every vertex sum satisfies the H-rep."""
    members, raw = _team(1239, True)
    rng = np.random.default_rng(1240)
    d = rng.normal(size=6)
    d /= np.linalg.norm(d)
    # the polytope backend is this ray test on this set (the backend itself is compared with the
    # LP in test_team_max_along_matches_linprog); the 6-D set is built once
    T = team_wrench_polytope(members)
    assert T.polytope.ray_max(d) == pytest.approx(_reference_lp(raw, d), rel=1e-9)
    sums = np.array([sum(c) for c in itertools.product(*[P.vertices @ G.T for P, G in members])])
    assert np.all(T.A @ sums.T <= T.b[:, None] + 1e-9)
