"""Continuous joints, example-robot-data / pybullet_data robots and frame-name suggestions."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.robots import RobotModel, load
from da3c_opt.robots.external import erd_root

pytestmark = pytest.mark.skipif(erd_root() is None, reason="example-robot-data not installed")


@pytest.fixture(scope="module")
def kinova() -> RobotModel:
    return load("erd:kinova")


def test_kinova_has_continuous_joints_and_one_angle_each(kinova: RobotModel) -> None:
    assert kinova.model.nq == 9 and kinova.n == 6  # three continuous joints: (cos, sin) each
    assert kinova.ee_frame == "j2s6s200_end_effector"
    assert int(np.sum(~np.isfinite(kinova.q_upper))) == 3
    assert np.all(np.isfinite(kinova.q_home))


def test_continuous_jacobian_matches_finite_differences(kinova: RobotModel) -> None:
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-4.0, 4.0, kinova.n)  # beyond ±π on purpose
        J = kinova.jacobian(q)
        p0, R0 = kinova.frame_pose(q)
        for j in range(kinova.n):
            e = np.zeros(kinova.n)
            e[j] = h
            pp, Rp = kinova.frame_pose(q + e)
            pm, Rm = kinova.frame_pose(q - e)
            assert np.allclose((pp - pm) / (2 * h), J[:3, j], atol=1e-8)
            W = (Rp - Rm) / (2 * h) @ R0.T  # skew(ω) for unit joint speed
            assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, j], atol=1e-8)


def test_continuous_angles_are_periodic_and_dynamics_consistent(kinova: RobotModel) -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, kinova.n)
    cont = ~np.isfinite(kinova.q_upper)
    shift = np.where(cont, 2 * np.pi, 0.0)
    assert np.allclose(kinova.ee_position(q + shift), kinova.ee_position(q), atol=1e-12)
    dq, ddq = rng.normal(size=kinova.n), rng.normal(size=kinova.n)
    lhs = kinova.bias_torque(q, dq, ddq)  # RNEA
    rhs = kinova.mass_matrix(q) @ ddq + kinova.nonlinear_effects(q, dq)  # CRBA + NLE
    assert np.allclose(lhs, rhs, atol=1e-10)
    assert np.allclose(kinova.forward_dynamics(q, dq, lhs), ddq, atol=1e-8)


def test_pybullet_and_erd_loaders() -> None:
    iiwa = load("pybullet:kuka_iiwa/model.urdf")
    builtin = load("iiwa14")
    q = builtin.q_home
    assert iiwa.ee_frame == builtin.ee_frame
    assert np.allclose(iiwa.jacobian(q), builtin.jacobian(q), atol=1e-14)
    assert load("erd:ur5_robot").ee_frame == "tool0"
    with pytest.raises(InvalidInputError, match="inside pybullet_data"):
        load("pybullet:../../../etc/x.urdf")
    with pytest.raises(UnknownNameError, match="'kinova'"):
        load("erd:kinvoa")


def test_wrong_frame_names_closest_matches(kinova: RobotModel) -> None:
    with pytest.raises(UnknownNameError, match="closest: \\['j2s6s200_end_effector'") as ei:
        load("erd:kinova", ee_frame="j2s6s200_end_efector")
    assert len(str(ei.value)) < 300
    assert set(ei.value.known) == set(kinova.frame_names)


def test_floating_base_is_refused_with_the_joint_named() -> None:
    urdf = """<robot name="f"><link name="a"/><link name="b"><inertial><mass value="1"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
    <joint name="float" type="floating"><parent link="a"/><child link="b"/></joint></robot>"""
    with pytest.raises(InvalidInputError, match="'float'"):
        RobotModel.from_urdf_text(urdf, "b", [1.0] * 6)


def test_problem_file_with_an_erd_robot_matches_an_lp() -> None:
    from pathlib import Path

    from scipy.optimize import linprog

    from da3c_opt.problems import load as load_problem

    f = Path(__file__).resolve().parents[1] / "problems" / "any_urdf" / "kinova_erd.toml"
    prob = load_problem(f)
    x = prob.build()
    g = x.J.T @ (x.direction / np.linalg.norm(x.direction))
    lp = linprog(
        [-1.0],
        A_ub=np.vstack([g[:, None], -g[:, None]]),
        b_ub=np.concatenate([x.tau_max - x.bias, x.tau_max + x.bias]),
        bounds=[(0, None)],
        method="highs",
    )
    assert prob.solve().magnitude == pytest.approx(-lp.fun, rel=1e-12)
    assert prob.robot_model().ee_frame == "j2s6s200_end_effector"


def test_problem_ee_frame_reaches_an_erd_robot() -> None:
    from da3c_opt.problems import parse_robot_state

    raw = {"robot": "erd:kinova", "ee_frame": "j2s6s200_link_6", "q": [0.0] * 6}
    st = parse_robot_state(raw, "t.toml")
    assert st.model.ee_frame == "j2s6s200_link_6"


def test_chosen_mobile_base_moves_the_fixed_arm_rigidly() -> None:
    tau = [400.0, 400.0, 200.0] + [150.0] * 3 + [28.0] * 3
    mob = load("erd:ur5_robot", base=("x", "y", "yaw"), tau_max=tau)
    arm = load("erd:ur5_robot")
    assert mob.n == arm.n + 3 and mob.joint_names[:3] == ["base_x", "base_y", "base_yaw"]
    rng = np.random.default_rng(4)
    for _ in range(3):
        qa = rng.uniform(-2, 2, arm.n)
        x, y, yaw = rng.uniform(-1, 1, 3)
        q = np.r_[x, y, yaw, qa]
        c, s = np.cos(yaw), np.sin(yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p_ref = Rz @ arm.ee_position(qa) + np.array([x, y, 0.0])
        assert np.allclose(mob.ee_position(q), p_ref, atol=1e-12)
        J = mob.jacobian(q)
        h = 1e-6
        for j in range(mob.n):
            e = np.zeros(mob.n)
            e[j] = h
            fd = (mob.ee_position(q + e) - mob.ee_position(q - e)) / (2 * h)
            assert np.allclose(fd, J[:3, j], atol=1e-8)
        assert np.allclose(mob.gravity_torque(q)[:3], 0.0, atol=1e-9)  # gravity is vertical
    with pytest.raises(InvalidInputError, match="tau_max"):
        load("erd:ur5_robot", base=("x", "y", "yaw"))
    with pytest.raises(InvalidInputError, match="base"):
        load("erd:ur5_robot", base=("x", "x"), tau_max=tau[:8])
