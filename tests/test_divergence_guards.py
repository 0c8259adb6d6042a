"""No silent divergence: unstable steps refused at load time, a diverging controller stopped at a
plausibility bound, and E1 reports whether it converged."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.cli import main
from da3c_opt.control import guards
from da3c_opt.errors import DivergenceError, ScenarioError
from da3c_opt.experiments.e1 import SCENARIO_PATH, load_e1_scenario
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "da3c_opt" / "scenarios"


def _with_dt(name: str, dt: float, tmp_path: Path) -> Path:
    text = (SCENARIOS / f"{name}.toml").read_text()
    text, n = re.subn(r"(?m)^dt = [0-9.e-]+", f"dt = {dt!r}", text)
    assert n == 1
    p = tmp_path / f"{name}_dt.toml"
    p.write_text(text)
    return p


def test_team_step_beyond_the_reference_model_bound_is_refused(tmp_path):
    sc = load_scenario("e2")
    n = sc.nominal_object
    tau = min(n.mass / n.mu_l, n.inertia / n.mu_r)  # 20/39.2 s
    ok = load_scenario(_with_dt("e2", 0.99 * 2 * tau, tmp_path))  # just inside: accepted
    assert ok.dt == pytest.approx(0.99 * 2 * tau)
    with pytest.raises(ScenarioError, match="reference model time constant") as info:
        load_scenario(_with_dt("e2", 1.01 * 2 * tau, tmp_path))
    assert info.value.argument == "simulation.dt"
    assert f"{2 * tau:.4g} s" in str(info.value)  # the bound itself is named


def test_forward_euler_bound_is_the_real_stability_limit():
    # ẋ = −x/τ with forward Euler: |1 − dt/τ| < 1 exactly when dt < 2τ
    for ratio, stable in ((1.99, True), (2.01, False)):
        x = 1.0
        for _ in range(2000):
            x *= 1.0 - ratio
        assert (abs(x) < 1.0) == stable
    # classical RK4: amplification 1 − z + z²/2 − z³/6 + z⁴/24 at z = dt/τ
    for ratio, stable in ((2.78, True), (2.79, False)):
        g = 1 - ratio + ratio**2 / 2 - ratio**3 / 6 + ratio**4 / 24
        assert (abs(g) < 1.0) == stable


def test_reference_sampled_below_nyquist(tmp_path):
    text = (
        (SCENARIOS / "e2.toml")
        .read_text()
        .replace("omega = [0.4, 0.3, 0.0]", "omega = [40.0, 0.3, 0.0]")
    )
    text = re.sub(r"(?m)^dt = [0-9.e-]+", "dt = 0.1", text)
    p = tmp_path / "fast.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match="omega 40 rad/s"):
        load_scenario(p)


def test_e1_step_beyond_the_feedback_bound_is_refused(tmp_path):
    sc = load_e1_scenario()
    with pytest.raises(ScenarioError, match=r"1/feedback K_p .* = 0.008 s"):
        load_e1_scenario(_with_dt_e1(tmp_path, 2.01 / sc.feedback))
    assert load_e1_scenario(_with_dt_e1(tmp_path, 1.99 / sc.feedback)).dt < 2 / sc.feedback


def _with_dt_e1(tmp_path: Path, dt: float) -> Path:
    text, n = re.subn(r"(?m)^dt = [0-9.e-]+", f"dt = {dt!r}", SCENARIO_PATH.read_text())
    assert n == 1
    p = tmp_path / "e1_dt.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("engine", ["python", "generated"])
def test_diverging_controller_is_stopped_at_the_plausibility_bound(monkeypatch, engine):
    # dt = 0.25 s passes the step bounds (they concern the object and the reference model) but
    # the adaptation diverges; the run must stop once |F| > 1e3 F_max, naming robot and time
    sc = dataclasses.replace(load_scenario("e2"), dt=0.25)
    if engine == "generated":
        from da3c_opt.symbolic.codegen import find_compiler

        if find_compiler() is None:
            pytest.skip("no C compiler")
    with pytest.raises(DivergenceError) as info:
        simulate(sc, "aware", duration=20.0, engine=engine)
    err = info.value
    assert err.quantity == "nominal force" and err.robot in sc.team.names
    assert "1000 x F_max" in str(err) and f"t = {err.t:.6g} s" in str(err)
    # ground truth: up to the step before, every nominal force is within the bound ...
    before = simulate(sc, "aware", duration=err.t - sc.dt, engine=engine)
    F_max = float(np.max(sc.team.F_max))
    assert np.max(np.abs(before.F_nominal)) <= guards.FORCE_FACTOR * F_max
    # ... and the old guard (|F| >= 1e100 only) would have integrated on, to a later time
    if engine == "python":
        monkeypatch.setattr(guards, "FORCE_FACTOR", np.inf)
        with pytest.raises(DivergenceError) as late:
            simulate(sc, "aware", duration=20.0, engine="python")
        assert late.value.t > err.t
    else:  # the generated engine stops at the same step, on the same robot, as the reference
        with pytest.raises(DivergenceError) as ref:
            simulate(sc, "aware", duration=20.0, engine="python")
        assert (ref.value.robot, ref.value.t) == (err.robot, err.t)


def test_check_force_units():
    guards.check_force("A", 0.0, np.array([999.0, -1000.0]), np.array([1.0, 1.0]))
    with pytest.raises(DivergenceError, match=r"A: nominal force at t = 1.5 s"):
        guards.check_force("A", 1.5, np.array([1000.1, 0.0]), np.array([1.0, 1.0]))
    with pytest.raises(DivergenceError):
        guards.check_force("A", 0.0, np.array([np.nan, 0.0]), None)


def test_e1_out_of_reach_reports_not_converged(tmp_path, capsys):
    text = SCENARIO_PATH.read_text().replace("goal = [-0.1, -0.2]", "goal = [-1.0, -2.0]")
    far = tmp_path / "far.toml"
    far.write_text(text)
    out = tmp_path / "out"
    rc = main(
        ["sim", "e1", "--scenario", str(far), "--json", "--no-plot", "--duration", "1.0"]
        + ["--record-every", "50", "--out", str(out)]
    )
    cap = capsys.readouterr()
    assert rc == 2
    data = json.loads(cap.out)
    assert data["converged"] is False
    worst = max(a["task_error_max"] for a in data["arms"].values())
    assert worst > data["task_error_tolerance"]  # the flag agrees with the errors it summarises
    assert cap.err.count("\n") == 1 and "did not converge" in cap.err
    assert json.loads((out / "e1_summary.json").read_text()) == data
