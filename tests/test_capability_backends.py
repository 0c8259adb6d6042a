"""cvxpy and casadi capability backends against the closed form (``eq:maximum_force``).

Every available (backend, solver) pair is checked on seeded random problems (m = 2, 3, 6, random
limits, asymmetric lower limits and biases), on the built-in robots with their dynamics bias,
on two-sided problems, ties and a zero-capability edge case; generated qrqp is checked against
interpreted qrqp; and failures must raise SolverError instead of returning NaN.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from da3c_opt.capability import (
    available_backends,
    available_solvers,
    capability_from_robot,
    get_backend,
    max_force_along,
    max_force_closed_form,
)
from da3c_opt.capability.problem import directional_problem
from da3c_opt.errors import InvalidInputError, SolverError
from da3c_opt.robots import load

BACKENDS = ("cvxpy", "casadi")


def _pairs() -> list[Any]:
    out = []
    for be in BACKENDS:
        if be not in available_backends():
            out.append(pytest.param(be, None, marks=pytest.mark.skip(reason=f"{be} missing")))
            continue
        for s in available_solvers(be):
            out.append(pytest.param(be, s, id=f"{be}-{s}"))
    return out


PAIRS = _pairs()


def _random_problems(seed: int, count: int, two_sided: bool = False) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    probs = []
    for i in range(count):
        m = (2, 3, 6)[i % 3]
        n = int(rng.integers(m, 10))
        J = rng.normal(size=(m, n)) * rng.uniform(0.05, 2.0)
        tau_max = rng.uniform(0.5, 300.0, n)
        tau_min = -tau_max * rng.uniform(0.3, 1.0, n) if i % 2 else None
        lo = -tau_max if tau_min is None else tau_min
        bias = lo + (tau_max - lo) * rng.uniform(0.05, 0.95, n)
        probs.append(
            dict(
                J=J,
                tau_max=tau_max,
                direction=rng.normal(size=m),
                bias=bias,
                tau_min=tau_min,
                two_sided=two_sided,
            )
        )
    return probs


def _ratio_gap(prob: dict[str, Any]) -> float:
    """Relative gap between the two smallest per-joint bounds on α (the limiting joint is only
    well defined when it is positive)."""
    p = directional_problem(
        prob["J"], prob["tau_max"], prob["direction"], prob["bias"], prob["tau_min"]
    )
    senses = (1.0, -1.0) if prob["two_sided"] else (1.0,)
    gaps = []
    for s in senses:
        g = s * p.g
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(g > 0, (p.hi - p.bias) / g, np.where(g < 0, (p.lo - p.bias) / g, np.inf))
        r = np.sort(r)
        gaps.append((r[1] - r[0]) / max(r[0], 1e-300) if r.size > 1 else np.inf)
    return float(min(gaps))


def _check(res: Any, ref: Any, tol: float, prob: dict[str, Any] | None = None) -> None:
    assert res.status == "optimal"
    assert np.all(np.isfinite(res.force))
    err = float(np.linalg.norm(res.force - ref.force))
    assert err <= tol * ref.magnitude + 1e-12, (err, ref.magnitude, tol)
    assert math.isclose(res.magnitude, float(np.linalg.norm(res.force)), rel_tol=1e-12)
    assert res.solve_time >= 0.0
    if prob is None or _ratio_gap(prob) > 1e-5:
        assert res.limiting_joint == ref.limiting_joint


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_random_problems_agree_with_closed_form(backend: str, solver: str) -> None:
    tol = get_backend(backend).tolerance(solver)
    for prob in _random_problems(seed=11, count=30):
        ref = max_force_closed_form(**prob)
        res = max_force_along(**prob, backend=backend, solver=solver)
        assert res.backend == backend and res.solver == solver
        _check(res, ref, tol, prob)


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_two_sided_agree_with_closed_form(backend: str, solver: str) -> None:
    tol = get_backend(backend).tolerance(solver)
    negative = 0
    for prob in _random_problems(seed=12, count=24, two_sided=True):
        ref = max_force_closed_form(**prob)
        res = max_force_along(**prob, backend=backend, solver=solver)
        _check(res, ref, tol, prob)
        d = np.asarray(prob["direction"]) / np.linalg.norm(prob["direction"])
        negative += float(ref.force @ d) < 0
        # the two-sided answer is never smaller than the one-sided one
        one = max_force_closed_form(**{**prob, "two_sided": False})
        assert res.magnitude >= one.magnitude * (1 - tol)
    assert negative > 0  # the sample exercises the "against d" sense


ROBOT_CASES = [("planar4_a", None), ("planar4_c", None), ("iiwa14", None), ("panda", None)]
ROBOT_CASES += [("mobile_manipulator", None), ("panda", (0, 1, 2, 3, 4, 5))]


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_robots_with_dynamics_bias(backend: str, solver: str) -> None:
    tol = get_backend(backend).tolerance(solver)
    rng = np.random.default_rng(3)
    for name, rows in ROBOT_CASES:
        robot = load(name)
        for _ in range(2):
            q = np.clip(
                robot.q_home + rng.uniform(-0.3, 0.3, robot.n), robot.q_lower, robot.q_upper
            )
            dq = rng.uniform(-0.2, 0.2, robot.n)
            ddq = rng.uniform(-0.2, 0.2, robot.n)
            m = len(rows) if rows is not None else len(robot.task_rows)
            direction = rng.normal(size=m)
            ref = capability_from_robot(robot, q, dq, ddq, direction, rows=rows)
            res = capability_from_robot(
                robot, q, dq, ddq, direction, rows=rows, backend=backend, solver=solver
            )
            J = robot.task_jacobian(q, rows)
            prob = dict(
                J=J,
                tau_max=robot.tau_max,
                direction=direction,
                bias=robot.bias_torque(q, dq, ddq),
                tau_min=None,
                two_sided=False,
            )
            _check(res, ref, tol, prob)
            # the answer saturates its limiting joint and respects every other limit
            tau = J.T @ res.force + prob["bias"]
            scale = float(np.max(robot.tau_max))
            assert np.all(np.abs(tau) <= robot.tau_max + tol * scale + 1e-9)
            j = res.limiting_joint
            assert abs(abs(tau[j]) - robot.tau_max[j]) <= 10 * tol * scale + 1e-9


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_tie_between_two_joints(backend: str, solver: str) -> None:
    # joints 0 and 2 bind at exactly the same α = 2: the answer must still be exact
    J = np.array([[1.0, 0.2, 2.0, -0.3], [0.0, 1.0, 0.0, 0.4]])
    tau_max = np.array([2.0, 10.0, 4.0, 10.0])
    ref = max_force_closed_form(J, tau_max, [1.0, 0.0])
    assert math.isclose(ref.magnitude, 2.0)
    res = max_force_along(J, tau_max, [1.0, 0.0], backend=backend, solver=solver)
    tol = get_backend(backend).tolerance(solver)
    assert abs(res.magnitude - 2.0) <= tol * 2.0 + 1e-12
    assert res.limiting_joint in (0, 2)


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_zero_capability_when_bias_sits_on_the_limit(backend: str, solver: str) -> None:
    # joint 1 (the one with the largest |g|) is already at its upper limit: α* = 0
    J = np.array([[0.3, 1.0, -0.2], [0.1, 0.0, 0.5]])
    tau_max = np.array([5.0, 3.0, 5.0])
    bias = np.array([0.0, 3.0, 1.0])
    ref = max_force_closed_form(J, tau_max, [1.0, 0.0], bias)
    assert ref.magnitude == 0.0
    res = max_force_along(J, tau_max, [1.0, 0.0], bias, backend=backend, solver=solver)
    assert res.magnitude <= 1e-7
    assert np.all(np.isfinite(res.force))


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_bad_input_is_rejected_before_the_solver(backend: str, solver: str) -> None:
    J = np.eye(2, 3)
    with pytest.raises(InvalidInputError):
        max_force_along(J, [1.0, 1.0, np.nan], [1.0, 0.0], backend=backend, solver=solver)
    with pytest.raises(InvalidInputError):
        max_force_along(J, [1.0, 1.0, 1.0], [0.0, 0.0], backend=backend, solver=solver)


# --------------------------------------------------------------------------------- casadi


def _casadi() -> Any:
    if "casadi" not in available_backends():
        pytest.skip("casadi missing")
    from da3c_opt.capability import casadi_backend

    return casadi_backend


def test_generated_qrqp_equals_interpreted_qrqp() -> None:
    cb = _casadi()
    if "qrqp_codegen" not in cb.installed_solvers():
        pytest.skip("no C compiler: qrqp_codegen unavailable")
    from da3c_opt.symbolic.codegen import cache_dir

    probs = _random_problems(seed=21, count=30) + _random_problems(21, 12, two_sided=True)
    for prob in probs:
        a = max_force_along(**prob, backend="casadi", solver="qrqp")
        b = max_force_along(**prob, backend="casadi", solver="qrqp_codegen")
        assert np.linalg.norm(a.force - b.force) <= 1e-9 * max(a.magnitude, 1e-12)
        assert a.limiting_joint == b.limiting_joint
    # it is really a compiled library from the cache, not the interpreted function
    qp = cb.build_qp("qrqp_codegen", 4, False)
    assert qp.function.class_name() == "External"
    assert cb.build_qp("qrqp", 4, False).function.class_name() == "MXFunction"
    assert any(cache_dir().glob("da3c_cap_qrqp_n4_one*.so"))
    # and the raw outputs (x, λ) agree to round-off
    p = directional_problem(np.eye(2, 4) + 0.1, np.ones(4), [1.0, 2.0], 0.1 * np.ones(4))
    data = cb.scaled_data(p, False)
    out_i = cb.build_qp("qrqp", 4, False).function(data.lba, data.uba)
    out_c = qp.function(data.lba, data.uba)
    for u, v in zip(out_i, out_c, strict=True):
        np.testing.assert_allclose(np.asarray(u), np.asarray(v), rtol=1e-9, atol=1e-12)


def test_qrqp_reliable_on_200_random_lps() -> None:
    """The reformulated qrqp LP succeeds on every one of 200 random problems (the plain LP
    fails on several percent, see docs/solvers.md)."""
    _casadi()
    failures = 0
    for prob in _random_problems(seed=99, count=200):
        ref = max_force_closed_form(**prob)
        try:
            res = max_force_along(**prob, backend="casadi", solver="qrqp")
        except SolverError:
            failures += 1
            continue
        failures += bool(np.linalg.norm(res.force - ref.force) > 1e-9 * ref.magnitude + 1e-12)
    assert failures == 0


def test_casadi_qp_is_built_once_per_shape() -> None:
    cb = _casadi()
    a = cb.build_qp("qrqp", 5, False)
    assert cb.build_qp("qrqp", 5, False) is a
    assert cb.build_qp("qrqp", 5, True) is not a
    assert cb.build_qp("qrqp", 6, False) is not a
    assert a.A.shape == (5, 1) and cb.build_qp("qrqp", 5, True).A.shape == (10, 2)


def test_scaled_problem_has_beta_star_at_most_one() -> None:
    """The a priori scale makes β* <= 1 (what makes the ε = ½ Hessian exact)."""
    cb = _casadi()
    for prob in _random_problems(seed=5, count=40, two_sided=True):
        p = directional_problem(
            prob["J"], prob["tau_max"], prob["direction"], prob["bias"], prob["tau_min"]
        )
        data = cb.scaled_data(p, True)
        n = p.n
        for s in range(2):
            beta_star = float(np.min(data.uba[s * n : (s + 1) * n]))
            assert 0.0 <= beta_star <= 1.0 + 1e-12


class _Fake:
    """Stands in for the cached CasADi function and returns the given outputs."""

    def __init__(self, outputs: tuple[Any, ...]) -> None:
        self.outputs = outputs

    def __call__(self, *args: Any) -> tuple[Any, ...]:
        return self.outputs


@pytest.mark.parametrize("solver", ["qrqp", "qrqp_codegen"])
def test_casadi_failures_raise_solver_error(monkeypatch: pytest.MonkeyPatch, solver: str) -> None:
    cb = _casadi()
    if solver not in cb.installed_solvers():
        pytest.skip(f"{solver} unavailable")
    import dataclasses

    J, tau, d = np.array([[1.0, 0.5, 0.2]]), np.ones(3), [1.0]
    qp = cb.build_qp(solver, 3, False)
    key = (solver, 3, False)
    bad_outputs = [
        (np.array([np.nan]), np.zeros(3), np.zeros(1)),  # NaN
        (np.array([5.0]), np.zeros(3), np.zeros(1)),  # infeasible, not stationary
        (np.array([0.0]), np.zeros(3), np.zeros(1)),  # feasible but not optimal
    ]
    for outs in bad_outputs:
        monkeypatch.setitem(cb._CACHE, key, dataclasses.replace(qp, function=_Fake(outs)))
        with pytest.raises(SolverError) as info:
            max_force_along(J, tau, d, backend="casadi", solver=solver)
        assert info.value.backend == "casadi" and info.value.solver == solver


def test_casadi_solver_exception_becomes_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    cb = _casadi()
    import dataclasses

    def boom(*args: Any) -> Any:
        raise RuntimeError("conic process failed")

    qp = cb.build_qp("qrqp", 3, False)
    monkeypatch.setitem(cb._CACHE, ("qrqp", 3, False), dataclasses.replace(qp, function=boom))
    with pytest.raises(SolverError, match="conic process failed"):
        max_force_along(np.array([[1.0, 0.5, 0.2]]), np.ones(3), [1.0], backend="casadi")


def test_casadi_unknown_solver() -> None:
    cb = _casadi()
    with pytest.raises(InvalidInputError):
        max_force_along(np.eye(2), np.ones(2), [1.0, 0.0], backend="casadi", solver="nope")
    p = directional_problem(np.eye(2), np.ones(2), [1.0, 0.0])
    with pytest.raises(SolverError):
        cb.solve(p, "nope", False)


# ---------------------------------------------------------------------------------- cvxpy


def _cvxpy() -> Any:
    if "cvxpy" not in available_backends():
        pytest.skip("cvxpy missing")
    from da3c_opt.capability import cvxpy_backend

    return cvxpy_backend


def test_cvxpy_problem_is_dpp_and_cached() -> None:
    cb = _cvxpy()
    lp = cb.build_problem(6, False)
    assert lp.problem.is_dpp()
    assert cb.build_problem(6, False) is lp
    assert cb.build_problem(6, True) is not lp
    assert cb.build_problem(6, False, "SCS") is not lp
    assert len(cb.build_problem(6, True).alphas) == 2
    # re-solving with new parameters changes the answer (the cache is not stale)
    J = np.array([[1.0, 0.0, 0.5, 0.1, 0.2, 0.3], [0.0, 1.0, 0.1, 0.2, 0.3, 0.4]])
    a = max_force_along(J, np.ones(6), [1.0, 0.0], backend="cvxpy")
    b = max_force_along(J, 2 * np.ones(6), [1.0, 0.0], backend="cvxpy")
    assert math.isclose(b.magnitude, 2 * a.magnitude, rel_tol=1e-7)


def test_cvxpy_non_optimal_status_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    cb = _cvxpy()
    if "SCS" not in cb.installed_lp_solvers():
        pytest.skip("SCS missing")
    monkeypatch.setitem(cb.SOLVER_OPTIONS, "SCS", {"max_iters": 1, "eps_abs": 1e-14})
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 7))
    with pytest.raises(SolverError) as info:
        max_force_along(J, np.ones(7), [1.0, 2.0, 3.0], backend="cvxpy", solver="SCS")
    assert info.value.backend == "cvxpy" and info.value.solver == "SCS"
    assert info.value.status is not None


def test_cvxpy_solver_exception_becomes_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    cb = _cvxpy()
    monkeypatch.setitem(cb.SOLVER_OPTIONS, "CLARABEL", {"no_such_option": 1})
    with pytest.raises(SolverError):
        max_force_along(np.eye(2), np.ones(2), [1.0, 1.0], backend="cvxpy", solver="CLARABEL")


def test_cvxpy_missing_solver() -> None:
    cb = _cvxpy()
    p = directional_problem(np.eye(2), np.ones(2), [1.0, 0.0])
    with pytest.raises(SolverError):
        cb.solve(p, "NOT_A_SOLVER", False)
    with pytest.raises(InvalidInputError):
        max_force_along(np.eye(2), np.ones(2), [1.0, 0.0], backend="cvxpy", solver="NOPE")


@pytest.mark.parametrize(("backend", "solver"), PAIRS)
def test_two_sided_exact_tie_goes_along_d(backend: str, solver: str) -> None:
    # no bias and symmetric limits: both senses give the same magnitude; like the closed form,
    # every backend must then return the force along d (not a solver-dependent sense)
    rng = np.random.default_rng(8)
    for _ in range(5):
        J = rng.normal(size=(3, 7))
        d = rng.normal(size=3)
        ref = max_force_closed_form(J, np.full(7, 10.0), d, two_sided=True)
        res = max_force_along(
            J, np.full(7, 10.0), d, backend=backend, solver=solver, two_sided=True
        )
        assert float(res.force @ d) > 0
        assert (
            np.linalg.norm(res.force - ref.force)
            <= get_backend(backend).tolerance(solver) * ref.magnitude + 1e-12
        )
