"""The one damped pseudo-inverse (against the SVD formula and numpy's pseudo-inverse) and the
one position IK (against forward kinematics, on planar and spatial robots)."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.linalg import damped_pinv
from da3c_opt.robots import load
from da3c_opt.robots.ik import position_ik


def _svd_formula(A: np.ndarray, lam: float) -> np.ndarray:
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    return (Vt.T * (s / (s * s + lam * lam))) @ U.T


@pytest.mark.parametrize("shape", [(2, 4), (3, 7), (3, 9), (6, 7), (6, 3)])
def test_damped_pinv_equals_the_svd_formula(shape):
    """λ > 0: Aᵀ(AAᵀ + λ²I)⁻¹ = V diag(σ/(σ²+λ²)) Uᵀ, also for rank-deficient and tall A."""
    rng = np.random.default_rng(sum(shape))
    for lam in (1e-3, 0.05, 1.0):
        A = rng.normal(size=shape)
        for singular in (False, True):
            if singular:
                A[1] = A[0]  # a singular direction: still finite, still the formula
            got, ref = damped_pinv(A, lam), _svd_formula(A, lam)
            assert np.all(np.isfinite(got))
            # the normal equations lose ≈ log10((σ_max / λ)²) digits against the SVD
            smax = np.linalg.norm(A, 2)
            bound = max(1e-13, 10 * np.finfo(float).eps * (smax / lam) ** 2)
            assert np.abs(got - ref).max() <= bound * np.abs(ref).max(), (lam, singular)


def test_undamped_pinv_is_the_moore_penrose_inverse():
    rng = np.random.default_rng(4)
    for shape in ((3, 7), (6, 7), (7, 3)):
        A = rng.normal(size=shape)
        A[-1] = 2.0 * A[0]  # rank deficient
        np.testing.assert_allclose(damped_pinv(A, 0.0), np.linalg.pinv(A), rtol=1e-9, atol=1e-12)
    assert np.array_equal(damped_pinv(np.zeros((3, 4)), 0.0), np.zeros((4, 3)))


@pytest.mark.parametrize("name, rows", [("planar4_a", (0, 1)), ("iiwa14", (0, 1, 2))])
def test_position_ik_reaches_reachable_targets(name, rows):
    """Targets made by forward kinematics of random configurations are reached (residual as
    reported, checked by forward kinematics); with the null-space pull the damping leaves a
    small residual (λ²/σ² of the pull, ≈ 1e-8 m here)."""
    robot = load(name)
    rng = np.random.default_rng(1)
    r = list(rows)
    for trial in range(5):
        q_goal = robot.q_home + rng.uniform(-0.3, 0.3, robot.n)
        base = rng.normal(size=len(r))
        target = base + robot.ee_position(q_goal)[r]
        q, res = position_ik(
            robot, target, robot.q_home, rows=rows, offset=base, rest_gain=0.05 * (trial % 2)
        )
        fk = np.linalg.norm(target - (base + robot.ee_position(q)[r]))
        assert res == pytest.approx(fk, rel=1e-12, abs=1e-15)
        assert fk < (1e-6 if trial % 2 else 1e-12)


def test_position_ik_reports_an_unreachable_target():
    robot = load("planar4_a")
    far = np.array([10.0, 0.0])  # beyond the arm's reach
    q, res = position_ik(robot, far, robot.q_home, rows=(0, 1), max_iter=50)
    reach = np.linalg.norm(robot.ee_position(q)[:2])
    assert res == pytest.approx(np.linalg.norm(far - robot.ee_position(q)[:2]))
    assert res >= 10.0 - reach - 1e-9 and res > 1.0
    assert np.all(np.isfinite(q))
