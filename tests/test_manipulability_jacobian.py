"""Force-manipulability Jacobian (numeric, pinocchio, CasADi, generated C), symbolic FK."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError, UnboundedError, UnknownNameError
from da3c_opt.geometry.ellipsoids import wfme_matrix
from da3c_opt.geometry.spd import mandel
from da3c_opt.manipulability import jacobian as jm
from da3c_opt.manipulability.jacobian import (
    force_manipulability,
    force_manipulability_jacobian,
    jacobian_derivatives_serial,
)
from da3c_opt.robots import builtin_names, load, planar_arm
from da3c_opt.symbolic.kinematics import kinematics_function

ROBOTS = builtin_names()


def configs(robot, count: int, seed: int = 0) -> list[np.ndarray]:
    """Seeded random configurations, well away from singularities (plus the home pose)."""
    rng = np.random.default_rng(seed)
    out = [robot.q_home.copy()]
    while len(out) < count:
        q = robot.random_configuration(rng)
        J = robot.task_jacobian(q) / robot.tau_max
        s = np.linalg.svd(J, compute_uv=False)
        if s[-1] > 1e-2 * s[0]:
            out.append(q)
    return out


def fd_jacobian(robot, q, rows=None, damping=0.0, h=1e-6) -> np.ndarray:
    """Central finite differences of mandel(M^f(q)), M^f from wfme_matrix (independent code)."""
    cols = []
    for j in range(robot.n):
        e = np.zeros(robot.n)
        e[j] = h
        Mp = wfme_matrix(robot.task_jacobian(q + e, rows), robot.tau_max, damping)
        Mm = wfme_matrix(robot.task_jacobian(q - e, rows), robot.tau_max, damping)
        cols.append((mandel(Mp) - mandel(Mm)) / (2 * h))
    return np.stack(cols, axis=1)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load(request.param)


def test_numeric_against_finite_differences(robot) -> None:
    for q in configs(robot, 3):
        Jm = force_manipulability_jacobian(robot, q)
        m = robot.m
        assert Jm.shape == (m * (m + 1) // 2, robot.n)
        assert rel_err(Jm, fd_jacobian(robot, q)) < 1e-6


def test_matrix_is_the_wfme(robot) -> None:
    q = robot.q_home
    res = force_manipulability(robot, q)
    np.testing.assert_allclose(
        res.matrix, wfme_matrix(robot.task_jacobian(q), robot.tau_max), rtol=1e-12
    )
    np.testing.assert_array_equal(res.task_jacobian, robot.task_jacobian(q))
    assert res.rows == robot.task_rows and res.backend == "numeric"


def test_closed_form_dJ_equals_pinocchio(robot) -> None:
    for q in configs(robot, 3, seed=1):
        ref = robot.jacobian_derivatives(q)
        got = jacobian_derivatives_serial(robot.jacobian(q))
        np.testing.assert_allclose(got, ref, atol=1e-12 * max(1.0, np.abs(ref).max()))
        a = force_manipulability_jacobian(robot, q, backend="numeric")
        b = force_manipulability_jacobian(robot, q, backend="pinocchio")
        assert rel_err(a, b) < 1e-12


def test_symbolic_kinematics_equal_pinocchio(robot) -> None:
    f = kinematics_function(robot)
    for q in configs(robot, 3, seed=2):
        p, R, J = (np.array(x, dtype=float) for x in f(q))
        p0, R0 = robot.frame_pose(q)
        np.testing.assert_allclose(p.ravel(), p0, atol=1e-12)
        np.testing.assert_allclose(R, R0, atol=1e-12)
        np.testing.assert_allclose(J, robot.jacobian(q), atol=1e-12)


def test_casadi_and_generated(robot) -> None:
    for q in configs(robot, 3, seed=3):
        num = force_manipulability(robot, q)
        cas = force_manipulability(robot, q, backend="casadi")
        gen = force_manipulability(robot, q, backend="generated")
        assert rel_err(cas.jacobian, num.jacobian) < 1e-9
        assert rel_err(cas.matrix, num.matrix) < 1e-9
        assert rel_err(gen.jacobian, cas.jacobian) < 1e-12
        assert rel_err(gen.matrix, cas.matrix) < 1e-12
        np.testing.assert_allclose(gen.task_jacobian, num.task_jacobian, atol=1e-12)


def test_all_rows_with_damping(robot) -> None:
    # all six rows: rank-deficient for the planar arms (singular without damping)
    q = robot.q_home
    rows = range(6)
    lam = 1e-2 / float(np.max(robot.tau_max))  # [1/N], small against the J W rows
    num = force_manipulability_jacobian(robot, q, rows=rows, damping=lam)
    assert num.shape == (21, robot.n)
    assert rel_err(num, fd_jacobian(robot, q, rows, lam)) < 1e-6
    cas = force_manipulability_jacobian(robot, q, rows=rows, backend="casadi", damping=lam)
    assert rel_err(cas, num) < 1e-9
    gen = force_manipulability_jacobian(robot, q, rows=rows, backend="generated", damping=lam)
    assert rel_err(gen, cas) < 1e-12


def test_planar_with_rotation_row() -> None:
    # (x, y, wz) is full rank for a 4-DOF planar arm: exercises the angular rows exactly
    robot = load("planar4_a")
    rows = (0, 1, 5)
    for q in configs(robot, 3, seed=4):
        num = force_manipulability_jacobian(robot, q, rows=rows)
        assert rel_err(num, fd_jacobian(robot, q, rows)) < 1e-6
        cas = force_manipulability_jacobian(robot, q, rows=rows, backend="casadi")
        assert rel_err(cas, num) < 1e-9


def test_other_torque_limits_share_the_function() -> None:
    base = load("iiwa14")
    other = base.with_tau_max(base.tau_max * np.linspace(0.5, 2.0, base.n))
    q = base.q_home
    a = force_manipulability_jacobian(other, q, backend="generated")
    assert rel_err(a, force_manipulability_jacobian(other, q)) < 1e-9
    assert jm.symbolic_key(base, base.task_rows) == jm.symbolic_key(other, other.task_rows)
    b = force_manipulability_jacobian(base, q, backend="generated")
    assert rel_err(b, force_manipulability_jacobian(base, q)) < 1e-9
    assert not np.allclose(a, b)


def test_singular_raises_unless_damped() -> None:
    robot = load("planar4_b")
    q = np.zeros(4)  # stretched out: J has rank 1 in (x, y)
    for backend in ("numeric", "pinocchio", "casadi", "generated"):
        with pytest.raises(UnboundedError) as info:
            force_manipulability_jacobian(robot, q, backend=backend)
        assert info.value.argument == "q"
        Jm = force_manipulability_jacobian(robot, q, backend=backend, damping=0.05)
        assert np.isfinite(Jm).all()
        assert rel_err(Jm, fd_jacobian(robot, q, damping=0.05)) < 1e-6
        # exactly singular: the z row of a planar arm is zero
        with pytest.raises(UnboundedError):
            force_manipulability_jacobian(robot, robot.q_home, rows=(0, 1, 2), backend=backend)


def test_bad_input() -> None:
    robot = load("panda")
    q = robot.q_home
    with pytest.raises(InvalidInputError, match="^q"):
        force_manipulability_jacobian(robot, q[:-1])
    with pytest.raises(InvalidInputError, match="^q"):
        force_manipulability_jacobian(robot, np.full(robot.n, np.nan), backend="generated")
    with pytest.raises(InvalidInputError, match="^damping"):
        force_manipulability_jacobian(robot, q, damping=-1.0)
    with pytest.raises(InvalidInputError, match="^rows"):
        force_manipulability_jacobian(robot, q, rows=(0, 0))
    with pytest.raises(UnknownNameError, match="^backend"):
        force_manipulability_jacobian(robot, q, backend="nope")


def test_no_compiler_falls_back_with_one_warning(monkeypatch) -> None:
    from da3c_opt.symbolic import codegen

    # a robot no other test builds, so nothing is cached for it
    robot = planar_arm([0.31, 0.27, 0.2], [0.3, 0.2, 0.1], [1.0, 0.9, 0.5], name="fallback3")
    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    monkeypatch.setattr(codegen, "_WARNED", set())
    monkeypatch.setattr(jm, "_FUNCS", {})
    monkeypatch.setattr(jm, "_EVALS", {})
    q = np.array([0.4, -0.9, 0.7])
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        a = force_manipulability_jacobian(robot, q, backend="generated")
    assert rel_err(a, force_manipulability_jacobian(robot, q)) < 1e-9
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        force_manipulability_jacobian(robot, q + 0.1, backend="generated")  # warned once only


def test_lean_jacobian_path_equals_the_full_path() -> None:
    """force_manipulability_jacobian's lean buffer path (casadi / generated, q a float array)
    returns exactly the Jacobian of the full path, for any damping, and is used repeatedly
    without stale inputs; every other input form gives the same numbers through the full path."""
    robot = load("iiwa14")
    other = robot.with_tau_max(robot.tau_max * 1.7)
    for backend in ("casadi", "generated"):
        for q in configs(robot, 3, seed=7):
            for lam in (0.0, 1e-3):
                full = force_manipulability(robot, q, backend=backend, damping=lam).jacobian
                lean = force_manipulability_jacobian(robot, q, backend=backend, damping=lam)
                np.testing.assert_array_equal(lean, full)
                lean2 = force_manipulability_jacobian(other, q, backend=backend, damping=lam)
                full2 = force_manipulability(other, q, backend=backend, damping=lam).jacobian
                np.testing.assert_array_equal(lean2, full2)
                assert not np.allclose(lean2, lean)  # tau_max really reaches the function
            # the result is a copy, not a view of the evaluator's buffer
            a = force_manipulability_jacobian(robot, q, backend=backend)
            b = a.copy()
            force_manipulability_jacobian(robot, q + 0.2, backend=backend)
            np.testing.assert_array_equal(a, b)
        q = robot.q_home
        ref = force_manipulability_jacobian(robot, q, backend=backend)
        for alt in (q.tolist(), np.repeat(q, 2)[::2], tuple(q)):  # strided, other types
            np.testing.assert_allclose(
                force_manipulability_jacobian(robot, alt, backend=backend), ref, rtol=1e-15
            )
        with pytest.raises(InvalidInputError, match="^q"):
            force_manipulability_jacobian(robot, np.full(robot.n, np.inf), backend=backend)
        with pytest.raises(InvalidInputError, match="^damping"):
            force_manipulability_jacobian(robot, q, backend=backend, damping=float("nan"))
