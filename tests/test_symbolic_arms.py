"""Symbolic arm terms of the generated team engine against their numeric twins.

Ground truth: pinocchio's RNEA (:meth:`RobotModel.bias_torque`) for the symbolic RNEA, the
project's capability functions (``max_force_along_batch`` + ``max_box``, as arms.py calls them)
for the closed-form F_kmax, and ``nullspace_tracking_velocity`` (eigen-decompositions, SVD) for
the closed-form null-space term, on random states and on states of an E3 run.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from da3c_opt.capability import max_box
from da3c_opt.capability.closed_form import max_force_along_batch
from da3c_opt.errors import InfeasibleError
from da3c_opt.manipulability.tracking import nullspace_tracking_velocity
from da3c_opt.robots import load
from da3c_opt.symbolic.arm_capability import box_limits
from da3c_opt.symbolic.arm_nullspace import null_space_function
from da3c_opt.symbolic.dynamics import bias_function
from da3c_opt.team.arms import PlanarArmTeam

ARMS = ("planar4_a", "planar4_b", "planar4_c")  # every arm model of E3 (E4 has no arms)
DIRS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


@pytest.mark.parametrize("name", [*ARMS, "panda"])
def test_rnea_matches_pinocchio(name):
    """H q̈ + C q̇ + G to 1e-10 on random states (panda: a 3-D chain with gravity)."""
    robot = load(name)
    f = bias_function(robot)
    rng = np.random.default_rng(7)
    for _ in range(40):
        q, dq, ddq = (rng.uniform(-3.0, 3.0, robot.n) for _ in range(3))
        ref = robot.bias_torque(q, dq, ddq)
        got = np.asarray(f(q, dq, ddq), dtype=float).ravel()
        assert np.max(np.abs(got - ref)) <= 1e-10 * max(1.0, float(np.max(np.abs(ref))))
    if name == "panda":  # gravity alone: G(q) at rest
        q = robot.q_home
        ref = robot.gravity_torque(q)
        got = np.asarray(f(q, np.zeros(robot.n), np.zeros(robot.n)), dtype=float).ravel()
        assert np.max(np.abs(ref)) > 1.0
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))


def _python_limits(J, tau, bias, aspect):
    """F_kmax as arms.py computes it (PlanarArmTeam._capability)."""
    if aspect == "cube":
        return max_box(J, tau, bias).half_widths
    mags, _ = max_force_along_batch(np.broadcast_to(J, (4, *J.shape)), tau, DIRS, bias)
    w = np.array([min(mags[0], mags[1]), min(mags[2], mags[3])])
    return max_box(J, tau, bias, weights=np.maximum(w, 1e-9)).half_widths


def _limits_function(n, aspect):
    J = ca.SX.sym("J", 2, n)
    t = ca.SX.sym("t", n)
    b = ca.SX.sym("b", n)
    F, ok = box_limits(J, [t[i] for i in range(n)], [b[i] for i in range(n)], aspect)
    return ca.Function("lim", [J, t, b], [ca.vertcat(*F), ok])


@pytest.mark.parametrize("aspect", ["polytope", "cube"])
def test_box_limits_match_capability(aspect):
    """Closed-form F_kmax equals the capability calls to 1e-12 (zero Jacobian entries included);
    infeasible where they raise."""
    n = 4
    f = _limits_function(n, aspect)
    rng = np.random.default_rng(3)
    for trial in range(400):
        J = rng.normal(size=(2, n))
        if trial % 5 == 0:
            J[rng.integers(2), rng.integers(n)] = 0.0
        tau = rng.uniform(0.5, 1.0, n)
        bias = rng.uniform(-1.0, 1.0, n) * tau * rng.uniform(0.0, 1.0)
        F, ok = f(J, tau, bias)
        ref = _python_limits(J, tau, bias, aspect)
        assert float(ok) == 1.0
        np.testing.assert_allclose(np.asarray(F).ravel(), ref, rtol=1e-12, atol=0)
        bias[trial % n] = tau[trial % n] * 1.001  # the bias alone exceeds a limit
        with pytest.raises(InfeasibleError):
            _python_limits(J, tau, bias, aspect)
        assert float(f(J, tau, bias)[1]) == 0.0


@pytest.fixture(scope="module")
def e3_states():
    """(robot, q) of the three arms along a short E3 run with the optimisation."""
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import load_scenario

    run = simulate(load_scenario("e3"), "with", optimise=True, duration=0.3)
    assert run.q is not None
    return [(load(m), run.q[::15, k]) for k, m in enumerate(ARMS)]


def test_null_space_matches_tracking(e3_states):
    """The closed-form null-space term equals nullspace_tracking_velocity (eigh, logm, SVD) to
    1e-11 on random configurations and on E3's, for arms.py's options."""
    rng = np.random.default_rng(5)
    md = PlanarArmTeam.MANIP_DAMPING
    for robot, qs in e3_states:
        f = null_space_function(robot, md)
        cases = [*qs, *rng.uniform(-3.0, 3.0, (60, robot.n))]
        for q in cases:
            ref = nullspace_tracking_velocity(
                robot, q, np.zeros(2), np.eye(2), gain=0.1, damping=0.001, manip_damping=md
            )
            got, ok = f(q, robot.tau_max, 0.001, 0.1)
            assert float(ok) == 1.0
            err = float(np.max(np.abs(np.asarray(got).ravel() - ref)))
            assert err <= 1e-11 * max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(ref)) > 1e-3  # the term is not trivially zero
