"""Position-based admittance controller (robot C of E5): the admittance law against its exact
solution, the force loop against a stiff wall."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control.admittance import AdmittanceController, AdmittanceGains
from da3c_opt.errors import InvalidInputError
from da3c_opt.robots import load


def test_free_motion_follows_the_admittance_law():
    """No contact (F_meas = 0): M v̇ + D v = F_des gives v(t) = F/D (1 − e^{−D t / M}) per axis
    (semi-implicit Euler: (1 − dt D/M)^k), and the commanded joints put the end effector on
    the commanded Cartesian path."""
    robot = load("mobile_manipulator")
    g = AdmittanceGains(mass=2.0, damping=40.0)
    dt = 0.002
    adm = AdmittanceController(robot, g, dt, robot.q_home)
    F = np.array([4.0, -2.0, 1.0])
    x0 = adm.x_cmd.copy()
    n = 200
    for _ in range(n):
        cmd = adm.step(F, np.zeros(3))
    v_exact = F / g.damping * (1.0 - (1.0 - dt * g.damping / g.mass) ** n)
    np.testing.assert_allclose(cmd.v_admittance, v_exact, rtol=1e-10)
    assert np.linalg.norm(cmd.x_cmd - x0) > 0.01
    np.testing.assert_allclose(robot.ee_position(cmd.q_cmd), cmd.x_cmd, atol=2e-4)


def test_force_loop_settles_on_the_desired_force_against_a_wall():
    """Pushing a wall of stiffness k along x: the measured force converges to F_des."""
    robot = load("mobile_manipulator")
    adm = AdmittanceController(robot, AdmittanceGains(), 0.002, robot.q_home)
    x_wall = adm.x_cmd[0]
    k = 5000.0
    F_des = np.array([8.0, 0.0, 0.0])
    F_meas = np.zeros(3)
    for _ in range(1500):
        cmd = adm.step(F_des, F_meas)
        ee = robot.ee_position(cmd.q_cmd)
        F_meas = np.array([k * max(ee[0] - x_wall, 0.0), 0.0, 0.0])
    np.testing.assert_allclose(F_meas, F_des, atol=0.05)


def test_bad_gains_are_named():
    with pytest.raises(InvalidInputError, match="damping"):
        AdmittanceGains(damping=0.0)
    with pytest.raises(InvalidInputError, match="mass"):
        AdmittanceGains(mass=-1.0)
    robot = load("panda")
    adm = AdmittanceController(robot, AdmittanceGains(), 0.002, robot.q_home)
    with pytest.raises(InvalidInputError, match="F_des"):
        adm.step([np.nan, 0.0, 0.0], np.zeros(3))
