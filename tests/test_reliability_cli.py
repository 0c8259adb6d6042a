"""``da3c reliability`` and the robust-adaptation settings of scenario files and CLIs."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from da3c_opt.cli import main
from da3c_opt.errors import Da3cError, ScenarioError
from da3c_opt.reliability import random_case, run_random_scenario
from da3c_opt.team.controllers import adaptive_config
from da3c_opt.team.scenario import builtin_scenario_text, scenario_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def e2_dict():
    return tomllib.loads(builtin_scenario_text("e2"))


def test_scenario_adaptation_keys_build_the_law():
    d = e2_dict()
    d["controller"].update(
        adaptation="robust",
        nu=5.0,
        projection_bounds={"K_x": 3.0},
        exchange="compensate",
        max_message_age=0.2,
    )
    cfg = adaptive_config(scenario_from_dict(d), aware=True)
    law, policy = cfg.adaptation, cfg.exchange
    assert (law.name, law.nu, law.sigma) == ("robust", 5.0, 0.0)
    assert law.bounds is not None and (law.bounds.K_x, law.bounds.K_f) == (3.0, 2.0)
    assert (policy.mode, policy.max_age) == ("compensate", 0.2)
    plain = adaptive_config(scenario_from_dict(e2_dict()), aware=True)
    assert plain.adaptation.name == "paper" and plain.adaptation.bounds is None
    assert plain.exchange.mode == "paper"


@pytest.mark.parametrize(
    "changes, path",
    [
        ({"adaptation": "magic"}, "controller.adaptation"),
        ({"adaptation": "paper", "sigma": 0.1}, "controller.sigma"),
        (
            {"adaptation": "paper", "projection_bounds": {"K_x": 1.0}},
            "controller.projection_bounds",
        ),
        (
            {"adaptation": "robust", "projection_bounds": {"K_q": 1.0}},
            "controller.projection_bounds",
        ),
        (
            {"adaptation": "robust", "projection_bounds": {"K_x": -1.0}},
            "controller.projection_bounds.K_x",
        ),
        ({"adaptation": "sigma", "sigma": -0.1}, "controller.sigma"),
        ({"exchange": "oracle"}, "controller.exchange"),
        ({"max_message_age": 0.0}, "controller.max_message_age"),
        ({"max_message_age": "1"}, "controller.max_message_age"),
    ],
)
def test_scenario_bad_adaptation_keys(changes, path):
    d = e2_dict()
    d["controller"].update(changes)
    with pytest.raises(ScenarioError, match=path.replace(".", r"\.")):
        scenario_from_dict(d)


def test_projection_bound_excluding_initial_gains_stops_the_simulation_before_it_runs():
    from da3c_opt.team.loop import simulate

    d = e2_dict()
    d["controller"].update(adaptation="projection", projection_bounds={"K_r": 0.1})
    with pytest.raises(Da3cError, match=r"projection_bounds\.K_r"):
        simulate(scenario_from_dict(d), "aware", duration=0.01)


def test_random_case_same_team_for_every_law():
    """The draw does not depend on the law: same seed, same team, delay and drop."""
    a = random_case(7, 1.0, delays=(0.0, 0.1), drops=(0.0, 0.5))
    b = random_case(7, 1.0, delays=(0.0, 0.1), drops=(0.0, 0.5), adaptation="robust")
    assert a.params == b.params
    assert a.scenario.controller.adaptation == "paper"
    assert b.scenario.controller.adaptation == "robust"
    with pytest.raises(Da3cError, match="drops"):
        random_case(7, 1.0, drops=(1.0,))
    with pytest.raises(Da3cError, match="delays"):
        random_case(7, 1.0, delays=(float("nan"),))


def test_reliability_safety_json_matches_direct_runs(tmp_path, capsys):
    """The CLI's counts and error quantiles equal those of run_random_scenario called
    directly on the same seeds (the sweep path adds nothing); a second call resumes."""
    argv = ["reliability", "safety", "--scenarios", "3", "--duration", "0.2"]
    argv += ["--delays", "0,0.1", "--drops", "0,0.5", "--adaptation", "robust", "--seed0", "5"]
    argv += ["--json", "--no-progress", "--out", str(tmp_path / "s")]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    keys = {"scenarios", "diverged", "violating_runs", "error", "adaptation", "delays", "drops"}
    assert keys <= set(out)
    assert out["scenarios"] == 3 and out["adaptation"] == "robust"
    assert out["delays"] == [0.0, 0.1] and out["drops"] == [0.0, 0.5]
    direct = [
        run_random_scenario(s, 0.2, delays=(0.0, 0.1), drops=(0.0, 0.5), adaptation="robust")
        for s in (5, 6, 7)
    ]
    errs = [0.5 * sum(o.report.mean_abs_error) for o in direct if o.status == "ok"]
    assert out["diverged"] == sum(o.status.startswith("error") for o in direct)
    assert out["violating_runs"] == sum(o.status == "violation" for o in direct)
    assert out["error"]["max"] == pytest.approx(max(errs), rel=1e-9)
    assert out["error"]["p50"] == pytest.approx(float(np.percentile(errs, 50)), rel=1e-9)
    by_delay = out["by_delay"]
    assert sum(b["scenarios"] for b in by_delay.values()) == 3
    assert {float(k) for k in by_delay} == {o.params["delay"] for o in direct}
    assert main(argv) == 0  # resumed: same answer from the table
    assert json.loads(capsys.readouterr().out)["error"] == out["error"]


@pytest.mark.parametrize(
    "argv, name",
    [
        (["safety", "--adaptation", "magic"], "--adaptation"),
        (["safety", "--exchange", "later"], "--exchange"),
        (["safety", "--delays", "0,-0.05"], "--delays"),
        (["safety", "--delays", "inf"], "--delays"),
        (["safety", "--delays", "0,x"], "--delays"),
        (["safety", "--drops", "1.0"], "--drops"),
        (["safety", "--scenarios", "0"], "--scenarios"),
        (["safety", "--duration", "nan"], "--duration"),
        (["safety", "--engine", "fortran"], "--engine"),
        (["faults", "--faults", "meteor"], "--faults"),
        (["faults", "--saturations", "cube"], "--saturations"),
        (["faults", "--t-fault", "40"], "--duration"),
        ([], "KIND"),
    ],
)
def test_reliability_bad_input_is_one_line(argv, name, capsys, tmp_path):
    assert main(["reliability", *argv, "--out", str(tmp_path)] if argv else ["reliability"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--adaptation", "magic"], "--adaptation"),
        (["--delay", "inf"], "--delay"),
        (["--delay", "-0.1"], "--delay"),
        (["--drop", "1"], "--drop"),
    ],
)
def test_sim_bad_adaptation_and_bus_settings(argv, name, capsys):
    assert main(["sim", "e2", "--duration", "0.01", "--no-plot", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0]
