"""Built-in robots: limits as stated, Jacobians and dynamics against finite differences."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.robots import RobotModel, builtin_names, load, planar_arm
from da3c_opt.robots.builtin import panda_urdf_path

NAMES = builtin_names()


def test_builtin_list():
    assert set(NAMES) == {
        "planar4_a",
        "planar4_b",
        "planar4_c",
        "iiwa14",
        "panda",
        "mobile_manipulator",
    }


@pytest.mark.parametrize(
    "name, tau",
    [
        ("planar4_a", [0.8] * 4),
        ("planar4_b", [0.6] * 4),
        ("planar4_c", [0.6] * 4),
        ("iiwa14", [320, 320, 176, 176, 110, 40, 40]),
        ("panda", [87, 87, 87, 87, 12, 12, 12]),
        ("mobile_manipulator", [400, 400, 200, 150, 150, 150, 28, 28, 28]),
    ],
)
def test_stated_limits(name, tau):
    r = load(name)
    np.testing.assert_array_equal(r.tau_max, tau)
    assert r.n == len(tau)
    assert r.task_rows == ((0, 1) if name.startswith("planar") else (0, 1, 2))


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_matches_finite_differences(name):
    r = load(name)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = r.random_configuration(rng)
        J = r.jacobian(q)
        p0 = r.ee_position(q)
        h = 1e-6
        Jfd = np.empty((3, r.n))
        for j in range(r.n):
            e = np.zeros(r.n)
            e[j] = h
            Jfd[:, j] = (r.ee_position(q + e) - r.ee_position(q - e)) / (2 * h)
        np.testing.assert_allclose(J[:3], Jfd, atol=1e-8)
        assert np.all(np.isfinite(p0))


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_derivatives_and_dot(name):
    r = load(name)
    rng = np.random.default_rng(1)
    q = r.random_configuration(rng)
    dq = rng.normal(size=r.n)
    dJ = r.jacobian_derivatives(q)
    h = 1e-6
    for j in range(r.n):
        e = np.zeros(r.n)
        e[j] = h
        fd = (r.jacobian(q + e) - r.jacobian(q - e)) / (2 * h)
        np.testing.assert_allclose(dJ[j], fd, atol=1e-7)
    # dJ/dt = sum_j dJ/dq_j dq_j
    np.testing.assert_allclose(r.jacobian_dot(q, dq), np.einsum("jab,j->ab", dJ, dq), atol=1e-10)


@pytest.mark.parametrize("name", NAMES)
def test_dynamics_consistency(name):
    r = load(name)
    rng = np.random.default_rng(2)
    q = r.random_configuration(rng)
    dq = rng.normal(size=r.n)
    ddq = rng.normal(size=r.n)
    H = r.mass_matrix(q)
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    assert np.linalg.eigvalsh(H)[0] > 0
    bias = r.bias_torque(q, dq, ddq)
    np.testing.assert_allclose(bias, H @ ddq + r.nonlinear_effects(q, dq), atol=1e-9)
    np.testing.assert_allclose(r.bias_torque(q, 0 * dq, 0 * ddq), r.gravity_torque(q), atol=1e-12)
    # forward dynamics inverts the bias
    tau = rng.normal(size=r.n)
    np.testing.assert_allclose(r.bias_torque(q, dq, r.forward_dynamics(q, dq, tau)), tau, atol=1e-8)


def test_planar_arm_has_no_gravity_and_reaches():
    r = load("planar4_a")
    q = r.q_home
    np.testing.assert_allclose(r.gravity_torque(q), 0.0, atol=1e-12)
    np.testing.assert_allclose(r.ee_position(np.zeros(4)), [0.9, 0, 0], atol=1e-12)


def test_panda_inertias_match_example_robot_data():
    """The shipped Panda URDF keeps example-robot-data's inertias."""
    import sysconfig

    src = (
        Path(sysconfig.get_paths()["purelib"])
        / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
    )
    if not src.exists():
        pytest.skip("example-robot-data URDF not found")
    ours = {
        ln.get("name"): ln.find("inertial")
        for ln in ET.parse(panda_urdf_path()).getroot().iter("link")
    }
    n_checked = 0
    for ln in ET.parse(src).getroot().iter("link"):
        name = ln.get("name")
        if name not in ours or ln.find("inertial") is None:
            continue
        a, b = ln.find("inertial"), ours[name]
        assert a.find("mass").get("value") == b.find("mass").get("value")
        assert a.find("inertia").attrib == b.find("inertia").attrib
        n_checked += 1
    assert n_checked >= 8


def test_bad_inputs():
    r = load("panda")
    with pytest.raises(InvalidInputError, match="q"):
        r.jacobian(np.zeros(6))
    with pytest.raises(InvalidInputError, match="q"):
        r.jacobian([np.nan] * 7)
    with pytest.raises(UnknownNameError, match="robot"):
        load("nao")
    with pytest.raises(InvalidInputError, match="tau_max"):
        r.with_tau_max([1, 1, 1, 1, 1, 1, -1])
    with pytest.raises(InvalidInputError, match="path"):
        RobotModel.from_urdf("/nonexistent.urdf", "ee")
    with pytest.raises(UnknownNameError, match="ee_frame"):
        RobotModel.from_urdf(panda_urdf_path(), "no_such_frame")
    with pytest.raises(InvalidInputError, match="urdf"):
        RobotModel.from_urdf_text("<robot", "ee")
    with pytest.raises(InvalidInputError, match="lengths"):
        planar_arm([0.3, -0.1], [1, 1], [1, 1])
