"""Running sweeps: local pool against direct calls, failed runs, resume, kill and re-run."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from da3c_opt.cli import main
from da3c_opt.errors import Da3cError, ScenarioError, UnknownNameError
from da3c_opt.sweep import (
    ResultsTable,
    SweepBackendError,
    expand,
    get_target,
    read_table,
    run_sweep,
    spec_from_dict,
)
from da3c_opt.sweep.store import columns

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))  # the helper target module, for the spawned workers too

from test_sweep_targets_helper import echo_metrics  # noqa: E402


def _spec(data, **kw):
    """A spec of the test target (its ``imports`` are trusted here)."""
    return spec_from_dict(data, allow_imports=True, **kw)


ECHO = {
    "target": "slow_echo",
    "imports": ["test_sweep_targets_helper"],
    "seed": 3,
    "samples": 8,
    "parameters": {
        "k": {"grid": [0, 1, 2]},
        "x": {"dist": "uniform", "low": -1.0, "high": 1.0},
    },
    "base": {"fail_above": 0.5},
}

CAPABILITY = {
    "target": "capability",
    "seed": 99,
    "samples": 12,
    "parameters": {
        "robot": {"grid": ["planar4_a", "iiwa14"]},
        "accel_scale": {"dist": "choice", "values": [0.0, 3.0, 40.0]},
        "direction_azimuth": {"dist": "uniform", "low": 0.0, "high": 6.28},
        "velocity_scale": {"dist": "uniform", "low": 0.0, "high": 2.0},
    },
    "base": {"direction_elevation": 0.4, "payload": 1.0},
}


def _echo_expected(spec):
    out = {}
    for run in expand(spec):
        cfg = spec.config(run)
        if cfg["x"] > cfg["fail_above"]:
            out[run.run_id] = None
        else:
            out[run.run_id] = echo_metrics(cfg, run.seed)
    return out


def test_local_sweep_matches_direct_calls_and_records_failures(tmp_path):
    spec = _spec(ECHO)
    s = run_sweep(spec, tmp_path, workers=2, progress=False)
    expected = _echo_expected(spec)
    rows = read_table(tmp_path / "results.csv")
    assert len(rows) == spec.n_runs == 24
    n_fail = sum(v is None for v in expected.values())
    assert 0 < n_fail < 24
    assert (s.n_ok, s.n_failed, s.n_executed, s.n_skipped) == (24 - n_fail, n_fail, 24, 0)
    for row, run in zip(rows, expand(spec), strict=True):
        assert row.run_id == run.run_id and row.index == run.index
        assert int(row.cells["seed"]) == run.seed
        assert float(row.param("x")) == run.params["x"]  # exact round trip
        want = expected[run.run_id]
        if want is None:
            assert row.status == "failed" and row.metric("y") is None
            assert row.cells["error"] == (
                f"Da3cError: x = {run.params['x']} is above fail_above = 0.5"
            )
        else:
            assert row.status == "ok" and row.cells["error"] == ""
            assert row.metric("y") == want["y"] and row.metric("seed_mod") == want["seed_mod"]
    ys = [want["y"] for want in expected.values() if want is not None]
    st = s.metrics["y"]
    assert st.count == len(ys) and math.isclose(st.mean, np.mean(ys), rel_tol=1e-12)
    assert math.isclose(st.std, np.std(ys), rel_tol=1e-12, abs_tol=1e-15)
    assert (st.min, st.max) == (min(ys), max(ys))
    assert Path(s.figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "summary.json").is_file()


def test_worker_count_does_not_change_the_table(tmp_path):
    spec = _spec(CAPABILITY)
    run_sweep(spec, tmp_path / "w1", workers=1, progress=False, plot=False)
    run_sweep(spec, tmp_path / "w2", workers=2, progress=False, plot=False)
    a = read_table(tmp_path / "w1" / "results.csv")
    b = read_table(tmp_path / "w2" / "results.csv")
    assert len(a) == len(b) == 24
    for x, y in zip(a, b, strict=True):
        cx, cy = dict(x.cells), dict(y.cells)
        cx.pop("elapsed_s")
        cy.pop("elapsed_s")
        assert cx == cy


def test_capability_rows_satisfy_the_torque_limits(tmp_path):
    """Ground truth for the capability target, rebuilt from the documented sampling recipe:
    τ = bias + Jᵀ F is within the limits with one joint at its limit, for the directional
    maximum and for the F_kmax box corners; an infeasible bias is a recorded failure."""
    from da3c_opt.robots import load

    spec = _spec(CAPABILITY)
    run_sweep(spec, tmp_path, workers=2, progress=False, plot=False)
    rows = read_table(tmp_path / "results.csv")
    assert len(rows) == 24
    statuses = {r.status for r in rows}
    assert statuses == {"ok", "failed"}
    for row, run in zip(rows, expand(spec), strict=True):
        cfg = spec.config(run)
        robot = load(cfg["robot"])
        rng = np.random.default_rng(run.seed)
        q_rand = robot.random_configuration(rng)
        dq = cfg["velocity_scale"] * rng.uniform(-1, 1, robot.n)
        ddq = cfg["accel_scale"] * rng.uniform(-1, 1, robot.n)
        q = robot.q_home + cfg["q_spread"] * (q_rand - robot.q_home)
        Jv = robot.jacobian(q)[:3]
        bias = robot.bias_torque(q, dq, ddq) + Jv.T @ np.array([0, 0, cfg["payload"] * 9.81])
        tau = robot.tau_max
        if np.any(np.abs(bias) > tau):
            assert row.status == "failed" and "InfeasibleError" in row.cells["error"]
            continue
        assert row.status == "ok", row.cells["error"]
        az, el = cfg["direction_azimuth"], cfg["direction_elevation"]
        if robot.task_rows == (0, 1):
            d = np.array([math.cos(az), math.sin(az)])
        else:
            d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        J = robot.task_jacobian(q)
        t_dir = bias + J.T @ (row.metric("magnitude") * d)
        assert np.all(np.abs(t_dir) <= tau * (1 + 1e-9))
        assert np.max(np.abs(t_dir) / tau) > 1 - 1e-9
        k = int(row.metric("limiting_joint"))
        assert math.isclose(abs(t_dir[k]), tau[k], rel_tol=1e-9)
        h = row.metric("box_half_width")
        corners = np.array(np.meshgrid(*[[-h, h]] * J.shape[0])).reshape(J.shape[0], -1).T
        t_box = bias[None, :] + corners @ J
        assert np.all(np.abs(t_box) <= tau * (1 + 1e-9))
        assert np.max(np.abs(t_box) / tau) > 1 - 1e-9
        assert math.isclose(row.metric("bias_ratio"), float(np.max(np.abs(bias) / tau)))


def test_rerun_skips_done_runs_and_extends(tmp_path):
    spec = _spec(ECHO)
    first = run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    again = run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    assert again.n_executed == 0 and again.n_skipped == 24
    assert (again.n_ok, again.n_failed) == (first.n_ok, first.n_failed)
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert len(lines) == 1 + 24
    # retry the failed runs only: same (deterministic) outcome, superseding rows
    retry = run_sweep(spec, tmp_path, workers=1, progress=False, plot=False, retry_failed=True)
    assert retry.n_executed == first.n_failed and retry.n_failed == first.n_failed
    assert len(read_table(tmp_path / "results.csv")) == 24


def test_more_samples_extend_a_sweep_without_grid(tmp_path):
    d = dict(ECHO, parameters={"x": {"dist": "uniform", "low": -1.0, "high": 1.0}}, samples=10)
    run_sweep(_spec(d), tmp_path, workers=1, progress=False, plot=False)
    bigger = run_sweep(_spec(dict(d, samples=15)), tmp_path, workers=1, progress=False, plot=False)
    assert (bigger.n_skipped, bigger.n_executed, bigger.n_runs) == (10, 5, 15)


def test_partial_last_line_is_cut_and_redone(tmp_path):
    spec = _spec(ECHO)
    run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    path = tmp_path / "results.csv"
    lines = path.read_text().splitlines(keepends=True)
    lost = lines[-1]
    path.write_text("".join(lines[:-1]) + lost[: len(lost) // 2])  # a kill during a write
    s = run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    assert s.n_executed == 1 and s.n_skipped == 23
    new_lines = path.read_text().splitlines(keepends=True)
    assert len(new_lines) == len(lines) and new_lines[-1].split(",")[0] == lost.split(",")[0]


def test_table_killed_while_writing_its_header_is_restarted(tmp_path):
    spec = _spec(ECHO)
    (tmp_path / "results.csv").write_text("run_id,index,se")  # no newline: a partial header
    s = run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    assert s.n_executed == 24 and len(read_table(tmp_path / "results.csv")) == 24


def test_table_of_another_sweep_and_concurrent_writer_are_refused(tmp_path):
    spec = _spec(ECHO)
    run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)
    other = _spec(dict(ECHO, metrics=["y"]))
    with pytest.raises(ScenarioError, match="changed: metrics"):
        run_sweep(other, tmp_path, workers=1, progress=False, plot=False)
    (tmp_path / "sweep.json").unlink()  # a table without its spec record is refused too
    with pytest.raises(ScenarioError, match="no spec record"):
        run_sweep(other, tmp_path, workers=1, progress=False, plot=False)
    run_sweep(spec, tmp_path, workers=1, progress=False, plot=False, new=True)  # -> tmp_path-2
    (tmp_path / "results.csv").unlink()
    header = columns(spec.parameter_names, spec.metrics)
    with ResultsTable(tmp_path / "results.csv", header):
        with pytest.raises(Da3cError, match="another sweep is writing"):
            run_sweep(spec, tmp_path, workers=1, progress=False, plot=False)


def test_a_dying_worker_fails_its_run_only(tmp_path):
    d = dict(
        ECHO,
        samples=2,
        parameters={"crash": {"grid": [False, True, False]}, "x": ECHO["parameters"]["x"]},
        base={},
    )
    spec = _spec(d)
    s = run_sweep(spec, tmp_path, workers=2, progress=False, plot=False)
    rows = read_table(tmp_path / "results.csv")
    assert len(rows) == 6
    for row in rows:
        crashed = row.param("crash") == "true"
        assert (row.status == "failed") == crashed
        if crashed:
            assert "worker process died" in row.cells["error"]
    assert s.n_failed == 2


def test_bad_executor_settings_fail_before_any_run(tmp_path):
    spec = _spec(ECHO)
    with pytest.raises(UnknownNameError):
        run_sweep(spec, tmp_path / "a", backend="dask", progress=False)
    with pytest.raises(SweepBackendError, match="workers"):
        run_sweep(spec, tmp_path / "b", workers=0, progress=False)
    with pytest.raises(SweepBackendError, match="only meaningful"):
        run_sweep(spec, tmp_path / "c", address="127.0.0.1:6379", progress=False)
    with pytest.raises(SweepBackendError, match="HOST:PORT"):
        run_sweep(spec, tmp_path / "d", backend="ray", address="nowhere", progress=False)
    assert not any((tmp_path / x).exists() for x in "abcd")


def test_unreachable_ray_address_fails_before_any_run(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = _spec(ECHO)
    with pytest.raises(SweepBackendError, match="cannot reach a Ray cluster"):
        run_sweep(spec, tmp_path, backend="ray", address=f"127.0.0.1:{port}", progress=False)
    assert not (tmp_path / "results.csv").exists()


def test_ray_address_auto_is_resolved_and_probed(tmp_path, monkeypatch):
    import socket
    import tempfile

    spec = _spec(ECHO)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # no ray/ray_current_cluster here
    with pytest.raises(SweepBackendError, match="no Ray cluster found"):
        run_sweep(spec, tmp_path / "a", backend="ray", address="auto", progress=False)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{port}")  # a stale record
    with pytest.raises(SweepBackendError, match=f"auto = 127.0.0.1:{port}"):
        run_sweep(spec, tmp_path / "b", backend="ray", address="auto", progress=False)
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    with pytest.raises(SweepBackendError, match="cannot reach"):
        run_sweep(spec, tmp_path / "c", backend="ray", address="auto", progress=False)
    assert not any((tmp_path / x).exists() for x in "abc")


def _write_spec(path: Path, samples: int, delay: float) -> Path:
    path.write_text(
        f"""
target = "slow_echo"
imports = ["test_sweep_targets_helper"]
seed = 17
samples = {samples}
[base]
delay = {delay}
fail_above = 0.8
[parameters.x]
dist = "uniform"
low = -1.0
high = 1.0
"""
    )
    return path


def _data_rows(path: Path) -> int:
    if not path.exists():
        return 0
    return max(0, path.read_text().count("\n") - 1)


def test_killed_sweep_resumes_without_loss_or_repeat(tmp_path, capsys):
    spec_file = _write_spec(tmp_path / "kill.toml", samples=40, delay=0.1)
    out = tmp_path / "out"
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    )
    cmd = [sys.executable, "-m", "da3c_opt", "sweep", str(spec_file), "--workers", "2"]
    cmd += ["--allow-imports"]
    cmd += ["--out", str(out), "--no-plot", "--no-progress"]
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    try:
        while _data_rows(table) < 6 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its pool workers
        proc.wait()
    before = read_table(table)
    assert 6 <= len(before) < 40, proc.stderr.read().decode() if proc.stderr else ""
    proc.stderr.close() if proc.stderr else None
    capsys.readouterr()
    assert main([*cmd[3:], "--json"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["n_skipped"] == len(before) and resumed["n_executed"] == 40 - len(before)
    after_lines = table.read_text().splitlines()[1:]
    ids = [line.split(",")[0] for line in after_lines]
    assert len(ids) == len(set(ids)) == 40  # nothing done twice, nothing lost
    spec = _spec(tomllib.loads(spec_file.read_text()))
    assert set(ids) == {r.run_id for r in expand(spec)}
    after = {r.run_id: r for r in read_table(table)}
    for row in before:  # finished rows are kept as they were
        assert after[row.run_id].cells == row.cells


def test_cli_json_and_bad_spec(tmp_path, capsys):
    spec_file = _write_spec(tmp_path / "s.toml", samples=20, delay=0.0)
    sys_path_ok = str(HERE) in sys.path
    assert sys_path_ok
    rc = main(
        [
            "sweep",
            str(spec_file),
            "--workers",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--json",
            "--no-progress",
            "--allow-imports",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_runs"] == 20 and out["n_ok"] + out["n_failed"] == 20
    assert Path(out["table"]).is_file() and Path(out["figure"]).is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text('target = "capability"\nsamples = 0\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "never")]) == 2
    assert "samples" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()
    assert main(["sweep", "--list-targets"]) == 0
    assert "capability" in capsys.readouterr().out


def test_targets_registry_names():
    with pytest.raises(UnknownNameError, match="capability"):
        get_target("no_such_target")
