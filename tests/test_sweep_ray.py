"""The Ray executor on a local Ray instance gives the same table as the local pool."""

from __future__ import annotations

import pytest

from da3c_opt.sweep import read_table, run_sweep, spec_from_dict

ray = pytest.importorskip("ray")

SPEC = {
    "target": "capability",
    "seed": 4242,
    "samples": 3,  # 9 runs, ok and failed rows (seed 4242)
    "parameters": {
        "robot": {"grid": ["planar4_b", "panda", "mobile_manipulator"]},
        "accel_scale": {"dist": "choice", "values": [0.0, 5.0, 200.0]},
        "direction_azimuth": {"dist": "uniform", "low": -3.14, "high": 3.14},
        "tau_scale": {"dist": "normal", "mean": 1.0, "std": 0.2, "low": 0.5, "high": 1.5},
    },
}


def test_ray_and_local_tables_agree_row_by_row(tmp_path, monkeypatch):
    spec = spec_from_dict(SPEC)
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False, plot=False)
    # no address means a new local instance, whatever cluster RAY_ADDRESS (or a stale
    # /tmp/ray/ray_current_cluster) points to
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    remote = run_sweep(spec, tmp_path / "ray", backend="ray", workers=2, progress=False, plot=False)
    assert not ray.is_initialized()  # the local instance it started is shut down
    a = read_table(tmp_path / "local" / "results.csv")
    b = read_table(tmp_path / "ray" / "results.csv")
    assert len(a) == len(b) == spec.n_runs == 9
    statuses = {r.status for r in a}
    assert statuses == {"ok", "failed"}  # both kinds of row are compared
    for x, y in zip(a, b, strict=True):
        cx, cy = dict(x.cells), dict(y.cells)
        cx.pop("elapsed_s")
        cy.pop("elapsed_s")
        assert cx == cy  # exact: same parameters, seeds, metrics (repr), errors
    assert (local.n_ok, local.n_failed) == (remote.n_ok, remote.n_failed)
    assert local.metrics == remote.metrics
    # resuming with the other backend finds everything done
    again = run_sweep(spec, tmp_path / "ray", workers=1, progress=False, plot=False)
    assert again.n_executed == 0 and again.n_skipped == 9


def test_local_instance_uses_token_authentication(monkeypatch):
    """What docs/security.md says of a local instance: Ray's token authentication is on."""
    from ray._private.authentication.authentication_utils import is_token_auth_enabled

    from da3c_opt.sweep.ray_backend import connect

    monkeypatch.delenv("RAY_AUTH_MODE", raising=False)
    assert not ray.is_initialized()
    assert connect(None, 1)
    try:
        assert is_token_auth_enabled()

        @ray.remote
        def plus_one(x: int) -> int:
            return x + 1

        assert ray.get(plus_one.remote(41)) == 42  # tasks still run with auth on
    finally:
        ray.shutdown()


def test_killed_driver_leaves_no_ray_process(tmp_path):
    """SIGKILL of a driver running a local Ray instance: every process below it is gone soon."""
    import os
    import signal
    import sys
    import time
    from pathlib import Path

    from da3c_opt.sweep.reaper import descendants

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_sweep_targets_helper import start_slow_sweep

    proc = start_slow_sweep(tmp_path, "--backend", "ray")
    try:
        deadline = time.monotonic() + 120
        below: dict[int, int] = {}
        while time.monotonic() < deadline and proc.poll() is None:
            below = descendants(proc.pid)
            names = [_name(p) for p in below]
            if sum("_ray_task" in n for n in names) >= 2:  # both runs are running
                break
            time.sleep(0.5)
        assert len(below) >= 4, below
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and _live(below):
            time.sleep(0.2)
        assert not _live(below), [_name(p) for p in _live(below)]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _name(pid: int) -> str:
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _live(processes: dict[int, int]) -> list[int]:
    from da3c_opt.sweep.reaper import _stat

    return [p for p, start in processes.items() if (st := _stat(p)) is not None and st[1] == start]
