"""Evaluation metrics on synthetic logs with hand-computed answers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.metrics import (
    controller_metrics,
    desired_path,
    optimality_ratio,
    path_error,
    saturated_fraction,
    windup,
)


@dataclass
class FakeRun:
    t: Any
    pose: Any
    xdot: Any
    xdot_des: Any
    xdot_team_ref: Any
    F_nominal: Any
    F_applied: Any
    F_max: Any
    active: Any
    messages: int = 7
    bytes: int = 99
    tau: Any = None
    tau_max: Any = None


def _run() -> FakeRun:
    # 4 samples, dt = 0.5 s, 2 robots
    t = np.arange(4) * 0.5
    xdot_des = np.zeros((4, 3))
    xdot = np.array([[0.0, 0, 0], [1.0, -1, 0], [-1.0, 0, 0], [2.0, 1, 0]])
    ref = xdot.copy()
    ref[3, 0] = 0.0  # own reference differs only at the last sample, by 2 on x
    pose = np.zeros((4, 3))
    pose[:, 0] = [0.0, 0.3, 0.0, -0.4]
    pose[:, 1] = [0.0, 0.4, 0.0, 0.0]
    F_max = np.ones((4, 2, 2))
    F_nom = np.zeros((4, 2, 2))
    F_nom[1, 0, 0] = 3.0  # 2 N beyond the limit for one step
    F_nom[2, 1, 1] = -1.5  # 0.5 N beyond, but robot 1 is off at step 2
    F_app = np.clip(F_nom, -1.0, 1.0)
    active = np.ones((4, 2), dtype=bool)
    active[2, 1] = False
    return FakeRun(t, pose, xdot, xdot_des, ref, F_nom, F_app, F_max, active)


def test_controller_metrics_hand_computed() -> None:
    m = controller_metrics(_run())
    dev = m["deviation_from_desired"]
    np.testing.assert_allclose(dev["mean_abs"], [1.0, 0.5])
    np.testing.assert_allclose(dev["rms"], [np.sqrt(6 / 4), np.sqrt(2 / 4)])
    own = m["error_vs_own_reference"]
    np.testing.assert_allclose(own["mean_abs"], [0.5, 0.0])
    assert m["commanded_force_ratio_max"] == pytest.approx(3.0)  # the inactive 1.5 not counted
    assert m["applied_force_ratio_max"] == pytest.approx(1.0)
    # active robot-steps: 7; at the limit: one (step 1, robot 0)
    assert m["saturated_fraction"] == pytest.approx(1 / 7)
    assert m["windup"] == pytest.approx(2.0 * 0.5)
    # desired path stays at the origin: offsets 0, 0.5, 0, 0.4
    assert m["path_error"] == pytest.approx({"mean": 0.225, "max": 0.5, "final": 0.4})
    assert m["messages"] == 7 and m["bytes"] == 99
    assert m["torque_ratio_max"] is None


def test_window_and_torque() -> None:
    run = _run()
    run.tau = np.full((4, 2, 1), 0.5)
    run.tau[3, 1, 0] = -1.2
    run.tau_max = np.array([[1.0], [2.0]])
    m = controller_metrics(run, t_from=1.0)
    np.testing.assert_allclose(m["deviation_from_desired"]["mean_abs"], [1.5, 0.5])
    assert m["path_error"]["mean"] == pytest.approx(0.2)
    assert m["torque_ratio_max"] == pytest.approx(0.6)
    assert m["windup"] == 0.0  # the only excess of an active robot was at t = 0.5
    with pytest.raises(InvalidInputError, match="t_from"):
        controller_metrics(run, t_from=5.0)


def test_desired_path_integrates_circle() -> None:
    t = np.linspace(0.0, 12.0, 6001)
    r, w = 0.1, np.pi / 6
    v = np.stack([-r * w * np.sin(w * t), r * w * np.cos(w * t)], axis=1)
    p = desired_path(t, v, np.zeros(3))
    exact = np.stack([r * (np.cos(w * t) - 1), r * np.sin(w * t)], axis=1)
    # trapezoid error bound T h^2 max|v''| / 12 = 12 * 0.002^2 * r w^3 / 12 < 6e-8 m
    np.testing.assert_allclose(p, exact, rtol=0, atol=6e-8)
    # a run exactly on the path has no path error; shifted by 3 cm it has 3 cm everywhere
    pose = np.zeros((t.size, 3))
    pose[:, :2] = exact
    assert path_error(t, pose, v)["max"] < 6e-8
    pose[1:, 1] += 0.03
    e = path_error(t, pose, v)
    assert e["final"] == pytest.approx(0.03, abs=1e-7)
    assert e["mean"] == pytest.approx(0.03 * (t.size - 1) / t.size, abs=1e-7)


def test_saturation_windup_units() -> None:
    F = np.array([[[1.0, 0.2]], [[-0.5, 0.0]]])
    Fm = np.ones((2, 1, 2))
    act = np.ones((2, 1), dtype=bool)
    assert saturated_fraction(F, Fm, act) == 0.5
    assert saturated_fraction(F, Fm, np.zeros((2, 1), dtype=bool)) == 0.0
    assert windup(3 * F, Fm, act, 0.1) == pytest.approx((2.0 + 0.5) * 0.1)


def test_optimality_ratio() -> None:
    c = {"deviation_from_desired": {"mean_abs": [0.02, 0.001], "rms": [0.03, 0.01]}}
    o = {"deviation_from_desired": {"mean_abs": [0.01, 2e-6], "rms": [0.03, 1e-12]}}
    r = optimality_ratio(c, o)
    assert r["mean_abs"] == [2.0, pytest.approx(500.0)]
    assert r["rms"] == [1.0, None]  # the oracle tracks exactly there: no ratio


def test_heatmap_grid_from_table(tmp_path) -> None:
    from da3c_opt.evaluation.figures import PANELS, grid, heatmaps, read_rows

    p = tmp_path / "results.csv"
    cols = [c for pair in PANELS.values() for c in pair]
    extra = ",".join(f"metric.{c}" for c in cols)
    fill = ",".join("1.5" for _ in cols)
    head = f"status,param.gamma_scale,param.f,metric.a_x,metric.a_y,{extra}\n"
    body = "".join(
        f"{r},{fill}\n" for r in ("ok,1.0,load,1,3", "ok,0.0,load,5,5", "ok,1.0,viscous,2,2")
    )
    body += "failed,10.0,load,,," + ",".join("" for _ in cols) + "\n"
    p.write_text(head + body)
    rows = read_rows(p)
    assert len(rows) == 3
    rl, cl, val = grid(rows, "gamma_scale", "f", ("a_x", "a_y"))
    assert rl == ["1", "tuned"] and cl == ["load", "viscous"]  # the tuned gains (0) last
    np.testing.assert_array_equal(val[0], [2.0, 2.0])
    assert val[1, 0] == 5.0 and np.isnan(val[1, 1])
    with pytest.raises(InvalidInputError, match="row_param"):
        grid(rows, "nope", "f", ("a_x",))
    png = heatmaps(p, "gamma_scale", "f", tmp_path / "h.png")
    assert png.stat().st_size > 1000


def test_heatmap_optimality_ratio_over_the_binding_axes(tmp_path) -> None:
    """An axis the oracle tracks exactly (deviation 0: the limit never binds) has no ratio: the
    cell is the other axis's ratio, "n/a" when neither binds; diverged runs say which."""
    from da3c_opt.evaluation.figures import grid, heatmaps, read_rows

    p = tmp_path / "results.csv"
    head = "status,error,param.g,param.f,metric.dev_oracle_x,metric.dev_oracle_y,"
    head += "metric.ratio_aware_x,metric.ratio_aware_y\n"
    body = "ok,,1.0,load,0.0,0.002,4884.7,3.5\n"  # x exact: y's ratio only
    body += "ok,,1.0,viscous,0.001,0.002,2.0,3.0\n"  # both bind: their mean
    body += "ok,,10.0,load,0.0,0.0,7.0,9.0\n"  # neither binds: n/a
    body += "failed,DivergenceError: agnostic: adaptive gains at t = 2 s: ...,10.0,viscous,,,,\n"
    rest = (
        "ratio_agnostic_x",
        "ratio_agnostic_y",
        "agnostic_over_aware_x",
        "agnostic_over_aware_y",
    )
    head = head[:-1] + "".join(f",metric.{c}" for c in rest) + "\n"
    body = "".join(
        line + (",1.0" * 4 if line.startswith("ok") else ",,,,") + "\n"
        for line in body.splitlines()
    )
    p.write_text(head + body)
    notes: dict = {}
    rl, cl, val = grid(
        read_rows(p, ok_only=False), "g", "f", ("ratio_aware_x", "ratio_aware_y"), notes
    )
    assert rl == ["1", "10"] and cl == ["load", "viscous"]
    assert val[0, 0] == 3.5 and val[0, 1] == 2.5
    assert np.isnan(val[1]).all() and notes == {(1, 0): "n/a", (1, 1): "div. ag"}
    assert heatmaps(p, "g", "f", tmp_path / "h.png").stat().st_size > 1000
    # 0 means "the tuned gains" only on the gain axis (a 0 s delay is a delay)
    rows = [{"param.delay": d, "param.f": "load", "metric.a": "1"} for d in ("0.1", "0.0")]
    assert grid(rows, "delay", "f", ("a",))[0] == ["0", "0.1"]
