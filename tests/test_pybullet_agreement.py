"""One source of truth: the URDF read by pinocchio (RobotModel) and loaded by PyBullet agree on
mass matrix, gravity torque and end-effector Jacobian to 1e-8, for all three E5 robots at random
configurations and with the base placed away from the origin with a yaw."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.bullet.robot import PyBulletRobot  # noqa: E402
from da3c_opt.bullet.world import import_pybullet  # noqa: E402
from da3c_opt.robots import load  # noqa: E402

ROBOTS = ["iiwa14", "panda", "mobile_manipulator"]


@pytest.fixture()
def client():
    p = import_pybullet()
    c = p.connect(p.DIRECT)
    p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
    yield c
    p.disconnect(physicsClientId=c)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("yaw", [0.0, 0.9])
def test_pinocchio_and_pybullet_agree(client, name, yaw):
    robot = load(name)
    pb = PyBulletRobot(client, robot, base_position=(0.4, -0.3, 0.05), base_yaw=yaw)
    R = pb.base_rotation
    rot6 = np.kron(np.eye(2), R)
    rng = np.random.default_rng(7)
    zeros = np.zeros(robot.n)
    for _ in range(5):
        q = robot.random_configuration(rng)
        H_pin = robot.mass_matrix(q)
        H_pb = pb.pybullet_mass_matrix(q)
        assert np.max(np.abs(H_pin - H_pb)) < 1e-8 * max(1.0, np.max(np.abs(H_pin)))
        g_pin = robot.gravity_torque(q)
        g_pb = pb.pybullet_inverse_dynamics(q, zeros, zeros)
        assert np.max(np.abs(g_pin - g_pb)) < 1e-8 * max(1.0, np.max(np.abs(g_pin)))
        J_pin = rot6 @ robot.jacobian(q)  # base frame -> world
        J_pb = pb.pybullet_jacobian(q)
        assert np.max(np.abs(J_pin - J_pb)) < 1e-8
        # and the end-effector point is the same point (PyBullet reports link states in float32
        # precision here: 1e-6 m)
        pb.reset(q)
        pos, _ = pb.ee_world()
        assert np.max(np.abs(pb.to_world(robot.ee_position(q)) - pos)) < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_forward_dynamics_step_matches_pinocchio(client, name):
    """A torque-controlled step in PyBullet (default motors off, damping zero) accelerates the
    joints as pinocchio's ABA predicts: the torque is the only actuation."""
    p = import_pybullet()
    robot = load(name)
    dt = 1e-3
    p.setTimeStep(dt, physicsClientId=client)
    pb = PyBulletRobot(client, robot)
    rng = np.random.default_rng(3)
    q = robot.random_configuration(rng)
    # keep revolute joints away from their limits so that no limit constraint acts
    q = np.clip(q, robot.q_lower + 0.3, robot.q_upper - 0.3)
    dq = rng.uniform(-0.2, 0.2, robot.n)
    tau = robot.gravity_torque(q) + rng.uniform(-1.0, 1.0, robot.n)
    pb.reset(q, dq)
    pb.apply_torques(tau)
    p.stepSimulation(physicsClientId=client)
    st = pb.state()
    ddq_pin = robot.forward_dynamics(q, dq, tau)
    ddq_pb = (st.dq - dq) / dt
    assert np.max(np.abs(ddq_pb - ddq_pin)) < 1e-6 * max(1.0, np.max(np.abs(ddq_pin)))


def test_urdf_that_does_not_load_is_named(client, tmp_path):
    from da3c_opt.errors import InvalidInputError

    broken = load("panda")
    broken.urdf_path = tmp_path / "does_not_exist.urdf"
    with pytest.raises(InvalidInputError, match="urdf"):
        PyBulletRobot(client, broken)
    garbled = tmp_path / "garbled.urdf"
    garbled.write_text("<robot name='x'><link name='a'></robot>")
    broken.urdf_path = garbled
    with pytest.raises(InvalidInputError, match="urdf"):
        PyBulletRobot(client, broken)


def test_not_a_robot_model_is_named(client):
    from da3c_opt.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="robot"):
        PyBulletRobot(client, "iiwa14")  # type: ignore[arg-type]
