"""The oracle: a lower bound on every controller's deviation, feasible, and equal to an
independent dense solve on a tiny horizon."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.metrics import controller_metrics, velocity_stats
from da3c_opt.evaluation.oracle import oracle_for_run, solve_oracle, translational_maps
from da3c_opt.team.loop import simulate
from da3c_opt.team.plant import PlanarObjectPlant
from da3c_opt.team.scenario import EventSpec, load_scenario


def _rk4_map(mass: float, mu: float, dt: float) -> tuple[float, float]:
    """RK4 of m v' = u − µ v with u held: v+ = R(z) v + dt S(z) u / m, z = −µ dt / m."""
    z = -mu * dt / mass
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24, dt * (1 + z / 2 + z**2 / 6 + z**3 / 24) / mass


def test_translational_maps_are_the_plant_rk4_with_events() -> None:
    sc = load_scenario("e4")
    phi, gam = translational_maps(sc, int(round(31.0 / sc.dt)) + 1)
    p0, p1 = sc.object.params, dataclasses.replace(sc.object, mass=30.0).params
    assert (phi[0], gam[0]) == pytest.approx(_rk4_map(p0.mass, p0.mu_l, sc.dt), rel=1e-12)
    assert (phi[-1], gam[-1]) == pytest.approx(_rk4_map(p1.mass, p1.mu_l, sc.dt), rel=1e-12)
    k30 = int(round(30.0 / sc.dt))  # the mass event at t = 30 s acts from step 30 s / dt on
    assert gam[k30 - 1] == gam[0] and gam[k30] == gam[-1]


def _dense_problem(sc, d, L, v0):
    """v = T u + c with T lower-triangular, built from the closed-form RK4 map."""
    N = d.shape[0]
    p = sc.object.params
    phi, gam = _rk4_map(p.mass, p.mu_l, sc.dt)
    T = np.zeros((N, N - 1))
    c = np.zeros(N)
    c[0] = v0
    for k in range(1, N):
        c[k] = phi * c[k - 1]
        T[k] = phi * T[k - 1]
        T[k, k - 1] = gam
    return T, c


def test_matches_independent_dense_solve_on_tiny_horizon() -> None:
    sc = dataclasses.replace(load_scenario("e2"), events=())
    N = 40
    rng = np.random.default_rng(3)
    d = np.zeros((N, 3))
    d[:, :2] = np.cumsum(rng.normal(scale=0.002, size=(N, 2)), axis=0)
    L = np.full((N, 3, 2), 0.3)
    L[N // 2 :, 1] *= 0.5
    v0 = np.array([0.001, -0.002, 0.0])
    tot = L[:-1].sum(axis=1)
    for ax in range(2):
        T, c = _dense_problem(sc, d[:, ax], L, v0[ax])
        # least squares with bounds (scipy's TRF/BVLS): the RMS oracle on one axis
        ls = lsq_linear(T, d[:, ax] - c, bounds=(-tot[:, ax], tot[:, ax]), tol=1e-14)
        rms_ref = np.mean((T @ ls.x + c - d[:, ax]) ** 2)
        # the abs oracle as an LP in (u, s): min Σ s, −s <= T u + c − d <= s (HiGHS)
        n = N - 1
        A = np.block([[T, -np.eye(N)], [-T, -np.eye(N)]])
        b = np.concatenate([d[:, ax] - c, c - d[:, ax]])
        bounds = [(-t, t) for t in tot[:, ax]] + [(0, None)] * N
        lp = linprog(np.r_[np.zeros(n), np.ones(N)] / N, A_ub=A, b_ub=b, bounds=bounds)
        assert lp.status == 0
        o_abs = solve_oracle(sc, d, L, v0, "abs")
        o_rms = solve_oracle(sc, d, L, v0, "rms")
        mine_abs = np.mean(np.abs(o_abs.xdot[:, ax] - d[:, ax]))
        mine_rms = np.mean((o_rms.xdot[:, ax] - d[:, ax]) ** 2)
        assert mine_abs == pytest.approx(lp.fun, rel=1e-6, abs=1e-12)
        assert mine_rms == pytest.approx(rms_ref, rel=1e-6, abs=1e-14)


def _short(name: str, duration: float):
    sc = load_scenario(name)
    return sc, {
        a: simulate(sc, a, aware=(a == "aware"), duration=duration) for a in ("aware", "agnostic")
    }


def test_oracle_bounds_controllers_and_is_feasible() -> None:
    sc, runs = _short("e2", 3.0)
    for obj, key in (("abs", "mean_abs"), ("rms", "rms")):
        o = oracle_for_run(sc, runs["aware"], obj)
        om = controller_metrics(o)
        assert np.all(np.abs(o.forces) <= o.F_max * (1 + 1e-12))
        for r in runs.values():
            cm = controller_metrics(r)
            # per axis: the axes decouple, so each axis's optimum bounds each axis
            assert np.all(
                np.asarray(om["deviation_from_desired"][key])
                <= np.asarray(cm["deviation_from_desired"][key]) * (1 + 1e-7)
            )
        # and any feasible force sequence does no better (random forces in the boxes)
        rng = np.random.default_rng(0)
        for _ in range(3):
            F = rng.uniform(-1, 1, size=o.forces.shape) * o.F_max
            plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=runs["aware"].xdot[0])
            xd = np.empty((F.shape[0], 3))
            for k in range(F.shape[0]):
                xd[k] = plant.xdot
                plant.step(F[k], sc.dt)
            s = velocity_stats(xd, o.xdot_des)[key]
            assert np.all(np.asarray(om["deviation_from_desired"][key]) <= np.asarray(s))


def test_hold_orientation_keeps_theta_and_costs_with_unequal_limits() -> None:
    sc = load_scenario("e4")
    sc = dataclasses.replace(
        sc, events=(EventSpec(t=1.0, kind="force_scale", value=1 / 3, robot="B"),)
    )
    N = 1501
    t = np.arange(N) * sc.dt
    d = np.zeros((N, 3))
    d[:, 0] = 0.06 * np.sin(t)  # needs ~1.2 N on x: above B's share after 1 s
    L = np.ones((N, 3, 2))
    L[500:, 1] /= 3
    free = solve_oracle(sc, d, L, np.zeros(3), "rms")
    held = solve_oracle(sc, d, L, np.zeros(3), "rms", hold_orientation=True)
    assert np.max(np.abs(held.pose[:, 2])) < 1e-9
    assert np.max(np.abs(free.pose[:, 2])) > 1e-6  # proportional sharing turns the object
    assert held.value >= free.value - free.gap_tol
    with pytest.raises(InvalidInputError, match="objective"):
        solve_oracle(sc, d, L, np.zeros(3), "max")
