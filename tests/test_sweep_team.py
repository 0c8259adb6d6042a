"""Sweep target ``e2``: rows equal direct runs of the team simulator with the same settings."""

from __future__ import annotations

import dataclasses

import pytest

from da3c_opt.errors import ScenarioError, UnknownNameError
from da3c_opt.sweep import expand, get_target, read_table, run_sweep, spec_from_dict

pytest.importorskip("da3c_opt.team.loop")


def test_e2_rows_equal_direct_simulations(tmp_path):
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.metrics import run_summary
    from da3c_opt.team.scenario import load_scenario

    spec = spec_from_dict(
        {
            "target": "e2",
            "seed": 8,
            "base": {"duration": 0.6, "drop": 0.3},
            "parameters": {
                "variant": {"grid": ["aware", "agnostic"]},
                "mass": {"grid": [12.0, 30.0]},
                "F_max_scale": {"grid": [0.7]},
            },
        }
    )
    s = run_sweep(spec, tmp_path, workers=2, progress=False, plot=False)
    assert s.n_ok == 4, s.failures
    base = load_scenario("e2")
    for row, run in zip(read_table(tmp_path / "results.csv"), expand(spec), strict=True):
        p = run.params
        sc = dataclasses.replace(
            base,
            duration=0.6,
            object=dataclasses.replace(base.object, mass=p["mass"]),
            team=dataclasses.replace(base.team, F_max=base.team.F_max * 0.7),
            bus=dataclasses.replace(base.bus, drop=0.3, seed=run.seed % 2**31),
        )
        direct = run_summary(
            simulate(sc, p["variant"], aware=p["variant"] == "aware", engine="auto")
        )
        assert row.metric("mean_abs_error_x") == direct["mean_abs_error"][0]
        assert row.metric("mean_abs_error_y") == direct["mean_abs_error"][1]
        assert row.metric("mean_abs_deviation_y") == direct["mean_abs_deviation"][1]
        assert row.metric("max_force_ratio") == direct["max_force_ratio"]
        assert row.metric("messages") == direct["messages"]
        if p["variant"] == "agnostic":
            assert row.metric("messages") == 0  # no deficiency feedback


def test_team_target_parameters_come_from_the_scenario_file():
    t = get_target("e2")
    assert t.defaults["mass"] == 20.0 and t.defaults["variant"] == "aware"
    assert set(t.parameters["variant"].choices or ()) == {"aware", "agnostic"}
    with pytest.raises(ScenarioError, match="drop"):
        spec_from_dict({"target": "e2", "base": {"drop": 1.0}})
    with pytest.raises(UnknownNameError, match="aware"):
        spec_from_dict({"target": "e2", "parameters": {"variant": {"grid": ["with"]}}})


@pytest.mark.parametrize("scenario", ["e3", "e4"])
def test_e3_e4_rows_equal_direct_simulations(tmp_path, scenario):
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.metrics import run_summary
    from da3c_opt.team.scenario import load_scenario

    target = get_target(scenario)
    variants = list(target.parameters["variant"].choices or ())
    # E3 on the Python engine: its generated runs are compared in test_generated_arms.py, and
    # four compiles (aware/agnostic x with/without) would dominate this test
    eng = "python" if scenario == "e3" else "auto"
    spec = spec_from_dict(
        {
            "target": scenario,
            "seed": 2,
            "base": {"duration": 0.3, "friction": 0.15, "engine": eng},
            "parameters": {"variant": {"grid": variants}},
        }
    )
    s = run_sweep(spec, tmp_path, workers=2, progress=False, plot=False)
    assert s.n_ok == 2, s.failures
    base = load_scenario(scenario)
    for row, run in zip(read_table(tmp_path / "results.csv"), expand(spec), strict=True):
        v = run.params["variant"]
        sc = dataclasses.replace(
            base,
            duration=0.3,
            object=dataclasses.replace(base.object, friction=0.15),
            bus=dataclasses.replace(base.bus, seed=run.seed % 2**31),
        )
        if v in ("with", "without"):
            tr = simulate(sc, v, aware=True, optimise=v == "with", engine=eng)
        else:
            tr = simulate(sc, v, aware=v == "aware", engine=eng)
        direct = run_summary(tr)
        assert row.metric("mean_abs_error_x") == direct["mean_abs_error"][0]
        assert row.metric("mean_abs_deviation_y") == direct["mean_abs_deviation"][1]
        assert row.metric("max_force_ratio") == direct["max_force_ratio"]
        if tr.tau is not None:
            import numpy as np

            ratio = float(np.max(np.abs(tr.tau) / np.asarray(tr.tau_max)[None, :, :]))
            assert row.metric("max_torque_ratio") == ratio
            assert ratio <= 1.0 + 1e-9  # E3's invariant: the arms stay within their limits
