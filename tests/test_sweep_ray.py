"""The Ray executor on a local Ray instance gives the same table as the local pool."""

from __future__ import annotations

import pytest

from da3c_opt.sweep import read_table, run_sweep, spec_from_dict

ray = pytest.importorskip("ray")

SPEC = {
    "target": "capability",
    "seed": 4242,
    "samples": 8,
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
    assert len(a) == len(b) == spec.n_runs == 24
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
    assert again.n_executed == 0 and again.n_skipped == 24
