"""Computed-torque control (``eqn:manipulator dynamics``): ground truth from an independent
evaluation of the dynamics, the exact linear error dynamics in PyBullet, and the Jᵀ F term
against an actual external force."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from da3c_opt.control.computed_torque import (
    PAPER_KP,
    PAPER_KV,
    ComputedTorqueController,
    ComputedTorqueGains,
    critically_damped_gains,
)
from da3c_opt.errors import InvalidInputError
from da3c_opt.robots import load


@pytest.mark.parametrize("name", ["iiwa14", "panda"])
def test_torque_equals_independent_dynamics(name):
    robot = load(name)
    ctl = ComputedTorqueController(robot, ComputedTorqueGains.paper())
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = robot.random_configuration(rng)
        dq, q_d, dq_d, ddq_d = (rng.normal(size=robot.n) for _ in range(4))
        F = rng.normal(size=3) * 5
        cmd = ctl.command(q, dq, q_d, dq_d, ddq_d, F)
        a = ddq_d + np.array(PAPER_KP) * (q_d - q) + np.array(PAPER_KV) * (dq_d - dq)
        H = robot.mass_matrix(q)
        expected = H @ a + robot.nonlinear_effects(q, dq) + robot.task_jacobian(q).T @ F
        np.testing.assert_allclose(cmd.tau, expected, atol=1e-9, rtol=1e-9)
        np.testing.assert_allclose(cmd.limit_ratio, np.max(np.abs(expected) / robot.tau_max))


def test_limits_are_reported_not_clipped():
    robot = load("panda")
    ctl = ComputedTorqueController(robot, ComputedTorqueGains.paper())
    q = robot.q_home
    z = np.zeros(robot.n)
    cmd = ctl.command(q, z, q, z, z, np.array([0.0, 0.0, 500.0]))
    assert not cmd.within_limits and cmd.limit_ratio > 1.0
    expected = robot.gravity_torque(q) + robot.task_jacobian(q).T @ np.array([0.0, 0.0, 500.0])
    np.testing.assert_allclose(cmd.tau, expected, atol=1e-9)
    assert ctl.command(q, z, q, z, z).within_limits


def test_bad_gains_are_named():
    with pytest.raises(InvalidInputError, match="kp"):
        ComputedTorqueGains.create([1.0, -1.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="kv"):
        ComputedTorqueGains.create([1.0, 1.0], [0.0, -1.0])
    with pytest.raises(InvalidInputError, match="gains"):
        ComputedTorqueController(load("mobile_manipulator"), ComputedTorqueGains.paper())


pb = pytest.importorskip("pybullet")


def _closed_loop(
    name, gains, duration, e0, dt=1.0 / 500.0, yaw=0.0, force=None, reaction_sign=-1.0
):
    """Run computed torque in PyBullet holding q_d = q0 (optionally with an external force);
    return times and joint errors (steps, n)."""
    from da3c_opt.bullet.robot import PyBulletRobot

    robot = load(name)
    c = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(dt, physicsClientId=c)
        r = PyBulletRobot(c, robot, (0.2, 0.1, 0.0), yaw)
        ctl = ComputedTorqueController(robot, gains)
        q_d = robot.q_home
        z = np.zeros(robot.n)
        r.reset(q_d + e0)
        errs = []
        F_base = None if force is None else r.base_rotation.T @ force
        for _ in range(int(round(duration / dt))):
            st = r.state()
            errs.append(st.q - q_d)
            cmd = ctl.command(st.q, st.dq, q_d, z, z, F_base)
            r.apply_torques(cmd.tau)
            if force is not None:
                r.apply_ee_force(reaction_sign * force)  # environment reaction
            pb.stepSimulation(physicsClientId=c)
        return np.arange(len(errs)) * dt, np.array(errs)
    finally:
        pb.disconnect(physicsClientId=c)


@pytest.mark.parametrize(
    "gains",
    [ComputedTorqueGains.paper(), critically_damped_gains([100.0] * 7)],
    ids=["paper", "cd100"],
)
def test_pybullet_error_dynamics_are_the_designed_linear_ones(gains):
    """The dynamics cancel exactly (same URDF), so each joint error follows ë + K_v ė + K_p e = 0
    in PyBullet: compare with the analytic ODE solution."""
    e0 = np.array([0.05, -0.04, 0.03, 0.05, -0.05, 0.04, 0.03])
    t, errs = _closed_loop("iiwa14", gains, 1.0, e0)
    kp, kv = gains.kp, gains.kv

    def rhs(_t, y):
        e, de = y[:7], y[7:]
        return np.concatenate([de, -kv * de - kp * e])

    sol = solve_ivp(rhs, (0, t[-1]), np.concatenate([e0, np.zeros(7)]), t_eval=t, rtol=1e-10)
    # semi-implicit Euler at 500 Hz against the exact solution: O(dt) phase error
    assert np.max(np.abs(errs - sol.y[:7].T)) < 0.02 * np.max(np.abs(e0))


def test_paper_gains_are_barely_damped():
    """With the paper's K_v an initial error is still above 85 % of its size after 2 s
    (decay exp(-K_v t / 2)); with critically damped K_p = 100 it is gone (< 1 %)."""
    e0 = np.full(7, 0.03)
    _, e_paper = _closed_loop("panda", ComputedTorqueGains.paper(), 2.0, e0)
    _, e_cd = _closed_loop("panda", critically_damped_gains([100.0] * 7), 2.0, e0)
    last_second = slice(-250, None)
    assert np.max(np.abs(e_paper[last_second])) > 0.85 * 0.03
    assert np.max(np.abs(e_cd[last_second])) < 0.01 * 0.03


def test_force_feedforward_balances_the_external_reaction():
    """Commanding F while the environment pushes back with −F at the end effector leaves the
    arm at rest: the Jᵀ F term has the right sign and frame (base rotated by a yaw)."""
    F = np.array([6.0, -4.0, 3.0])
    _, errs = _closed_loop(
        "iiwa14", ComputedTorqueGains.paper(), 0.5, np.zeros(7), yaw=0.8, force=F
    )
    assert np.max(np.abs(errs)) < 1e-5
    _, errs_wrong = _closed_loop(
        "iiwa14", ComputedTorqueGains.paper(), 0.5, np.zeros(7), yaw=0.8, force=F, reaction_sign=1.0
    )
    assert np.max(np.abs(errs_wrong)) > 1e-3


@pytest.mark.parametrize("name", ["iiwa14", "mobile_manipulator"])
def test_command_kernel_equals_command(name):
    """_command (the E5 loop's path, J given by the caller) = command()."""
    robot = load(name)
    ctl = ComputedTorqueController(robot, critically_damped_gains(np.full(robot.n, 9.0)))
    rng = np.random.default_rng(5)
    q, dq, q_d, dq_d, ddq_d = (rng.uniform(-0.5, 0.5, robot.n) for _ in range(5))
    q = q + robot.q_home
    F = rng.normal(size=3)
    ref = ctl.command(q, dq, q_d, dq_d, ddq_d, F)
    J = robot.jacobian(q)[:3]
    got = ctl._command(q, dq, q_d, dq_d, ddq_d, F, J)
    np.testing.assert_allclose(got.tau, ref.tau, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(got.tau_force, ref.tau_force, rtol=1e-13, atol=1e-12)
    assert got.limit_ratio == pytest.approx(ref.limit_ratio, rel=1e-13)
