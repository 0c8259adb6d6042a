"""E5 scored with the evaluation metrics: the adapted input gives the E5 result's own numbers
(computed independently in :mod:`da3c_opt.experiments.e5_result`), the agnostic run exchanges
nothing, and the CLI JSON holds ``controllers{aware, agnostic, oracle}``."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.evaluation.e5 import e5_table, run_view  # noqa: E402
from da3c_opt.evaluation.metrics import controller_metrics  # noqa: E402
from da3c_opt.experiments.e5 import E5Config, run_e5  # noqa: E402

DURATION = 1.2  # [s]
SHUTDOWN = ("C", 0.5)  # robot C off mid-run: the aware team exchanges deficiencies


@pytest.fixture(scope="module")
def runs():
    cfg = E5Config(duration=DURATION, shutdown=SHUTDOWN)
    return run_e5(cfg), run_e5(E5Config(duration=DURATION, shutdown=SHUTDOWN, aware=False))


def test_metrics_of_the_view_equal_the_results_own(runs):
    for res in runs:
        m = controller_metrics(run_view(res))
        np.testing.assert_allclose(
            m["deviation_from_desired"]["mean_abs"], res.mean_abs_deviation(), rtol=1e-12
        )
        np.testing.assert_allclose(
            m["error_vs_own_reference"]["mean_abs"], res.mean_abs_error(), rtol=1e-12
        )
        s = res.summary()
        assert m["torque_ratio_max"] == max(r["max_torque_ratio"] for r in s["robots"].values())
        assert (m["messages"], m["bytes"]) == (res.messages, res.bytes)
        # pre-saturation command per robot, by hand from the logs, robots that are on only
        by_hand = max(
            float(np.max(np.abs(r.F_nominal[r.active > 0]) / r.F_kmax[r.active > 0]))
            for r in res.robots
        )
        assert m["commanded_force_ratio_max"] == pytest.approx(by_hand, rel=1e-12)
        # the path: the E5 result integrates the desired velocity with the rectangle rule,
        # the metric with the trapezoid; they differ by at most dt * max |v_des|
        d_own = float(np.linalg.norm(res.position[-1, :2] - res.pos_des[-1]))
        tol = res.config.world.dt * float(np.abs(res.xdot_des[:, :2]).max()) * 2
        assert abs(m["path_error"]["final"] - d_own) <= tol


def test_agnostic_exchanges_nothing_and_keeps_its_reference(runs):
    aware, agnostic = runs
    assert aware.messages > 0
    assert agnostic.messages == 0
    table = e5_table(aware, agnostic)
    c = table["controllers"]
    assert c["oracle"] is None and "oracle" in c["oracle_reason"]
    assert c["agnostic"]["messages"] == 0
    # after C is off, the aware team's reference is modified, the agnostic one is not
    after = aware.t >= SHUTDOWN[1] + 0.2
    gap_aware = np.abs(aware.xdot_ref[after, :2] - agnostic.xdot_ref[after, :2]).max()
    assert gap_aware > 1e-4


def test_cli_json_holds_the_controllers(tmp_path, capfd):
    from da3c_opt.cli import main

    rc = main(["demo", "--duration", "0.3", "--json", "--compare", "--out", str(tmp_path)])
    out, _err = capfd.readouterr()
    assert rc == 0
    data = json.loads(out)
    assert data["scenario"] == "e5" and data["preset"] == "file"
    c = data["controllers"]
    assert set(c) >= {"aware", "agnostic", "oracle"} and c["oracle"] is None
    for k in ("aware", "agnostic"):
        dev = c[k]["deviation_from_desired"]["mean_abs"]
        assert len(dev) == 2 and all(np.isfinite(dev))
        assert set(c[k]["path_error"]) == {"mean", "max", "final"}
    rc = main(["sim", "e5", "--duration", "0.3", "--json", "--out", str(tmp_path)])
    out, _err = capfd.readouterr()
    c = json.loads(out)["controllers"]
    assert c["agnostic"] is None and "--compare" in c["agnostic_reason"]
