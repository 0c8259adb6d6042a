"""A robot's own-arm F_kmax in the runtime (da3c_opt.runtime.own_arm): the generated engine's
closed form, against the capability functions' validating path."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.capability import max_box
from da3c_opt.errors import InfeasibleError
from da3c_opt.runtime.own_arm import OwnArm
from da3c_opt.symbolic.arm_capability import capability_function
from da3c_opt.team.scenario import load_scenario
from da3c_opt.team.setup import build_setup


def _arm(j: int = 0) -> OwnArm:
    sc = load_scenario("e3")
    return OwnArm(build_setup(sc, "aware", duration=0.1), j)


def _cases(arm: OwnArm, n_cases: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Task Jacobians of random postures and biases up to 0.99 τmax (either sign)."""
    rng = np.random.default_rng(seed)
    robot = arm.arms.robots[arm.j]
    out = []
    for _ in range(n_cases):
        q = rng.uniform(-np.pi, np.pi, robot.n)
        J = robot.task_jacobian(q)
        bias = rng.uniform(-0.99, 0.99, robot.n) * robot.tau_max
        out.append((J, bias))
    return out


@pytest.mark.parametrize("j", [0, 1, 2])
def test_f_kmax_equals_the_validating_path(j):
    arm = _arm(j)
    tau_max = arm.arms.robots[j].tau_max
    worst = 0.0
    for J, bias in _cases(arm, 300, seed=j):
        want = arm.arms._capability(J, tau_max, bias)
        got = arm.f_kmax(J, bias)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        worst = max(worst, float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-12))))
    assert worst < 1e-9


def test_cube_aspect_equals_max_box():
    arm = _arm()
    robot = arm.arms.robots[0]
    f = capability_function(robot.n, "cube")
    for J, bias in _cases(arm, 100, seed=7):
        v = np.concatenate([J.ravel(order="F"), bias, robot.tau_max])
        out = f(v).full().ravel()
        assert out[2] == 1.0
        want = max_box(J, robot.tau_max, bias).half_widths
        np.testing.assert_allclose(out[:2], want, rtol=1e-9, atol=1e-12)


def test_infeasible_bias_raises_as_the_validating_path():
    arm = _arm()
    robot = arm.arms.robots[0]
    J = robot.task_jacobian(arm.arms.q[0])
    bias = 0.5 * robot.tau_max
    bias[2] = 1.01 * robot.tau_max[2]
    with pytest.raises(InfeasibleError):
        arm.arms._capability(J, robot.tau_max, bias)
    with pytest.raises(InfeasibleError):
        arm.f_kmax(J, bias)


def test_samples_of_a_run_carry_the_closed_form():
    """OwnArm.at: the sample's F_kmax is the validating path's of the same J and bias."""
    sc = load_scenario("e3")
    setup = build_setup(sc, "aware", duration=0.1)
    arm = OwnArm(setup, 1)
    pose, xdot, dt = setup.plant.pose.copy(), setup.xdot0.copy(), sc.dt
    q = setup.arms.q[1].copy()
    for k in range(20):
        s = arm.at(q, k * dt, pose + k * dt * xdot, xdot, dt)
        want = arm.arms._capability(s.J, s.tau_max, s.bias)
        np.testing.assert_allclose(s.F_kmax, want, rtol=1e-9, atol=1e-12)
        arm.advance(dt)
        q = q + s.dq * dt


def test_compiled_sample_equals_the_python_sample():
    """The compiled sample (one call of generated C) against PlanarArmTeam.sample with the
    closed-form F_kmax, field by field, with the null-space optimisation on (its schedule
    refreshed every period, ramped in), snapshots missed (q̈ over the time since the previous
    one) and slots without a new snapshot (the same sample). The joints move as the plant moves
    them: q ← q + q̇ dt at every slot under the latest command."""
    sc = load_scenario("e3")
    dt = sc.dt
    arms = [
        OwnArm(build_setup(sc, "aware", duration=1.0, optimise=True), 1, compiled=c)
        for c in (False, True)
    ]
    assert arms[0]._fast is None and arms[1]._fast is not None
    setup = build_setup(sc, "aware", duration=1.0)
    pose, xdot = setup.plant.pose.copy(), setup.xdot0.copy()
    q = setup.arms.q[1].copy()
    delivered = {0, 1, 2, 5, 6, 7, 12, *range(13, 60), 64, 65}
    snap = (0.0, q.copy())
    ddq = 0.0
    for k in range(66):
        if k in delivered:
            snap = (k * dt, q.copy())
        t, q_s = snap
        samples = [a.at(q_s, t, pose + t * xdot, xdot, dt) for a in arms]
        for name in ("q", "dq", "ddq", "bias", "J", "F_kmax", "ee_error"):
            np.testing.assert_allclose(
                getattr(samples[1], name), getattr(samples[0], name), rtol=1e-9, atol=1e-10
            )
        ddq = max(ddq, float(np.abs(samples[0].ddq).max()))
        for a in arms:
            a.advance(dt)
        q = q + samples[0].dq * dt
    assert ddq > 0.0


def test_compiled_sample_raises_where_the_python_path_does():
    """τmax 1e-5 of the model's (8e-6 N m): the bias (up to 3e-4 N m) exceeds it, both samples
    raise the validating path's InfeasibleError."""
    sc = load_scenario("e3")
    for compiled in (False, True):
        setup = build_setup(sc, "aware", duration=0.1)
        robot = setup.arms.robots[0]
        robot.tau_max = robot.tau_max * 1e-5
        arm = OwnArm(setup, 0, compiled=compiled)
        q = setup.arms.q[0].copy()
        with pytest.raises(InfeasibleError):
            arm.at(q, sc.dt, setup.plant.pose, setup.xdot0, sc.dt)


def test_plant_moves_a_dead_robots_arm_alike_with_either_sample():
    """PlantArms.follow (a robot the plant does not hear): the compiled sample gives the
    Python sample's q̇ and bias, with slots missed between two follows."""
    from da3c_opt.runtime.own_arm import PlantArms

    sc = load_scenario("e3")
    dt = sc.dt
    setups = [build_setup(sc, "aware", duration=0.5) for _ in range(2)]
    plants = [PlantArms(s, compiled=c) for s, c in zip(setups, (False, True), strict=True)]
    pose, xdot = setups[0].plant.pose.copy(), setups[0].xdot0.copy()
    for k in (1, 2, 3, 7, 8, 9, 10):
        t = k * dt
        for p in plants:
            p.follow(2, t, pose + t * xdot, xdot, dt)
        np.testing.assert_allclose(plants[1].dq[2], plants[0].dq[2], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(plants[1].tau[2], plants[0].tau[2], rtol=1e-9, atol=1e-10)
        for p in plants:
            p.advance(dt)
    assert np.abs(plants[0].tau[2]).max() > 0.0
