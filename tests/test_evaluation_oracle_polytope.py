"""The polytope oracle: the closed-form facet optimum, two solvers, a lower bound on the polytope
runs (fixed polygons and the arms' polygons), and the arms' replay against the team loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.compare import oracle_metrics
from da3c_opt.evaluation.metrics import controller_metrics
from da3c_opt.evaluation.oracle import solve_oracle
from da3c_opt.evaluation.oracle_polytope import (
    PolytopeLimits,
    arm_oracle,
    arm_polytopes,
    fixed_polytopes,
    separable,
    solve_oracle_polytope,
)
from da3c_opt.reliability import FixedLimit
from da3c_opt.team.loop import run as run_team
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario
from da3c_opt.team.setup import build_setup

# one robot's polygon {f : A f <= b} [N]: a pentagon with the slanted facet f_x + 2 f_y <= 1
_A = np.array([[1.0, 2.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [-1.0, 1.0]])
_B = np.array([1.0, 0.8, 0.6, 0.7, 1.0])


def _e2(events: bool = False):
    sc = load_scenario("e2")
    return sc if events else dataclasses.replace(sc, events=())


def test_constant_polygon_saturates_on_the_facet_closed_form() -> None:
    """Three robots with the same pentagon P: the steady speeds are S = 3P / µ_l (RK4's fixed
    point γ/(1 − φ) is exactly 1/µ_l), S is invariant (from v ∈ S every next v is a convex
    combination in S), so from v0 = the projection v* of a constant desired velocity beyond the
    facet a·v <= 3/µ_l the oracle stays at v*: |·| value = the L1 distance (a·v_d − 3/µ)/‖a‖∞,
    squared value = the squared Euclidean distance, and every robot's force is on the facet."""
    sc = _e2()
    mu = sc.object.params.mu_l
    a, c = _A[0], 3.0 * _B[0] / mu
    v_face = np.array([0.2, 0.4]) * c  # on the facet, inside its segment
    v_d = v_face + 0.01 * a  # beyond it
    N, K = 200, 3
    A = np.broadcast_to(_A, (N, K, 5, 2))
    b = np.broadcast_to(_B, (N, K, 5))
    d = np.zeros((N, 3))
    d[:, :2] = v_d
    excess = float(a @ v_d) - c
    # the squared objective: the Euclidean projection onto the facet line
    v_l2 = v_d - excess / float(a @ a) * a
    o = solve_oracle_polytope(sc, d, A, b, np.r_[v_l2, 0.0], "rms")
    assert o.value == pytest.approx(excess**2 / float(a @ a), rel=1e-6)
    assert np.max(np.abs(o.xdot[:, :2] - v_l2)) < 1e-8
    assert np.allclose(o.forces[:-1] @ a, _B[0], atol=1e-7)  # each robot on its facet
    # the |·| objective: the L1-nearest point moves along y (the facet's largest |a_i|)
    v_l1 = v_d - np.array([0.0, excess / a[1]])
    assert np.all(_A @ (mu * v_l1 / 3.0) <= _B + 1e-12)  # inside the facet segment
    o = solve_oracle_polytope(sc, d, A, b, np.r_[v_l1, 0.0], "abs")
    assert o.value == pytest.approx(excess / np.max(np.abs(a)), rel=1e-6)
    assert np.max(np.abs(o.xdot[:, :2] - v_l1)) < 1e-8


def test_box_polygons_equal_the_box_oracle_and_are_separable() -> None:
    """E2's default "polytope" is each robot's box: the polytope programme (per-robot forces,
    facet constraints; and its decoupled interval form) and the box one agree."""
    sc = dataclasses.replace(_e2(events=False), duration=1.0)
    run = simulate(sc, "aware", saturation="polytope", duration=1.0, engine="python")
    N = run.t.size
    A, b = fixed_polytopes(sc, N)
    assert separable(A) and A.shape == (N, 3, 4, 2)
    for obj in ("abs", "rms"):
        box = solve_oracle(sc, run.xdot_des, run.F_max, run.xdot[0], obj)
        for decouple in (True, False):
            poly = solve_oracle_polytope(
                sc, run.xdot_des, A, b, run.xdot[0], obj, decouple=decouple
            )
            assert poly.value == pytest.approx(box.value, rel=1e-6, abs=1e-12)
            assert np.all(np.abs(poly.forces) <= run.F_max)
    assert not separable(np.broadcast_to(_A, (2, 3, 5, 2)))


def test_force_sets_follow_scale_and_off_events() -> None:
    sc = load_scenario("e4")  # B's limit at 1/3 and C off at 70 s
    k70 = int(round(70.0 / sc.dt))
    A, b = fixed_polytopes(sc, 3, k0=k70 - 1)
    F = np.array(sc.team.F_max)
    assert np.allclose(b[0, :, :2], F) and np.allclose(b[1, 1, :2], F[1] / 3)
    assert np.all(b[1, 2] == 0.0) and np.allclose(b[1, 0, :2], F[0])
    # an offset interval (not symmetric about 0) is shared within each robot's bounds
    A2 = np.broadcast_to(np.vstack([np.eye(2), -np.eye(2)]), (40, 3, 4, 2))
    b2 = np.broadcast_to([0.8, 0.5, 0.2, 0.6], (40, 3, 4))
    d = np.zeros((40, 3))
    d[:, 0] = np.linspace(0.0, 0.1, 40)
    d[:, 1] = -0.1
    fast = solve_oracle_polytope(_e2(), d, A2, b2, np.zeros(3), "rms")
    slow = solve_oracle_polytope(_e2(), d, A2, b2, np.zeros(3), "rms", decouple=False)
    assert fast.value == pytest.approx(slow.value, rel=1e-6)
    assert np.all(fast.forces[..., 0] <= 0.8 + 1e-12) and np.all(
        fast.forces[..., 1] >= -0.6 - 1e-12
    )


def _polygon_sets():
    J = [np.array([[0.5, 0.2], [0.1, 0.4]]), np.array([[0.4, -0.1], [0.3, 0.5]])]
    return tuple(
        FixedLimit.from_jacobian(J[j % 2], np.array([0.12, 0.1]), np.array([0.012, -0.006]))
        for j in range(3)
    )


def _second_solver() -> str:
    import cvxpy as cp

    for s in ("ECOS", "HIGHS", "SCS"):
        if s in cp.installed_solvers():
            return s
    pytest.skip("no second CVXPY solver")


def test_two_solvers_agree_on_fixed_polygons() -> None:
    sc = _e2()
    limits = _polygon_sets()
    N = 80
    A, b = fixed_polytopes(sc, N, force_sets=limits)
    assert not separable(A)
    rng = np.random.default_rng(5)
    d = np.zeros((N, 3))
    d[:, :2] = 0.02 + np.cumsum(rng.normal(scale=0.004, size=(N, 2)), axis=0)
    v0 = np.array([0.0, 0.01, 0.0])
    other = _second_solver()
    for obj, w in (("abs", (1.0, 1.0)), ("abs", (0.0, 1.0)), ("rms", (1.0, 0.0))):
        ref = solve_oracle_polytope(sc, d, A, b, v0, obj, w)
        alt = solve_oracle_polytope(sc, d, A, b, v0, obj, w, solver=other)
        assert alt.solver == other
        assert alt.value == pytest.approx(ref.value, rel=1e-4, abs=1e-10)
        # feasible: every force in its polygon
        assert np.all(np.einsum("nkpi,nki->nkp", A, ref.forces) <= b + 1e-12)


def _polygon_runs(duration: float):
    sc = _e2()
    limits = _polygon_sets()
    runs = {
        c: run_team(
            build_setup(
                sc,
                c,
                duration=duration,
                aware=c == "aware",
                saturation="polytope",
                force_sets=limits,
            )
        )
        for c in ("aware", "agnostic")
    }
    return sc, limits, runs


def test_fixed_polygon_oracle_bounds_both_controllers_per_axis() -> None:
    sc, limits, runs = _polygon_runs(1.0)
    o = oracle_metrics(sc, runs["aware"], limits=PolytopeLimits("fixed", force_sets=limits))
    assert not o["solver"]["separable"] and len(o["solver"]["status"]) == 6
    assert set(o["solver"]["status"]) == {"optimal"}
    for c, r in runs.items():
        m = controller_metrics(r)
        for key in ("mean_abs", "rms"):
            od = np.asarray(o["deviation_from_desired"][key])
            cd = np.asarray(m["deviation_from_desired"][key])
            assert np.all(od > 1e-4)  # the limits bind: the bound is not trivially 0
            assert np.all(od <= cd * (1 + 1e-6)), (c, key, od, cd)
    # the box oracle on the runs' logged boxes is no bound here: the polygons reach beyond them
    box = oracle_metrics(sc, runs["aware"])
    assert np.any(
        np.asarray(box["deviation_from_desired"]["mean_abs"])
        > np.asarray(controller_metrics(runs["aware"])["deviation_from_desired"]["mean_abs"])
    )


def _e3_hard():
    """E3 with twice the friction (the circle needs more than the arms give in y)."""
    sc = load_scenario("e3")
    obj = dataclasses.replace(sc.object, friction=2.0 * sc.object.friction)
    return dataclasses.replace(sc, object=obj)


@pytest.fixture(scope="module")
def e3_runs():
    sc = _e3_hard()
    runs = {
        c: simulate(sc, c, aware=c == "aware", saturation="polytope", duration=0.5, engine="python")
        for c in ("aware", "agnostic")
    }
    return sc, runs


def test_arm_replay_reproduces_the_loop_torques(e3_runs) -> None:
    sc, runs = e3_runs
    run = runs["agnostic"]
    polys = arm_polytopes(sc, run.pose, run.xdot, optimise=False)
    assert np.max(np.abs(polys.torques(run.F_applied) - run.tau)) < 1e-9
    assert polys.excess(run.F_applied) <= 1e-9  # the run's forces are in its polygons
    with pytest.raises(InvalidInputError, match="kind"):
        PolytopeLimits("cone")


def test_arm_oracle_is_feasible_on_its_path_and_bounds_both_controllers(e3_runs) -> None:
    sc, runs = e3_runs
    r = runs["aware"]
    limits = PolytopeLimits("arms", optimise=False, iterations=3)
    o, _, hist = arm_oracle(sc, r.xdot_des, r.xdot[0], limits, "abs", (0.0, 1.0))
    assert hist[0] > limits.tol  # the desired path's polygons alone are not enough
    assert hist[-1] <= limits.tol  # its forces are inside the polygons of its own path
    assert np.max(np.abs(o.pose[:, 2])) < 1e-9  # orientation held
    om = controller_metrics(o)
    assert om["torque_ratio_max"] <= 1.0 + limits.tol
    oy = om["deviation_from_desired"]["mean_abs"][1]
    assert oy > 1e-3  # y binds
    for c, run in runs.items():
        cy = controller_metrics(run)["deviation_from_desired"]["mean_abs"][1]
        assert oy <= cy, (c, oy, cy)


def test_e3_polytope_table_one_oracle_per_variant_and_ratios(e3_runs) -> None:
    from da3c_opt.evaluation.compare import compare_runs

    sc, runs = e3_runs
    table = compare_runs(
        sc,
        {"aware": {"without": runs["aware"]}, "agnostic": {"without": runs["agnostic"]}},
        saturation="polytope",
    )
    o = table["oracle"]["without"]
    info = o["solver"]
    assert info["force_sets"] == "arm polygons" and not info["exact"]  # y binds: not certified
    assert max(info["torque_excess"]) <= 1e-3 and len(info["iterations"]) == len(info["status"])
    # the joint |·| solve tracks x exactly (no solve of its own); y needs its own solves
    assert {"abs 0,1", "rms 0,1"} <= set(info["solves"]) and "abs 1,0" not in info["solves"]
    for c in ("aware", "agnostic"):
        r = table[c]["without"]["optimality_ratio"]
        assert r["mean_abs"][0] is None and r["mean_abs"][1] >= 1.0 and r["rms"][1] >= 1.0
