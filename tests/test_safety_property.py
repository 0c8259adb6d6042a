"""Safety property over random teams: applied forces inside the capability the
controller saturates against, arm torques within ±τmax, nothing NaN.

The limits are re-checked here from the raw logs (forces, the per-step limits, the arms'
τ = bias + Jᵀ F, the fixed polygons), independently of :func:`check_safety`'s ratios, and the
checker is shown to catch a sabotaged run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.reliability import (
    FixedLimit,
    Perturbation,
    TeamCase,
    check_safety,
    random_case,
    run_random_scenario,
    simulate_perturbed,
    summarise_campaign,
)
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario

TOL = 1e-9


def _independent_violations(case: TeamCase, pr) -> int:  # type: ignore[no-untyped-def]
    """Samples outside the limits, recomputed from the logs."""
    run = pr.run
    act = run.active.astype(bool)
    bad = 0
    F = run.F_applied
    if case.saturation == "box":
        over = np.abs(F) > run.F_max * (1 + TOL) + 1e-12
        bad += int(np.count_nonzero(over.any(axis=2) & act))
    if run.tau is not None:
        over_t = np.abs(run.tau) > run.tau_max[None] * (1 + TOL) + 1e-12
        bad += int(np.count_nonzero(over_t.any(axis=2) & act))
        # τ logged = bias + Jᵀ F: the limit check on τ is the polytope check for arms
    if case.limits is not None:
        for j, lim in enumerate(case.limits):
            tau = lim.bias[None, :] + F[:, j, :] @ lim.J  # (N, n)
            over_v = np.abs(tau) > lim.tau_max * (1 + TOL) + 1e-12
            bad += int(np.count_nonzero(over_v.any(axis=1) & act[:, j]))
    return bad


def test_loop_reproduces_team_simulate() -> None:
    """Without perturbation the reliability loop is the project's simulator, bit for bit."""
    for name, sat in (("e2", "box"), ("e3", "polytope")):
        sc = load_scenario(name)
        ref = simulate(sc, "x", saturation=sat, duration=0.6, engine="python")
        pr = simulate_perturbed(TeamCase(sc, sat), duration=0.6, engine="python")
        np.testing.assert_array_equal(ref.F_applied, pr.run.F_applied)
        np.testing.assert_array_equal(ref.xdot, pr.run.xdot)
        np.testing.assert_array_equal(ref.xdot_ref, pr.run.xdot_ref)
        if ref.tau is not None:
            np.testing.assert_array_equal(ref.tau, pr.run.tau)


@pytest.mark.parametrize("arms", [False, True], ids=["fixed_limits", "arms"])
@settings(max_examples=6, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_team_stays_within_limits(seed: int, arms: bool) -> None:
    case = random_case(seed, duration=1.0, arms=arms, delays=(0.0,))
    pr = simulate_perturbed(case, engine="python")
    rep = check_safety(pr)
    assert rep.finite, "a state, force or gain became non-finite"
    assert rep.violations == 0 and rep.max_force_ratio <= 1 + TOL
    if rep.max_torque_ratio is not None:
        assert rep.max_torque_ratio <= 1 + TOL
    assert _independent_violations(case, pr) == 0
    # the arms are the limit-giving robots: their torque logs must be there
    assert (pr.run.tau is not None) == arms
    assert np.isfinite(rep.max_error)


def test_property_is_not_vacuous() -> None:
    """The random teams do saturate (the limits bind), and a run with forces pushed beyond them
    or a NaN is caught."""
    bound = 0
    for seed in range(3):
        case = random_case(seed, duration=0.6, arms=False, delays=(0.0,))
        pr = simulate_perturbed(case, engine="python")
        rep = check_safety(pr)
        bound += rep.max_force_ratio > 1 - 1e-9
        bad_run = dataclasses.replace(pr.run, F_applied=1.01 * pr.run.F_applied)
        bad = dataclasses.replace(pr, run=bad_run, poly_ratio=1.01 * pr.poly_ratio)
        if rep.max_force_ratio > 0.995:
            assert check_safety(bad).violations > 0
            assert _independent_violations(case, bad) > 0
    assert bound >= 1
    F = pr.run.F_applied.copy()
    F[3, 0, 0] = np.nan
    nan_run = dataclasses.replace(pr, run=dataclasses.replace(pr.run, F_applied=F))
    rep = check_safety(nan_run)
    assert not rep.finite and not rep.ok and np.isinf(rep.max_error)


def test_arm_torques_checked() -> None:
    """An arm team: a torque beyond τmax in the logs is a violation."""
    case = random_case(1, duration=0.4, arms=True, delays=(0.0,))
    pr = simulate_perturbed(case, engine="python")
    assert check_safety(pr).ok
    tau = pr.run.tau.copy()
    tau[5, 0, 0] = 1.5 * pr.run.tau_max[0, 0]
    bad = dataclasses.replace(pr, run=dataclasses.replace(pr.run, tau=tau))
    assert check_safety(bad).violations >= 1


def test_random_case_reproducible_and_valid() -> None:
    a, b = random_case(7), random_case(7)
    assert a.params == b.params
    np.testing.assert_array_equal(a.scenario.team.grasp_points, b.scenario.team.grasp_points)
    for seed in range(6):
        c = random_case(seed, arms=(seed % 2 == 0))
        K = c.scenario.n_robots
        assert 2 <= K <= 5 and c.scenario.team.grasp_points.shape == (K, 2)
        if c.limits is not None:
            assert len(c.limits) == K
        else:
            assert c.scenario.arms is not None and c.arm_tau_max is not None
    with pytest.raises(InvalidInputError, match="seed"):
        random_case(-1)


def test_fixed_limit_box_inside_polygon() -> None:
    """F_max is the largest box with the polygon's aspect: its corners are inside, one touches."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        tau = rng.uniform(0.3, 1.0, 4)
        lim = FixedLimit.from_jacobian(rng.uniform(-0.5, 0.5, (2, 4)), tau, 0.3 * tau)
        A, b = lim.polytope()
        corners = np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)]) * lim.F_max
        ratio = (corners @ A.T) / b
        assert ratio.max() <= 1 + 1e-12
        assert ratio.max() >= 1 - 1e-9
    with pytest.raises(InvalidInputError, match="bias"):
        FixedLimit.from_jacobian(np.ones((2, 4)), np.ones(4), 2 * np.ones(4))


def test_measurement_noise_reaches_controllers_only() -> None:
    sc = load_scenario("e2")
    std = (0.01, 0.02, 0.0)
    pr = simulate_perturbed(
        TeamCase(sc), Perturbation(noise_std=std, noise_from=0.2, seed=4), 2.0, engine="python"
    )
    noise = pr.xdot_measured - pr.run.xdot
    t = pr.run.t
    assert np.all(noise[t < 0.2 - 1e-9] == 0.0)
    late = noise[t >= 0.2]
    np.testing.assert_allclose(late.std(axis=0)[:2], std[:2], rtol=0.1)
    assert np.all(late[:, 2] == 0.0)
    with pytest.raises(InvalidInputError, match="grasp_error"):
        simulate_perturbed(TeamCase(sc), Perturbation(grasp_error=np.zeros((2, 2))), 0.1)
    with pytest.raises(InvalidInputError, match="noise_std"):
        Perturbation(noise_std=(-1.0, 0.0, 0.0))


def test_campaign_summary_counts() -> None:
    outs = [run_random_scenario(s, 0.3, delays=(0.0,), engine="python") for s in range(3)]
    summ = summarise_campaign(outs)
    assert summ.n_scenarios == 3 and summ.n_ok + summ.n_violation + summ.n_error == 3
    assert summ.n_violation == 0 and summ.violating_samples == 0
    errs = sorted(0.5 * sum(o.report.mean_abs_error) for o in outs if o.report is not None)
    assert summ.error_max == pytest.approx(errs[-1])
    assert summ.error_p50 == pytest.approx(errs[1])
    assert summ.error_p90 == pytest.approx(errs[1] + 0.8 * (errs[2] - errs[1]))
    assert summ.error_mean == pytest.approx(sum(errs) / 3)
    row = outs[0].row()
    assert row["status"] == outs[0].status and "max_force_ratio" in row


def test_diverging_run_stops_loudly_within_limits() -> None:
    """Seed 10 (5 robots, light object, 50 ms bus delay, saturated throughout) makes the gains
    diverge: the controller raises instead of commanding an absurd force, and every force it
    applied before stopping was inside the limits."""
    case = random_case(10, duration=1.0)
    assert case.params["delay"] == 0.05
    with pytest.raises(Da3cError, match="diverged"):
        simulate_perturbed(case, engine="python")
    pr = simulate_perturbed(case, truncate=True, engine="python")
    assert "diverged" in pr.error and 0 < pr.run.t[-1] < 1.0
    rep = check_safety(pr)
    assert rep.ok and _independent_violations(case, pr) == 0
    out = run_random_scenario(10, duration=1.0, engine="python")
    assert out.status.startswith("error") and out.params["t_stop"] == pr.run.t[-1]
    summ = summarise_campaign([out, run_random_scenario(0, duration=0.3, engine="python")])
    assert summ.n_error == 1 and summ.n_ok == 1 and np.isfinite(summ.error_max)
