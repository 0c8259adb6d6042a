"""Null-space force-manipulability tracking, velocity law (eqn:null_space_geometry_tracking).

Ground truth: finite differences of the affine-invariant distance along the step, the null-space
property J q̇_N = 0, the task equation J q̇ = ẋ, and the directional capability from the closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.capability import max_force_along
from da3c_opt.errors import Da3cError, InvalidInputError, UnknownNameError
from da3c_opt.geometry.ellipsoids import wfme_matrix
from da3c_opt.geometry.spd import distance
from da3c_opt.geometry.task_ellipsoid import nominal_task_ellipsoid
from da3c_opt.linalg import damped_pinv
from da3c_opt.manipulability.tracking import (
    nullspace_tracking_velocity,
    scale_target,
    tracking_terms,
    tracking_velocity_step,
)
from da3c_opt.robots import load

U = np.array([-0.1, -0.2]) / np.linalg.norm([-0.1, -0.2])


def _shape_distance(robot, q, Mt, rows=None):
    M = wfme_matrix(robot.task_jacobian(q, rows), robot.tau_max, damping=1e-4)
    return distance(M, scale_target(Mt, M))


def _random_q(robot, rng):
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -np.pi)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, np.pi)
    return robot.q_home + 0.3 * rng.uniform(-1, 1, robot.n) * np.minimum(hi - lo, 2.0)


@pytest.mark.parametrize("name", ["planar4_a", "iiwa14", "panda"])
def test_metric_identity_matches_finite_difference_of_distance(name):
    """vᵀ 𝒥 q̇ = −½ d/dt δ²(M^f, M_t) (affine metric, target scale held fixed): central FD."""
    robot = load(name)
    rng = np.random.default_rng(1)
    m = robot.m
    Ft = np.ones(m)
    Mt = nominal_task_ellipsoid(Ft, 0.4, m)
    for _ in range(3):
        q = _random_q(robot, rng)
        terms = tracking_terms(robot, q, Mt, damping=0.0, scale="volume", wfme_damping=0.0)
        dq = rng.normal(size=robot.n)
        h = 1e-6
        target = terms.M_target  # hold the scaled target fixed

        def d2(qq, target=target):
            M = wfme_matrix(robot.task_jacobian(qq), robot.tau_max)
            return distance(M, target) ** 2

        fd = (d2(q + h * dq) - d2(q - h * dq)) / (2 * h)
        pred = -2.0 * terms.error @ (terms.manip_jacobian @ dq)
        assert pred == pytest.approx(fd, rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("name", ["planar4_a", "iiwa14"])
@pytest.mark.parametrize("projection", ["projected", "paper"])
def test_null_step_is_in_null_space_and_descends(name, projection):
    robot = load(name)
    rng = np.random.default_rng(2)
    m = robot.m
    Mt = nominal_task_ellipsoid(np.ones(m), 0.3, m)
    for _ in range(3):
        q = _random_q(robot, rng)
        st = tracking_velocity_step(
            robot, q, np.zeros(m), Mt, 1.0, damping=0.0, projection=projection
        )
        J = robot.task_jacobian(q)
        assert np.linalg.norm(J @ st.dq_null) < 1e-9 * max(1.0, np.linalg.norm(st.dq_null))
        if projection == "projected":
            # guaranteed first-order descent of the (shape) distance
            h = 1e-4 / max(1.0, np.linalg.norm(st.dq))
            assert _shape_distance(robot, q + h * st.dq, Mt) < st.distance


def test_primary_task_is_met():
    robot = load("iiwa14")
    q = robot.q_home + 0.1
    xd = np.array([0.05, -0.02, 0.03])
    Mt = nominal_task_ellipsoid([1.0, 0.0, 0.0], 0.5, 3)
    dq = nullspace_tracking_velocity(robot, q, xd, Mt, 2.0, damping=0.0)
    assert np.allclose(robot.task_jacobian(q) @ dq, xd, atol=1e-10)
    st = tracking_velocity_step(robot, q, xd, Mt, 2.0, damping=1e-3)
    assert st.task_residual < 1e-4 * np.linalg.norm(xd)  # damping error only


def _e1_arm_run(gain, steps=400, dt=0.002):
    """Arm A of E1 holding a fixed point (ẋ = drift feedback only) for steps·dt seconds."""
    robot = load("planar4_a")
    q = np.array([-1.1344, -0.9, -0.7, -0.6])
    x0 = robot.ee_position(q)[:2]
    Mt = nominal_task_ellipsoid(U, 0.3, 2)
    dists, errs = [], []
    for _ in range(steps):
        e = x0 - robot.ee_position(q)[:2]
        errs.append(np.linalg.norm(e))
        st = tracking_velocity_step(robot, q, 0.5 / dt * e, Mt, gain)
        dists.append(st.distance)
        q = q + dt * st.dq
    return robot, q, np.array(dists), np.array(errs)


def test_distance_decreases_and_capability_grows():
    robot, q, d, err = _e1_arm_run(3.0)
    q0 = np.array([-1.1344, -0.9, -0.7, -0.6])
    assert d[-1] < 0.5 * d[0]
    assert np.all(np.diff(d) < 1e-6)  # monotone up to the drift feedback's O(dt²) wiggle
    assert err.max() < 1e-4
    cap0 = max_force_along(robot.task_jacobian(q0), robot.tau_max, U).magnitude
    cap1 = max_force_along(robot.task_jacobian(q), robot.tau_max, U).magnitude
    assert cap1 > 1.2 * cap0


def test_zero_gain_is_plain_pseudo_inverse():
    robot = load("panda")
    q = robot.q_home
    xd = np.array([0.1, 0.0, -0.05])
    dq = nullspace_tracking_velocity(robot, q, xd, np.eye(3), 0.0, damping=1e-3)
    assert np.allclose(dq, damped_pinv(robot.task_jacobian(q), 1e-3) @ xd, atol=1e-12)


def test_singular_jacobian_gives_finite_step():
    robot = load("planar4_a")
    q = np.zeros(4)  # stretched: J rank 1 in the plane
    Mt = nominal_task_ellipsoid(U, 0.3, 2)
    st = tracking_velocity_step(robot, q, np.array([0.1, 0.0]), Mt, 1.0)
    assert np.all(np.isfinite(st.dq)) and np.isfinite(st.distance)


def test_scale_target():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    M = A @ A.T + 0.1 * np.eye(3)
    Mt = nominal_task_ellipsoid([1.0, 2.0, 3.0], 0.5, 3)
    Sv = scale_target(Mt, M, "volume")
    assert np.linalg.det(Sv) == pytest.approx(np.linalg.det(M), rel=1e-10)
    assert np.allclose(Sv / Sv[0, 0], Mt / Mt[0, 0])
    Sf = scale_target(Mt, M, 7.0)
    assert np.sqrt(np.linalg.eigvalsh(Sf)[-1]) == pytest.approx(7.0)
    assert np.allclose(scale_target(Mt, M, "none"), Mt)
    with pytest.raises(UnknownNameError):
        scale_target(Mt, M, "area")
    with pytest.raises(InvalidInputError):
        scale_target(Mt, M, -1.0)


def test_force_scale_grows_volume_too():
    """scale=F demands a force: the tracked WFME moves toward a 10 N long axis."""
    robot = load("planar4_a")
    q = np.array([-1.1344, -0.9, -0.7, -0.6])
    Mt = nominal_task_ellipsoid(U, 0.3, 2)
    terms = tracking_terms(robot, q, Mt, scale=10.0)
    assert np.sqrt(np.linalg.eigvalsh(terms.M_target)[-1]) == pytest.approx(10.0)


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"gain": -1.0}, "gain"),
        ({"gain": [1.0, 2.0]}, "gain"),
        ({"M_target": np.eye(3)}, "M_target"),
        ({"M_target": np.array([[1.0, 2.0], [2.0, 1.0]])}, "M_target"),
        ({"M_target": np.array([[1.0, 0.5], [0.0, 1.0]])}, "M_target"),
        ({"xdot_task": np.zeros(3)}, "xdot_task"),
        ({"q": np.zeros(3)}, "q"),
        ({"q": np.array([0.0, np.nan, 0.0, 0.0])}, "q"),
        ({"damping": -1.0}, "damping"),
    ],
)
def test_bad_input_names_the_argument(kwargs, argument):
    robot = load("planar4_a")
    args = {
        "q": robot.q_home,
        "xdot_task": np.zeros(2),
        "M_target": np.eye(2),
        "gain": 1.0,
        "damping": 1e-3,
    }
    args.update(kwargs)
    with pytest.raises(InvalidInputError) as exc:
        nullspace_tracking_velocity(robot, **args)
    assert exc.value.argument == argument


def test_unknown_options():
    robot = load("planar4_a")
    with pytest.raises(UnknownNameError):
        tracking_velocity_step(robot, robot.q_home, np.zeros(2), np.eye(2), 1.0, metric="riemann")
    with pytest.raises(UnknownNameError):
        tracking_velocity_step(robot, robot.q_home, np.zeros(2), np.eye(2), 1.0, projection="x")
    with pytest.raises(Da3cError):
        nullspace_tracking_velocity("planar4_a", robot.q_home, np.zeros(2), np.eye(2), 1.0)


@pytest.mark.parametrize("metric", ["affine", "euclidean"])
def test_reported_distance_is_the_spd_distance(metric):
    robot = load("panda")
    Mt = nominal_task_ellipsoid([0.0, 1.0, 1.0], 0.4, 3)
    terms = tracking_terms(robot, robot.q_home, Mt, metric=metric)
    assert terms.distance == pytest.approx(distance(terms.M, terms.M_target), rel=1e-10)
    assert np.allclose(terms.M, wfme_matrix(terms.J, robot.tau_max, damping=1e-4))
