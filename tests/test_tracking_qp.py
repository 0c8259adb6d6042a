"""Null-space tracking QP with joint limits.

Ground truth: the KKT solution of the equality-constrained least squares when no bound is active,
agreement of every installed solver, the joint limits themselves over a closed-loop run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.geometry.task_ellipsoid import nominal_task_ellipsoid
from da3c_opt.manipulability.qp import (
    QP_SOLVERS,
    available_qp_solvers,
    build_tracking_qp,
    nullspace_tracking_qp,
    solve_qp,
    velocity_bounds,
)
from da3c_opt.manipulability.tracking import tracking_velocity_step
from da3c_opt.robots import load

U = np.array([-0.1, -0.2]) / np.linalg.norm([-0.1, -0.2])
Q0 = np.array([-1.1344, -0.9, -0.7, -0.6])  # E1's arm A start
DT = 0.002
MT = nominal_task_ellipsoid(U, 0.3, 2)
RELIABLE = [s for s in available_qp_solvers() if s not in ("qrqp", "qrqp_codegen")]


def _kkt(d):
    n, m = d.P.shape[0], d.A_eq.shape[0]
    K = np.block([[d.P, d.A_eq.T], [d.A_eq, np.zeros((m, m))]])
    return np.linalg.solve(K, np.concatenate([-d.c, d.b_eq]))[:n]


@pytest.mark.parametrize("solver", RELIABLE)
def test_unconstrained_qp_matches_kkt(solver):
    robot = load("iiwa14")
    q = robot.q_home
    xd = np.array([0.05, 0.0, -0.02])
    Mt = nominal_task_ellipsoid([0.0, 0.0, 1.0], 0.5, 3)
    prob = build_tracking_qp(robot, q, xd, Mt, gain=0.5, dt=0.1)
    x_ref = _kkt(prob.data)
    assert np.all(x_ref > prob.data.lb) and np.all(x_ref < prob.data.ub)  # no bound active
    res = nullspace_tracking_qp(robot, q, xd, Mt, 0.5, dt=0.1, solver=solver)
    assert res.status == "optimal"
    assert np.allclose(res.dq, x_ref, atol=1e-6)
    assert res.task_residual < 1e-6
    assert res.active_limits == ()


def test_qp_without_limits_descends_like_the_velocity_law():
    """With no active bound the QP step is the task-priority least-squares step: it lowers the
    shape distance to first order, like the velocity law."""
    robot = load("planar4_a")
    res = nullspace_tracking_qp(robot, Q0, np.zeros(2), MT, 1.0, dt=1.0, damping_weight=1e-6)
    law = tracking_velocity_step(robot, Q0, np.zeros(2), MT, 1.0)
    cos = res.dq @ law.dq / (np.linalg.norm(res.dq) * np.linalg.norm(law.dq))
    assert cos > 0.9


def _limited_robot():
    robot = load("planar4_a")
    lo = np.array([-np.pi, -np.pi, -1.0, -np.pi])  # joint 3 limited at -1 rad
    return dataclasses.replace(robot, q_lower=lo, q_upper=np.full(4, np.pi))


def _run(robot, step, steps=300):
    q = Q0.copy()
    x0 = robot.ee_position(q)[:2]
    qmin, qmax, res_max, statuses = q.copy(), q.copy(), 0.0, set()
    for _ in range(steps):
        xd = 0.5 / DT * (x0 - robot.ee_position(q)[:2])
        dq, residual, status = step(q, xd)
        q = q + DT * dq
        qmin, qmax = np.minimum(qmin, q), np.maximum(qmax, q)
        res_max = max(res_max, residual)
        statuses.add(status)
    return q, qmin, qmax, res_max, statuses


def test_velocity_law_violates_limit_qp_keeps_inside():
    robot = _limited_robot()

    def law(q, xd):
        st = tracking_velocity_step(robot, q, xd, MT, 3.0)
        return st.dq, st.task_residual, "law"

    def qp(q, xd):
        r = nullspace_tracking_qp(robot, q, xd, MT, 3.0, dt=DT, margin=0.02)
        return r.dq, r.task_residual, r.status

    _, qmin_law, _, _, _ = _run(robot, law)
    assert qmin_law[2] < robot.q_lower[2]  # the unconstrained law leaves the joint range
    q, qmin, qmax, res_max, statuses = _run(robot, qp)
    assert np.all(qmin >= robot.q_lower - 1e-9) and np.all(qmax <= robot.q_upper + 1e-9)
    assert qmin[2] >= robot.q_lower[2] + 0.02 - 1e-9  # margin kept
    assert statuses == {"optimal"}
    assert res_max < 1e-6  # primary task met while the limits allow it
    # end effector held (up to the O(dt²) Euler drift the feedback removes)
    assert np.linalg.norm(robot.ee_position(q)[:2] - robot.ee_position(Q0)[:2]) < 1e-5


def test_velocity_limits_respected_and_reported():
    robot = dataclasses.replace(load("planar4_a"), v_max=np.full(4, 0.3))
    res = nullspace_tracking_qp(robot, Q0, np.zeros(2), MT, 50.0, dt=DT)
    assert np.all(np.abs(res.dq) <= 0.3 + 1e-9)
    assert res.active_limits and all(a.kind == "velocity" for a in res.active_limits)
    assert res.task_residual < 1e-6


def test_infeasible_task_is_relaxed_within_limits():
    robot = dataclasses.replace(load("planar4_a"), v_max=np.full(4, 0.05))
    xd = np.array([1.0, 0.0])  # 1 m/s is not reachable with 0.05 rad/s per joint
    res = nullspace_tracking_qp(robot, Q0, xd, MT, 1.0, dt=DT)
    assert res.status == "task_relaxed"
    assert np.all(np.abs(res.dq) <= 0.05 + 1e-9)
    # the relaxed step still moves the end effector as far along xd as the box allows
    J = robot.task_jacobian(Q0)
    assert (J @ res.dq) @ xd > 0


def test_velocity_bounds_margin_and_outside():
    robot = _limited_robot()
    q = Q0.copy()
    q[2] = -0.99  # inside the 0.02 margin band: may not move down, not pushed up
    lb, ub, _, _ = velocity_bounds(robot, q, DT, 0.02)
    assert lb[2] == 0.0 and ub[2] > 0
    q[2] = -1.05  # beyond the hard limit: driven back in, at most v_max
    lb, ub, _, _ = velocity_bounds(robot, q, DT, 0.02)
    assert lb[2] == pytest.approx(robot.v_max[2])


def test_solvers_agree_on_a_limited_step():
    robot = _limited_robot()
    q = Q0.copy()
    q[2] = -0.97
    prob = build_tracking_qp(robot, q, np.array([0.01, -0.02]), MT, 3.0, dt=DT)
    sols = {s: solve_qp(prob.data, s) for s in RELIABLE}
    ref = sols["daqp"].x if "daqp" in sols else next(iter(sols.values())).x
    assert ref is not None
    for name, sol in sols.items():
        assert sol.x is not None, name
        assert np.allclose(sol.x, ref, atol=1e-5), name


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -1.0}, "dt"),
        ({"gain": -1.0}, "gain"),
        ({"M_target": np.eye(3)}, "M_target"),
        ({"xdot_task": np.zeros(3)}, "xdot_task"),
        ({"margin": -0.1}, "margin"),
        ({"damping_weight": 0.0}, "damping_weight"),
    ],
)
def test_bad_input(kwargs, argument):
    robot = load("planar4_a")
    args = {"q": Q0, "xdot_task": np.zeros(2), "M_target": MT, "dt": DT, "gain": 1.0}
    args.update(kwargs)
    with pytest.raises(InvalidInputError) as exc:
        nullspace_tracking_qp(robot, **args)
    assert exc.value.argument == argument


def test_unknown_solver_and_option():
    robot = load("planar4_a")
    with pytest.raises(UnknownNameError):
        nullspace_tracking_qp(robot, Q0, np.zeros(2), MT, dt=DT, solver="gurobi")
    with pytest.raises(InvalidInputError):
        nullspace_tracking_qp(robot, Q0, np.zeros(2), MT, dt=DT, colour="red")
    assert set(available_qp_solvers()) <= set(QP_SOLVERS)


def test_default_solver_is_the_first_installed():
    from da3c_opt.manipulability.qp import FALLBACK_SOLVERS, default_qp_solver

    first = next(s for s in FALLBACK_SOLVERS if s in available_qp_solvers())
    assert default_qp_solver() == first
    res = nullspace_tracking_qp(load("planar4_a"), Q0, np.zeros(2), MT, 1.0, dt=DT)
    assert res.solver == first


def test_zero_tracking_weight_is_minimum_norm():
    robot = load("panda")
    xd = np.array([0.05, -0.02, 0.01])
    Mt = nominal_task_ellipsoid([1.0, 0.0, 0.0], 0.5, 3)
    res = nullspace_tracking_qp(robot, robot.q_home, xd, Mt, 1.0, dt=0.1, tracking_weight=0.0)
    J = robot.task_jacobian(robot.q_home)
    assert np.allclose(res.dq, np.linalg.pinv(J) @ xd, atol=1e-9)
