"""The pieces of E5's compiled motion step (:mod:`da3c_opt.symbolic.e5_step`): the symbolic
chains of the three E5 robots against pinocchio, and the ``motion`` option's checks.

The compiled step itself is checked against the validated path in ``tests/test_e5_fast.py``."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.errors import InvalidInputError, UnknownNameError  # noqa: E402
from da3c_opt.experiments.e5 import E5Config, run_e5  # noqa: E402
from da3c_opt.robots import load  # noqa: E402

E5_ROBOTS = ("iiwa14", "panda", "mobile_manipulator")


@pytest.mark.parametrize("name", E5_ROBOTS)
def test_symbolic_rnea_and_kinematics_match_pinocchio(name):
    """H q̈ + C q̇ + G, the end-effector position and its translation Jacobian of every E5 robot
    (revolute and prismatic joints) equal pinocchio's on random states."""
    import casadi as ca

    from da3c_opt.symbolic.dynamics import bias_function
    from da3c_opt.symbolic.kinematics import kinematics_function

    robot = load(name)
    rnea = bias_function(robot)
    fk = kinematics_function(robot)
    rng = np.random.default_rng(11)
    n = robot.n
    for _ in range(5):
        q = robot.q_home + 0.5 * rng.standard_normal(n)
        dq, ddq = rng.standard_normal(n), rng.standard_normal(n)
        tau = np.asarray(rnea(q, dq, ddq)).ravel()
        ref = robot.bias_torque(q, dq, ddq)
        assert np.allclose(tau, ref, rtol=1e-12, atol=1e-10), np.max(np.abs(tau - ref))
        pos, _, J = (np.asarray(x) for x in fk(ca.DM(q)))
        assert np.allclose(pos.ravel(), robot.ee_position(q), atol=1e-12)
        assert np.allclose(J[:3], robot.jacobian(q)[:3], atol=1e-12)


def test_motion_option_is_checked():
    cfg = E5Config(duration=0.01)
    with pytest.raises(UnknownNameError, match="engine"):
        run_e5(cfg, engine="fortran")
    with pytest.raises(InvalidInputError, match="engine"):
        run_e5(cfg, engine="generated", validated=True)


def test_delayed_bus_keeps_the_python_controllers():
    """A delayed bus is not covered by the compiled controllers: ``engine="generated"`` says so
    in one note and runs them in Python (the motion laws compiled): the logs of the Python
    engine."""
    from dataclasses import replace

    cfg = replace(E5Config(duration=0.5), bus_delay=0.01, shutdown=("A", 0.1))
    gen = run_e5(cfg, engine="generated")
    py = run_e5(cfg, engine="python")
    assert gen.notes[0] == "controllers in Python: a delayed bus (0.01 s)"
    assert gen.notes[1:] == py.notes
    assert gen.messages == py.messages > 0
    for a, b in zip(gen.robots, py.robots, strict=True):
        assert np.allclose(a.F_measured, b.F_measured, rtol=1e-9, atol=1e-9)
        assert np.allclose(a.F_desired, b.F_desired, rtol=1e-9, atol=1e-9)


def test_team_step_without_plant():
    """``TeamStepLayout(plant=False)`` (E5's compiled controllers): the same outputs and robot
    states as the step with the plant, and the object's pose and velocity carried unchanged."""
    import casadi as ca

    from da3c_opt.symbolic.team_step import TeamStepLayout, build_step

    rng = np.random.default_rng(3)
    kw = {"n_robots": 3, "n_centres": 0, "rbf_input": (0, 1, 2), "rbf_bias": True}
    for aware in (True, False):
        with_plant = build_step(TeamStepLayout(aware=aware, **kw))
        lay = TeamStepLayout(aware=aware, plant=False, **kw)
        without = build_step(lay)
        x = rng.standard_normal(lay.step_state)
        u = rng.standard_normal(lay.n_input)
        p = np.abs(rng.standard_normal(lay.n_param)) + 0.1
        xa, ya = (np.asarray(v).ravel() for v in with_plant(ca.DM(x), ca.DM(u), ca.DM(p)))
        xb, yb = (np.asarray(v).ravel() for v in without(ca.DM(x), ca.DM(u), ca.DM(p)))
        assert np.array_equal(ya, yb) and np.array_equal(xa[6:], xb[6:])
        assert np.array_equal(xb[:6], x[:6])
        assert not np.allclose(xa[:6], x[:6])  # the plant moved the object


def test_compiled_controllers_refuse_a_diverged_force_like_python():
    """With adaptation gains far too high the controllers diverge within a few steps: the
    compiled controllers' guard (floats first, ``check_force`` to raise) stops the run at the
    same step with the same error as the Python controllers."""
    from dataclasses import replace

    from da3c_opt.errors import DivergenceError

    cfg = replace(E5Config(duration=0.05), gamma_x=1e6, gamma_r=1e6)
    messages = []
    for engine in ("python", "generated"):
        with pytest.raises(DivergenceError) as err:
            run_e5(cfg, engine=engine)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "t = 0.004 s" in messages[0]
