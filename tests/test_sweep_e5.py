"""Sweep target ``e5`` (PyBullet team): ``--json`` stays one JSON object although PyBullet
prints on fd 1 in the workers, and a row equals a direct run of the E5 library."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from da3c_opt.sweep import expand, read_table, spec_from_dict

pytest.importorskip("pybullet")
pytest.importorskip("da3c_opt.experiments.e5")

SPEC = """
target = "e5"
seed = 21
samples = 1
[base]
duration = 0.3
drop = 0.5
[parameters.object_mass]
grid = [5.0]
[parameters.delta_scale]
grid = [1.5]
"""


def test_e5_row_equals_direct_run_and_json_is_clean(tmp_path):
    from da3c_opt.experiments.e5 import config_from_dict, run_e5
    from da3c_opt.sweep.target_pybullet import scenario_dict

    path = tmp_path / "e5.toml"
    path.write_text(SPEC)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "da3c_opt", "sweep", str(path), "--workers", "1"]
        + ["--out", str(out), "--json", "--no-progress", "--no-plot"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)  # the whole stdout is one JSON object
    assert summary["n_ok"] == 1, summary
    (row,) = read_table(out / "results.csv")
    (run,) = expand(spec_from_dict(tomllib.loads(SPEC)))
    cfg = config_from_dict(scenario_dict())
    cfg = dataclasses.replace(
        cfg,
        duration=0.3,
        bus_drop=0.5,
        seed=run.seed % 2**31,
        world=dataclasses.replace(cfg.world, object_mass=5.0),
        robots=tuple(dataclasses.replace(r, delta=r.delta * 1.5) for r in cfg.robots),
    )
    res = run_e5(cfg)
    err, dev = res.mean_abs_error(), res.mean_abs_deviation()
    assert row.metric("mean_abs_error_x") == float(err[0])
    assert row.metric("mean_abs_error_y") == float(err[1])
    assert row.metric("mean_abs_deviation_y") == float(dev[1])
    assert row.metric("messages") == float(res.messages)
    assert row.metric("torque_violations") == float(res.torque_violations)


def test_invalid_combination_in_some_draws_is_rejected_before_any_run():
    from da3c_opt.errors import ScenarioError

    # robot C has δ = 3 N and F_max = 10 N: δ × 3.8 > F_max in some draws
    with pytest.raises(ScenarioError, match=r"delta.*in run \d+"):
        spec_from_dict(
            {
                "target": "e5",
                "samples": 30,
                "parameters": {"delta_scale": {"dist": "uniform", "low": 1.0, "high": 4.0}},
            }
        )
    assert spec_from_dict({"target": "e5", "samples": 3, "base": {"delta_scale": 3.2}}).n_runs == 3
