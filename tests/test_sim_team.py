"""Team simulator: communication only when saturated, lossy bus stays bounded, isolation, CLI."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.team.loop import simulate
from da3c_opt.team.metrics import max_force_ratio, mean_abs
from da3c_opt.team.scenario import BusSpec, load_scenario

DUR = 8.0  # [s] short horizon: E2's force reference saturates 1 N robots from t ≈ 2 s


@pytest.fixture(scope="module")
def e2():
    return load_scenario("e2")


def test_no_messages_while_no_robot_saturates(e2) -> None:
    big = dataclasses.replace(e2, team=dataclasses.replace(e2.team, F_max=np.full((3, 2), 50.0)))
    r = simulate(big, "aware", duration=DUR)
    assert r.messages == 0 and r.bytes == 0
    assert not r.sent.any()
    assert np.all(r.deficiency == 0.0)
    np.testing.assert_array_equal(r.F_applied, r.F_nominal)
    # every robot's reference copy equals the unmodified (desired) reference model
    for k in range(3):
        np.testing.assert_allclose(r.xdot_ref[:, k], r.xdot_des, atol=1e-4)


def test_messages_exactly_when_saturated(e2) -> None:
    r = simulate(e2, "aware", duration=DUR)
    sat = np.any(r.deficiency != 0.0, axis=2)
    np.testing.assert_array_equal(r.sent, sat)
    assert r.messages == int(sat.sum()) > 0
    assert max_force_ratio(r.F_applied, r.F_max, r.active) <= 1.0 + 1e-12


def test_agnostic_sends_nothing_and_is_clipped(e2) -> None:
    r = simulate(e2, "agnostic", aware=False, duration=DUR)
    assert r.messages == 0
    np.testing.assert_allclose(r.F_applied, np.clip(r.F_nominal, -r.F_max, r.F_max))


def test_lossy_bus_run_stays_bounded(e2) -> None:
    lossless = simulate(e2, "aware", duration=DUR)
    lossy = simulate(e2, "aware", bus=BusSpec(drop=0.5, delay=0.0, seed=3), duration=DUR)
    err0 = mean_abs(lossless.xdot[:, :2], lossless.xdot_team_ref[:, :2])
    err = mean_abs(lossy.xdot[:, :2], lossy.xdot_team_ref[:, :2])
    assert np.all(np.isfinite(lossy.xdot))
    assert np.max(np.abs(lossy.xdot[:, :2])) < 2.0 * np.max(np.abs(lossy.xdot_des[:, :2]))
    assert np.max(err) < 0.02  # bounded (reported in docs/experiments.md)
    assert np.max(err) >= np.max(err0) * 0.5  # the loss is visible, not ignored
    # the robots' reference copies now differ (each misses other robots' terms)
    spread = np.max(np.abs(lossy.xdot_ref[:, 0] - lossy.xdot_ref[:, 1]))
    assert spread > 0.0


def test_delay_runs_and_differs(e2) -> None:
    r0 = simulate(e2, "aware", duration=4.0)
    r1 = simulate(e2, "aware", bus=BusSpec(drop=0.0, delay=0.05), duration=4.0)
    assert np.max(np.abs(r0.xdot_ref - r1.xdot_ref)) > 0.0


def test_controllers_never_see_the_plant(e2) -> None:
    from da3c_opt.team.controllers import make_controller
    from da3c_opt.team.plant import PlanarObjectPlant

    c = make_controller(e2, 0, aware=True, saturation=None, xdot0=np.zeros(3), delta=None)
    seen = [v for v in vars(c).values()]
    assert not any(isinstance(v, PlanarObjectPlant) for v in seen)
    # the controller's object is the nominal one (80 %), not the true one
    assert c.reference.nominal.mass == pytest.approx(0.8 * e2.object.mass)


def test_bad_duration(e2) -> None:
    with pytest.raises(InvalidInputError):
        simulate(e2, "aware", duration=0.0)


def test_cli_json_is_one_object(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "da3c_opt",
            "sim",
            "e2",
            "--json",
            "--duration",
            "1",
            "--no-plot",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    assert set(data) == {
        "aware", "agnostic", "scenario", "preset", "path_feedback", "duration", "controllers",
        "engine", "engine_reason",
    }  # fmt: skip
    # the default engine (auto) covers E2: it ran, and no fallback reason is given
    assert data["engine"] == {"e2_aware": "generated", "e2_agnostic": "generated"}
    assert data["engine_reason"] == {"e2_aware": None, "e2_agnostic": None}
    assert set(data["controllers"]) == {"aware", "agnostic", "oracle", "oracle_is_bound"}
    for k in ("aware", "agnostic"):
        v = data[k]
        assert {"mean_abs_error", "mean_abs_deviation", "max_force_ratio", "messages"} <= set(v)
        assert len(v["mean_abs_error"]) == 2
        # the same deviation in the experiment's summary and in the evaluation table
        dev = data["controllers"][k]["deviation_from_desired"]["mean_abs"]
        assert dev == v["mean_abs_deviation"]
    assert (tmp_path / "e2" / "e2_aware.npz").exists()
    assert (tmp_path / "e2" / "e2_aware.csv").exists()


def test_hooks_are_called_once_per_step_and_robot_and_change_nothing(e2) -> None:
    """``run(setup, hooks)`` with observing hooks (and the progress bar) gives the plain run bit
    for bit, and every hook method is called once per step (per active robot)."""
    from da3c_opt.team import TeamHooks, build_setup, run

    class Count(TeamHooks):
        def __init__(self) -> None:
            self.before = self.measured = self.robots = self.after = self.finished = 0

        def before_step(self, k, t, setup):  # type: ignore[no-untyped-def]
            assert t == k * setup.dt
            self.before += 1

        def measure(self, k, t, xdot):  # type: ignore[no-untyped-def]
            self.measured += 1
            return xdot

        def after_robot(self, k, j, out, force_set):  # type: ignore[no-untyped-def]
            self.robots += 1

        def after_step(self, k, setup):  # type: ignore[no-untyped-def]
            self.after += 1

        def finish(self, setup, steps):  # type: ignore[no-untyped-def]
            self.finished += steps

    plain = simulate(e2, "aware", duration=0.5, engine="python")
    shown = simulate(e2, "aware", duration=0.5, progress=True, engine="python")
    setup = build_setup(e2, "aware", duration=0.5)
    count = Count()
    hooked = run(setup, [count])
    N, K = plain.t.size, len(plain.robots)
    assert (count.before, count.measured, count.after, count.finished) == (N, N, N, N)
    assert count.robots == N * K  # no robot switched off in E2
    for r in (shown, hooked):
        for f in ("pose", "xdot", "xdot_ref", "F_nominal", "F_applied", "deficiency", "sent"):
            assert np.array_equal(getattr(r, f), getattr(plain, f)), f
