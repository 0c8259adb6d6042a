"""µ-modification and control deficiency (Appendix A), box and polytope variants."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from da3c_opt.control.saturation import (
    _project_enum,
    _project_qp,
    clip_box,
    clip_polytope,
    erode_polytope,
    mu_modification_box,
    mu_modification_polytope,
    project_onto_polytope,
)
from da3c_opt.errors import InvalidInputError
from da3c_opt.geometry.polytopes import force_polytope

floats = st.floats(-20.0, 20.0, allow_nan=False)
SETTINGS = settings(max_examples=150, deadline=None)


def sat(x: np.ndarray) -> np.ndarray:
    return np.clip(x, -1.0, 1.0)


@SETTINGS
@given(
    F=st.lists(floats, min_size=1, max_size=6),
    fmax=st.floats(0.1, 10.0),
    frac=st.floats(0.01, 0.99),
    mu=st.floats(0.01, 20.0),
)
def test_piecewise_equals_sat_form(F, fmax, frac, mu):
    F = np.array(F)
    Fm = np.full(F.shape, fmax)
    delta = frac * Fm
    res = mu_modification_box(F, Fm, delta, mu)
    Fd = Fm - delta
    F_bar = (F + mu * Fd * sat(F / Fd)) / (1.0 + mu)  # first line of Appendix A
    dF = Fm * sat(F_bar / Fm) - F  # the control deficiency
    np.testing.assert_allclose(res.F_bar, F_bar, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.deficiency, dF, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.F_applied, F + dF, rtol=1e-12, atol=1e-12)
    # never beyond the limit, and exactly zero deficiency on the axes inside F_max − δ
    assert np.all(np.abs(res.F_applied) <= Fm)
    inside = np.abs(F) <= Fd
    assert np.all(res.deficiency[inside] == 0.0)
    assert np.all(res.F_applied[inside] == F[inside])
    assert res.saturated == bool(np.any(~inside))


def test_zero_deficiency_inside_limits(rng):
    for _ in range(200):
        Fm = rng.uniform(0.2, 5.0, size=2)
        delta = 0.1 * Fm
        F = rng.uniform(-1.0, 1.0, size=2) * (Fm - delta)
        res = mu_modification_box(F, Fm, delta, 1.0)
        assert not res.saturated
        assert np.all(res.deficiency == 0.0)
        assert np.array_equal(res.F_applied, F)


def test_box_known_values():
    # F = 3 > F_max^δ = 0.9: F̄ = (3 + 0.9)/2 = 1.95, applied 1.0, ΔF = −2
    res = mu_modification_box([3.0, -0.95, 0.5], [1.0, 1.0, 1.0], [0.1, 0.1, 0.1], 1.0)
    np.testing.assert_allclose(res.F_bar, [1.95, -0.925, 0.5])
    np.testing.assert_allclose(res.F_applied, [1.0, -0.925, 0.5])
    np.testing.assert_allclose(res.deficiency, [-2.0, 0.025, 0.0])


def test_clip_box_is_agnostic_clipping():
    res = clip_box([3.0, -0.5], [1.0, 1.0])
    np.testing.assert_allclose(res.F_applied, [1.0, -0.5])
    np.testing.assert_allclose(res.F_bar, [3.0, -0.5])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(F=[1.0, 1.0], F_max=[1.0, 0.0], delta=[0.1, 0.1], mu=1.0), "F_max"),
        (dict(F=[1.0, 1.0], F_max=[1.0, 1.0], delta=[1.0, 0.1], mu=1.0), "delta"),
        (dict(F=[1.0, 1.0], F_max=[1.0, 1.0], delta=[0.0, 0.1], mu=1.0), "delta"),
        (dict(F=[1.0, 1.0], F_max=[1.0, 1.0], delta=[0.1, 0.1], mu=0.0), "mu"),
        (dict(F=[1.0, np.nan], F_max=[1.0, 1.0], delta=[0.1, 0.1], mu=1.0), "F"),
        (dict(F=[1.0, 1.0], F_max=[1.0, 1.0, 1.0], delta=[0.1, 0.1], mu=1.0), "F_max"),
    ],
)
def test_box_bad_input(kwargs, name):
    with pytest.raises(InvalidInputError) as info:
        mu_modification_box(**kwargs)
    assert info.value.argument == name


# --------------------------------------------------------------------------- polytope


def qp_projection(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Independent reference: the projection QP solved by CVXPY/Clarabel."""
    y = cp.Variable(A.shape[1])
    cp.Problem(cp.Minimize(cp.sum_squares(y - x)), [A @ y <= b]).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12
    )
    return np.asarray(y.value)


def random_polytope(seed: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = {2: 4, 3: 7}[m]
    J = rng.normal(size=(m, n))
    tau = rng.uniform(0.3, 2.0, size=n)
    bias = rng.uniform(-0.4, 0.4, size=n) * tau
    poly = force_polytope(J, tau, bias)
    return poly.A, poly.b


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.sampled_from([2, 3]), scale=st.floats(0.0, 4.0))
def test_projection_matches_qp(seed, m, scale):
    A, b = random_polytope(seed, m)
    rng = np.random.default_rng(seed + 1)
    x = rng.normal(size=m) * scale * float(np.max(b))
    y = project_onto_polytope(A, b, x)
    assert np.all(A @ y <= b + 1e-9 * (1 + np.max(b)))
    ref = qp_projection(A, b, x)
    # optimal: no farther from x than the interior-point solution, and at the same point
    assert np.linalg.norm(y - x) <= np.linalg.norm(ref - x) + 1e-9 * (1 + np.linalg.norm(x))
    np.testing.assert_allclose(y, ref, atol=1e-5 * (1 + np.linalg.norm(x)))
    # the vectorised enumeration (3-D path) and the Clarabel QP path agree with the 2-D path
    tol = 1e-10 * (1 + np.max(b))
    if np.any(A @ x > b):
        np.testing.assert_allclose(_project_enum(A, b, x, tol), y, atol=1e-9)
        np.testing.assert_allclose(_project_qp(A, b, x), y, atol=1e-6)
    else:
        assert np.array_equal(y, x)


def box_hrep(F_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = F_max.shape[0]
    return np.vstack([np.eye(f), -np.eye(f)]), np.concatenate([F_max, F_max])


@SETTINGS
@given(
    F=st.lists(floats, min_size=2, max_size=3),
    fmax=st.lists(st.floats(0.2, 5.0), min_size=3, max_size=3),
    frac=st.floats(0.05, 0.9),
    mu=st.floats(0.05, 10.0),
)
def test_polytope_variant_reduces_to_box_on_a_box(F, fmax, frac, mu):
    F = np.array(F)
    Fm = np.array(fmax[: F.shape[0]])
    delta = frac * Fm
    A, b = box_hrep(Fm)
    np.testing.assert_allclose(
        erode_polytope(A, b, delta), np.concatenate([Fm, Fm]) - np.concatenate([delta, delta])
    )
    box = mu_modification_box(F, Fm, delta, mu)
    poly = mu_modification_polytope(F, A, b, delta, mu)
    np.testing.assert_allclose(poly.F_bar, box.F_bar, atol=1e-12)
    # the polytope variant keeps a 1e-12 · max b safety margin on the applied force
    np.testing.assert_allclose(poly.F_applied, box.F_applied, atol=1e-11)
    np.testing.assert_allclose(poly.deficiency, box.deficiency, atol=1e-11)
    assert poly.saturated == box.saturated


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.sampled_from([2, 3]), scale=st.floats(0.0, 5.0))
def test_polytope_applied_force_stays_in_polytope(seed, m, scale):
    A, b = random_polytope(seed, m)
    rng = np.random.default_rng(seed + 7)
    # δ small enough for the eroded polytope to contain the origin
    cube = float(np.min(b / np.abs(A).sum(axis=1)))
    delta = np.full(m, 0.2 * cube)
    F = rng.normal(size=m) * scale * float(np.max(b))
    res = mu_modification_polytope(F, A, b, delta, 1.0)
    assert np.all(A @ res.F_applied <= b)  # strictly, no tolerance
    np.testing.assert_allclose(res.F_applied, F + res.deficiency, atol=1e-12)
    bd = b - np.abs(A) @ delta
    if np.all(A @ F <= bd):  # inside the δ-eroded polytope: untouched
        assert np.all(res.deficiency == 0.0)
        assert not res.saturated
    else:
        assert res.saturated
    agn = clip_polytope(F, A, b)
    assert np.all(A @ agn.F_applied <= b)


def test_polytope_delta_too_large():
    A, b = box_hrep(np.array([1.0, 1.0]))
    with pytest.raises(InvalidInputError) as info:
        mu_modification_polytope([2.0, 0.0], A, b, [1.0, 0.1], 1.0)
    assert info.value.argument == "delta"


def test_polytope_bad_hrep():
    with pytest.raises(InvalidInputError) as info:
        project_onto_polytope(np.eye(2), [1.0, -1.0], [0.0, 0.0])
    assert info.value.argument == "polytope.b"
    with pytest.raises(InvalidInputError) as info:
        project_onto_polytope(np.eye(2), [1.0, 1.0], [0.0, 0.0, 0.0])
    assert info.value.argument == "x"


def test_six_dimensional_projection_uses_qp():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(6, 7))
    poly = force_polytope(J, rng.uniform(1, 3, size=7))
    x = rng.normal(size=6) * 10
    y = project_onto_polytope(poly.A, poly.b, x)
    assert np.all(poly.A @ y <= poly.b + 1e-9)
    np.testing.assert_allclose(y, qp_projection(poly.A, poly.b, x), atol=1e-5)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.sampled_from([2, 3]))
def test_polytope_variant_never_exceeds_joint_torque_limits(seed, m):
    """The joint torques of the applied force, recomputed independently as bias + Jᵀ F, stay
    within ±τmax: no rounding overshoot on the faces the force is projected onto."""
    rng = np.random.default_rng(seed)
    n = {2: 4, 3: 7}[m]
    J = rng.normal(size=(m, n))
    tau = rng.uniform(0.3, 2.0, size=n)
    bias = rng.uniform(-0.5, 0.5, size=n) * tau
    poly = force_polytope(J, tau, bias)
    cube = float(np.min(poly.b / np.abs(poly.A).sum(axis=1)))
    for _ in range(20):
        F = rng.normal(size=m) * 10 * cube
        res = mu_modification_polytope(F, poly.A, poly.b, np.full(m, 0.1 * cube), 1.0)
        torque = bias + J.T @ res.F_applied
        assert np.all(np.abs(torque) <= tau)


def test_warm_started_projection_equals_cold(rng):
    """The active-set warm start (3-D) returns the same projection as a cold enumeration along a
    slowly moving point sequence, and stays exactly feasible."""
    from da3c_opt.control.saturation import _project

    for seed in range(5):
        A, b = random_polytope(seed, 3)
        hint: list[tuple[int, ...]] = []
        c = rng.normal(size=3) * 3 * float(np.max(b))
        for k in range(200):
            x = c + 0.5 * float(np.max(b)) * np.array([np.sin(0.05 * k), np.cos(0.03 * k), 0.2])
            warm = _project(A, b, x, hint)
            cold = _project(A, b, x)
            np.testing.assert_allclose(warm, cold, atol=1e-9 * (1 + np.linalg.norm(x)))
            assert np.all(A @ warm <= b)
        assert hint  # the cache was used
