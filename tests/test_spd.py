"""SPD geometry: affine-invariant Log/Exp/distance and Mandel vectorisation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from da3c_opt.errors import InvalidInputError
from da3c_opt.geometry.spd import (
    distance,
    exp_map,
    inner_product,
    log_map,
    mandel,
    mandel_indices,
    unmandel,
)

SIZES = st.sampled_from([2, 3, 6])


def random_spd(rng: np.random.Generator, m: int, cond: float = 1e3) -> np.ndarray:
    """A random SPD matrix with eigenvalues log-uniform in [1/sqrt(cond), sqrt(cond)]."""
    Q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    w = np.exp(rng.uniform(-0.5, 0.5, m) * np.log(cond))
    A = (Q * w) @ Q.T
    return 0.5 * (A + A.T)


def random_sym(rng: np.random.Generator, m: int, scale: float = 1.0) -> np.ndarray:
    X = rng.standard_normal((m, m)) * scale
    return 0.5 * (X + X.T)


spd_case = st.tuples(st.integers(0, 2**32 - 1), SIZES)


@settings(max_examples=40, deadline=None)
@given(spd_case)
def test_exp_log_roundtrip(case: tuple[int, int]) -> None:
    seed, m = case
    rng = np.random.default_rng(seed)
    A, B = random_spd(rng, m), random_spd(rng, m)
    np.testing.assert_allclose(exp_map(A, log_map(A, B)), B, rtol=1e-8, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(spd_case)
def test_log_exp_roundtrip(case: tuple[int, int]) -> None:
    seed, m = case
    rng = np.random.default_rng(seed)
    A = random_spd(rng, m)
    V = random_sym(rng, m) @ A  # keep A^-1/2 V A^-1/2 moderate
    V = 0.5 * (V + V.T) * 0.3
    np.testing.assert_allclose(log_map(A, exp_map(A, V)), V, rtol=1e-7, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(spd_case)
def test_distance_congruence_invariant(case: tuple[int, int]) -> None:
    seed, m = case
    rng = np.random.default_rng(seed)
    A, B = random_spd(rng, m), random_spd(rng, m)
    G = rng.standard_normal((m, m)) + 3.0 * np.eye(m)  # invertible
    d = distance(A, B)
    assert distance(G @ A @ G.T, G @ B @ G.T) == pytest.approx(d, rel=1e-7, abs=1e-9)
    assert distance(B, A) == pytest.approx(d, rel=1e-9, abs=1e-12)  # symmetric


@settings(max_examples=40, deadline=None)
@given(spd_case)
def test_distance_is_norm_of_log_in_base_metric(case: tuple[int, int]) -> None:
    seed, m = case
    rng = np.random.default_rng(seed)
    A, B = random_spd(rng, m), random_spd(rng, m)
    V = log_map(A, B)
    assert np.sqrt(inner_product(A, V, V)) == pytest.approx(distance(A, B), rel=1e-8)


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")
def test_log_map_against_scipy_logm() -> None:
    # independent implementation: scipy's Schur-based logm / sqrtm
    rng = np.random.default_rng(7)
    for m in (2, 3, 6):
        A, B = random_spd(rng, m), random_spd(rng, m)
        s = np.real(sla.sqrtm(A))
        si = np.linalg.inv(s)
        ref = s @ np.real(sla.logm(si @ B @ si)) @ s
        np.testing.assert_allclose(log_map(A, B), ref, rtol=1e-7, atol=1e-9)
        ref_exp = s @ sla.expm(si @ ref @ si) @ s
        np.testing.assert_allclose(exp_map(A, ref), ref_exp, rtol=1e-7, atol=1e-9)


def test_distance_known_values() -> None:
    # d(I, diag(e^a, e^b)) = sqrt(a² + b²); d(A, A) = 0; d(A, cA) = sqrt(m)|log c|
    assert distance(np.eye(2), np.diag([np.e**2, np.e**-1])) == pytest.approx(np.sqrt(5.0))
    rng = np.random.default_rng(1)
    A = random_spd(rng, 3)
    assert distance(A, A) == pytest.approx(0.0, abs=1e-7)
    assert distance(A, 4.0 * A) == pytest.approx(np.sqrt(3.0) * np.log(4.0), rel=1e-9)


def test_geodesic_midpoint_halves_distance() -> None:
    rng = np.random.default_rng(3)
    A, B = random_spd(rng, 3), random_spd(rng, 3)
    mid = exp_map(A, 0.5 * log_map(A, B))
    d = distance(A, B)
    assert distance(A, mid) == pytest.approx(0.5 * d, rel=1e-8)
    assert distance(mid, B) == pytest.approx(0.5 * d, rel=1e-8)


# ----------------------------------------------------------------------------- Mandel
def test_mandel_footnote_2x2() -> None:
    E = np.array([[1.0, 2.0], [2.0, 3.0]])
    np.testing.assert_allclose(mandel(E), [1.0, 3.0, np.sqrt(2.0) * 2.0])


def test_mandel_order_3x3() -> None:
    E = np.array([[11.0, 12.0, 13.0], [12.0, 22.0, 23.0], [13.0, 23.0, 33.0]])
    s = np.sqrt(2.0)
    np.testing.assert_allclose(mandel(E), [11, 22, 33, s * 12, s * 23, s * 13])
    assert mandel_indices(3) == ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))


sym_mats = SIZES.flatmap(
    lambda m: arrays(np.float64, (m, m), elements=st.floats(-1e3, 1e3, allow_subnormal=False))
).map(lambda X: X + X.T)


@settings(max_examples=60, deadline=None)
@given(sym_mats)
def test_mandel_isometry_and_inverse(S: np.ndarray) -> None:
    v = mandel(S)
    assert v.shape == (S.shape[0] * (S.shape[0] + 1) // 2,)
    assert np.linalg.norm(v) == pytest.approx(np.linalg.norm(S, "fro"), rel=1e-12, abs=1e-9)
    np.testing.assert_allclose(unmandel(v), S, rtol=1e-14, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(sym_mats, st.integers(0, 2**32 - 1))
def test_mandel_inner_product_is_trace(S: np.ndarray, seed: int) -> None:
    T = random_sym(np.random.default_rng(seed), S.shape[0])
    assert mandel(S) @ mandel(T) == pytest.approx(np.trace(S @ T), rel=1e-9, abs=1e-7)


def test_mandel_stack() -> None:
    rng = np.random.default_rng(0)
    stack = np.stack([random_sym(rng, 3) for _ in range(4)])
    np.testing.assert_allclose(mandel(stack), np.stack([mandel(X) for X in stack]))


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_name_the_argument() -> None:
    A = np.eye(2)
    not_spd = np.array([[1.0, 0.0], [0.0, -1.0]])
    nonsym = np.array([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(InvalidInputError, match="^X"):
        log_map(A, not_spd)
    with pytest.raises(InvalidInputError, match="^base"):
        log_map(nonsym, A)
    with pytest.raises(InvalidInputError, match="^B"):
        distance(A, np.eye(3))
    with pytest.raises(InvalidInputError, match="^A"):
        distance(np.array([[1.0, np.nan], [np.nan, 1.0]]), A)
    with pytest.raises(InvalidInputError, match="^V"):
        exp_map(A, nonsym)
    with pytest.raises(InvalidInputError, match="^V"):
        exp_map(A, np.eye(2) * 1e4)  # expm would overflow
    with pytest.raises(InvalidInputError, match="^M"):
        mandel(nonsym)
    with pytest.raises(InvalidInputError, match="^M"):
        mandel(np.ones((2, 3)))
    with pytest.raises(InvalidInputError, match="^v"):
        unmandel(np.ones(4))  # 4 is not m(m+1)/2
    with pytest.raises(InvalidInputError, match="^v"):
        unmandel([1.0, np.inf, 0.0])
