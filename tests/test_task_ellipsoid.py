"""Nominal task ellipsoid (eqn:ellipsoid_representation … eqn:nominal_task_ellipsoid)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from da3c_opt.errors import InvalidInputError
from da3c_opt.geometry.task_ellipsoid import (
    nominal_task_ellipsoid,
    nominal_task_ellipsoid_full,
    rotation_from_x,
)


def closed_form(F: np.ndarray, c_f: float) -> np.ndarray:
    """Independent formula: M_t = c_f² I + (1 − c_f²) d dᵀ, d = F/‖F‖."""
    d = F / np.linalg.norm(F)
    return c_f**2 * np.eye(F.size) + (1.0 - c_f**2) * np.outer(d, d)


def check_geometry(F: np.ndarray, c_f: float, dim: int) -> None:
    e = nominal_task_ellipsoid_full(F, c_f, dim)
    R = e.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(dim), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(e.transform @ e.transform.T, e.matrix, atol=1e-14)
    w, V = np.linalg.eigh(e.matrix)
    # semi-axes sqrt(eig): the longest is 1 along F, the others c_f
    np.testing.assert_allclose(np.sqrt(w[-1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(w[:-1]), c_f, atol=1e-12)
    d = F[: min(dim, 3)] / np.linalg.norm(F[: min(dim, 3)])
    full = np.zeros(dim)
    full[: d.size] = d
    # the axis along F has semi-axis 1: M d = d, well posed for every c_f
    np.testing.assert_allclose(e.matrix @ full, full, atol=1e-12)
    if c_f < 1.0 - 1e-6:  # eigh's top eigenvector is defined to ~eps / (1 - c_f²) only
        assert abs(V[: d.size, -1] @ d) == pytest.approx(1.0, abs=1e-10)
    # the ellipsoid's surface point along F is at distance 1 (c_eᵀ M⁻¹ c_e = 1)
    assert full @ np.linalg.solve(e.matrix, full) == pytest.approx(1.0, rel=1e-10)


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from([2, 3]).flatmap(
        lambda n: arrays(np.float64, (n,), elements=st.floats(-10, 10, allow_subnormal=False))
    ),
    st.floats(0.05, 1.0),
)
def test_matches_closed_form(F: np.ndarray, c_f: float) -> None:
    if np.linalg.norm(F) < 1e-6:
        F = F + 1.0
    M = nominal_task_ellipsoid(F, c_f, F.size)
    np.testing.assert_allclose(M, closed_form(F, c_f), atol=1e-12)
    check_geometry(F, c_f, F.size)


@pytest.mark.parametrize(
    "F",
    [
        [1.0, 0.0, 0.0],  # along a_x: u undefined
        [2.5, 0.0, 0.0],
        [-1.0, 0.0, 0.0],  # opposite: φ = π
        [-3.0, 1e-15, 0.0],  # nearly opposite
        [1.0, 1e-15, -1e-15],  # nearly along
        [0.0, 0.0, 1.0],
        [0.0, -1.0, 0.0],
    ],
)
@pytest.mark.parametrize("c_f", [0.2, 0.7, 1.0])
def test_degenerate_directions_3d(F: list[float], c_f: float) -> None:
    Fa = np.array(F)
    np.testing.assert_allclose(nominal_task_ellipsoid(Fa, c_f, 3), closed_form(Fa, c_f), atol=1e-12)
    check_geometry(Fa, c_f, 3)
    R = rotation_from_x(Fa)
    np.testing.assert_allclose(R[:, 0], Fa / np.linalg.norm(Fa), atol=1e-12)


@pytest.mark.parametrize("F", [[1.0, 0.0], [-1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
def test_degenerate_directions_2d(F: list[float]) -> None:
    Fa = np.array(F)
    np.testing.assert_allclose(nominal_task_ellipsoid(Fa, 0.3, 2), closed_form(Fa, 0.3), atol=1e-12)
    check_geometry(Fa, 0.3, 2)


def test_rotation_matches_paper_formula_up_to_sign_convention() -> None:
    # The paper's R_r = E cosφ + (1−cosφ) u uᵀ + u^× sinφ with u = F×a_x maps a_x onto the mirror
    # of F; we rotate by −φ instead (module doc). Check ours against Rodrigues with u' = a_x × F.
    F = np.array([0.3, -0.8, 0.5])
    a_x = np.array([1.0, 0.0, 0.0])
    u = np.cross(a_x, F)
    u /= np.linalg.norm(u)
    phi = np.arccos(F @ a_x / np.linalg.norm(F))
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    R_ref = np.cos(phi) * np.eye(3) + (1 - np.cos(phi)) * np.outer(u, u) + np.sin(phi) * K
    np.testing.assert_allclose(rotation_from_x(F), R_ref, atol=1e-12)
    # as printed (u = F × a_x = −u') the rotation sends a_x away from F
    R_paper = np.cos(phi) * np.eye(3) + (1 - np.cos(phi)) * np.outer(u, u) - np.sin(phi) * K
    assert not np.allclose(R_paper @ a_x, F / np.linalg.norm(F), atol=1e-3)


def test_sphere_for_any_force_including_zero() -> None:
    for dim, F in [(2, [0.0, 0.0]), (3, [0.0, 0.0, 0.0]), (3, [1.0, -2.0, 3.0]), (6, [0.0] * 6)]:
        np.testing.assert_allclose(nominal_task_ellipsoid(F, 1.0, dim), np.eye(dim), atol=1e-12)


def test_six_d_blocks() -> None:
    F = np.array([0.0, 3.0, 4.0])
    M = nominal_task_ellipsoid(F, 0.4, 6)
    np.testing.assert_allclose(M[:3, :3], closed_form(F, 0.4), atol=1e-12)
    np.testing.assert_allclose(M[3:, 3:], 0.16 * np.eye(3), atol=1e-12)  # isotropic moment block
    np.testing.assert_allclose(M[:3, 3:], 0.0)
    check_geometry(np.concatenate([F, np.zeros(3)]), 0.4, 6)
    W = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 2.0])  # wrench with a moment about z
    M6 = nominal_task_ellipsoid(W, 0.5, 6)
    np.testing.assert_allclose(M6[3:, 3:], closed_form(W[3:], 0.5), atol=1e-12)
    np.testing.assert_allclose(M6[:3, :3], closed_form(W[:3], 0.5), atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(M6), sorted([0.25] * 4 + [1.0] * 2), atol=1e-12)


def test_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="^F_t"):
        nominal_task_ellipsoid([0.0, 0.0, 0.0], 0.5, 3)  # no direction
    with pytest.raises(InvalidInputError, match="^F_t"):
        nominal_task_ellipsoid([0.0] * 6, 0.5, 6)
    with pytest.raises(InvalidInputError, match="^F_t"):
        nominal_task_ellipsoid([1.0, 0.0], 0.5, 3)  # wrong size
    with pytest.raises(InvalidInputError, match="^F_t"):
        nominal_task_ellipsoid([1.0, np.nan, 0.0], 0.5, 3)
    with pytest.raises(InvalidInputError, match="^F_t"):
        nominal_task_ellipsoid([1.0, 0.0, 0.0, 0.0], 0.5, 6)
    for c_f in (0.0, -0.1, 1.5, np.nan, True, "x"):
        with pytest.raises(InvalidInputError, match="^c_f"):
            nominal_task_ellipsoid([1.0, 0.0, 0.0], c_f, 3)  # type: ignore[arg-type]
    for dim in (1, 4, 2.0, True):
        with pytest.raises(InvalidInputError, match="^dim"):
            nominal_task_ellipsoid([1.0, 0.0], 0.5, dim)  # type: ignore[arg-type]
