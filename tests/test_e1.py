"""Experiment E1 (paper Sec. V-A-1) on a short horizon: the issue's checks, the scenario file,
and the CLI contract (``--json`` keys, output files)."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from da3c_opt.capability import max_force_along
from da3c_opt.cli import sim_e1 as e1
from da3c_opt.errors import InvalidInputError, ScenarioError
from da3c_opt.experiments.e1 import (
    e1_scenario_from_dict,
    ee_world,
    load_e1_scenario,
    object_motion,
    run_e1,
)
from da3c_opt.robots import load


@pytest.fixture(scope="module")
def short_run():
    sc = load_e1_scenario().with_duration(1.0)  # 500 steps at 500 Hz
    return run_e1(sc, record_every=25)


def test_e1_checks_on_short_horizon(short_run):
    summary = short_run.summary()["arms"]
    assert set(summary) == {"A", "B", "C"}
    for name, a in summary.items():
        assert a["capability_with"] >= 1.2 * a["capability_without"], name
        assert a["distance_end"] <= 0.5 * a["distance_start"], name
        assert a["task_error_max"] < 1e-3, name


def test_e1_end_effectors_follow_the_object(short_run):
    sc = short_run.scenario
    p_end, _ = object_motion(sc, sc.duration)
    assert np.allclose(p_end, [-0.1, -0.2])
    for arm, wi, wo in zip(sc.arms, short_run.with_, short_run.without, strict=True):
        robot = load(arm.model)
        for run in (wi, wo):
            x = ee_world(robot, arm.base, run.q[-1])
            assert np.linalg.norm(x - (p_end + arm.grasp)) < 1e-4
        # the recorded capability is the closed-form directional maximum at that configuration
        cap = max_force_along(robot.task_jacobian(wi.q[-1]), robot.tau_max, sc.F_t).magnitude
        assert wi.capability[-1] == pytest.approx(cap)
        # both runs start from the same configuration
        assert np.allclose(wi.q[0], wo.q[0])


def test_e1_torque_limits_from_the_paper():
    sc = load_e1_scenario()
    taus = {a.name: load(a.model).tau_max for a in sc.arms}
    assert np.allclose(taus["A"], 0.8) and np.allclose(taus["B"], 0.6)
    assert np.allclose(taus["C"], 0.6)
    assert sc.dt == pytest.approx(1 / 500)


def test_e1_scenario_errors():
    good = {
        "simulation": {"dt": 0.002, "duration": 1.0},
        "object": {"start": [0, 0], "goal": [-0.1, -0.2]},
        "task": {"F_t": [-0.1, -0.2], "c_f": 0.3},
        "tracking": {"gain": 3.0, "feedback": 250.0, "damping": 1e-3},
        "arms": [
            {
                "name": "A",
                "model": "planar4_a",
                "base": [0.3, 0.3],
                "grasp": [0, 0],
                "seed": [0] * 4,
            }
        ],
    }
    assert e1_scenario_from_dict(good).c_f == 0.3
    bad_key = {**good, "task": {**good["task"], "colour": 1}}
    with pytest.raises(ScenarioError, match="task"):
        e1_scenario_from_dict(bad_key)
    bad_cf = {**good, "task": {**good["task"], "c_f": 1.5}}
    with pytest.raises(ScenarioError, match="c_f"):
        e1_scenario_from_dict(bad_cf)
    bad_base = {**good, "arms": [{**good["arms"][0], "base": [0.3]}]}
    with pytest.raises(ScenarioError, match="base"):
        e1_scenario_from_dict(bad_base)
    with pytest.raises(ScenarioError, match="gain"):
        e1_scenario_from_dict({**good, "tracking": {"feedback": 1.0, "damping": 0.0}})


def test_e1_cli_json_and_outputs(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out")
    e1.add_arguments(parser)
    args = parser.parse_args(["--json", "--out", str(tmp_path), "--duration", "0.1", "--no-plot"])
    assert e1.run(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"arms", "converged", "task_error_tolerance"} and data["converged"]
    assert set(data["arms"]) == {"A", "B", "C"}
    keys = {"capability_with", "capability_without", "distance_start", "distance_end"}
    for a in data["arms"].values():
        assert set(a) == keys | {"task_error_max"}
        assert all(np.isfinite(v) for v in a.values())
    table = np.genfromtxt(tmp_path / "e1_timeseries.csv", delimiter=",", names=True)
    assert table["t"][-1] == pytest.approx(0.1)
    assert table["A_capability_with"][-1] == pytest.approx(data["arms"]["A"]["capability_with"])
    npz = np.load(tmp_path / "e1_timeseries.npz")
    assert npz["B_q_with"].shape[1] == 4
    assert json.loads((tmp_path / "e1_summary.json").read_text()) == data


def test_e1_joints_stay_within_urdf_limits(short_run):
    for arm, wi, wo in zip(
        short_run.scenario.arms, short_run.with_, short_run.without, strict=True
    ):
        robot = load(arm.model)
        for run in (wi, wo):
            assert np.all(run.q >= robot.q_lower) and np.all(run.q <= robot.q_upper)


def test_e1_qp_method_meets_checks_and_limits():
    sc = load_e1_scenario().with_duration(1.0).with_method("qp")
    res = run_e1(sc, record_every=1)
    for name, a in res.summary()["arms"].items():
        assert a["capability_with"] >= 1.2 * a["capability_without"], name
        assert a["distance_end"] <= 0.5 * a["distance_start"], name
        assert a["task_error_max"] < 1e-3, name
    for arm, run in zip(sc.arms, res.with_, strict=True):
        robot = load(arm.model)
        speed = np.abs(np.diff(run.q, axis=0)) / sc.dt
        assert np.all(speed <= robot.v_max + 1e-9)  # 3 rad/s, which the velocity law exceeds
        assert np.all(run.q >= robot.q_lower + 0.02 - 1e-9)
        assert np.all(run.q <= robot.q_upper - 0.02 + 1e-9)


def test_e1_method_errors():
    with pytest.raises(ScenarioError, match="method"):
        e1_scenario_from_dict(
            {
                "simulation": {"dt": 0.002, "duration": 1.0},
                "object": {"start": [0, 0], "goal": [-0.1, -0.2]},
                "task": {"F_t": [1, 0], "c_f": 0.3},
                "tracking": {"gain": 1.0, "feedback": 1.0, "damping": 0.0, "method": "mpc"},
                "arms": [],
            }
        )
    with pytest.raises(InvalidInputError, match="method"):
        load_e1_scenario().with_method("mpc")
