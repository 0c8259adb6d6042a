"""E3 (paper Sec. V-A-3): the planar arms with and without manipulability optimisation.

12 s horizon (one lap of the circle); full 36 s numbers in docs/experiments.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.experiments.e3 import run_e3, summarise

DUR = 12.0


@pytest.fixture(scope="module")
def runs():
    # the generated engine (equal to the Python engine: tests/test_generated_arms.py)
    return run_e3("e3", duration=DUR, engine="generated")


@pytest.fixture(scope="module")
def summary(runs):
    return summarise(runs)


def test_optimisation_balances_the_axes(summary) -> None:
    w = max(summary["with"]["mean_abs_deviation"])
    wo = max(summary["without"]["mean_abs_deviation"])
    assert w <= 0.7 * wo  # paper: 0.0143 vs 0.0301 on the worse axis


def test_joint_torques_within_limits(runs) -> None:
    for r in runs.values():
        assert r.tau is not None and r.tau_max is not None
        # τ = bias + Jᵀ F_applied, logged per step: the box inside the polytope guarantees it
        assert np.all(np.abs(r.tau) <= r.tau_max[None] * (1 + 1e-9))


def test_arms_stay_on_grasp_points(runs) -> None:
    from da3c_opt.robots import load
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario("e3")
    assert sc.arms is not None
    robots = [load(m) for m in sc.arms.models]
    for r in runs.values():
        assert r.q is not None
        for k in (0, r.t.size // 2, r.t.size - 1):
            c, s = np.cos(r.pose[k, 2]), np.sin(r.pose[k, 2])
            R = np.array([[c, -s], [s, c]])
            for j, robot in enumerate(robots):
                target = r.pose[k, :2] + R @ sc.team.grasp_points[j]
                ee = sc.arms.bases[j] + robot.ee_position(r.q[k, j])[:2]
                assert np.linalg.norm(ee - target) < 1e-3  # [m]


def test_optimisation_raises_the_weak_axis_capability(summary) -> None:
    for name in ("B", "C"):
        assert summary["with"]["mean_F_kmax"][name][1] > summary["without"]["mean_F_kmax"][name][1]


def test_polytope_saturation_keeps_torques_within_limits() -> None:
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import load_scenario

    r = simulate(load_scenario("e3"), "without", saturation="polytope", duration=3.0)
    assert r.tau is not None and r.tau_max is not None
    assert np.all(np.abs(r.tau) <= r.tau_max[None] * (1 + 1e-7))
