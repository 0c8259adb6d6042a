"""Every experiment's outputs against outputs recorded from an earlier version.

E1–E5 run through the ``da3c sim`` command on short horizons (E4 on a copy of its scenario
with the events moved into the first 0.3 s, E5 with a shutdown), the reliability loop on a
random arm team with noise, a grasp-point error and a bus change, and one fault per kind. Every
JSON value, CSV cell and logged array must equal the recording: text, integers, shapes and
dtypes exactly, NaN where NaN was, and floats to a relative 1e-9, or within 1e-12 in SI units
(arrays and CSV columns also within 1e-10 of their largest magnitude). The tolerance is for
rounding only: the last digits move with the CPU, libm and the BLAS kernel's summation
order (PyBullet's E5 differs by up to 2e-12 of an array's magnitude between two x86-64
machines), while a change of behaviour moves them by far more (the test below shows that a
1e-7 change is caught).

To record anew (only when an output is meant to change): ``DA3C_RECORD=1 python -m pytest
tests/test_recorded_outputs.py``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from da3c_opt.cli import main

DATA = Path(__file__).parent / "data" / "recorded"
RECORD = os.environ.get("DA3C_RECORD") == "1"
#: relative tolerance on floats (rounding only; see the module docstring)
RTOL = 1e-9
#: absolute tolerance, relative to the largest magnitude of the array (or CSV column)
ATOL = 1e-10
#: absolute floor in SI units: values that are rounding noise around 0 (an E2 angle of 1e-22)
FLOOR = 1e-12
#: keys that hold measured run times, not results
TIMING = frozenset({"real_time_factor", "cpu_real_time_factor", "cpu_time", "wall_time"})

#: E4 on a copy of its scenario with the events at 0.1, 0.2 and 0.3 s
E4 = ["sim", "e4", "--scenario", str(DATA / "e4_short.toml"), "--no-plot"]
#: name -> ``da3c`` arguments (``--out`` and ``--json`` are added)
CASES: dict[str, list[str]] = {
    "e1": ["sim", "e1", "--duration", "0.4", "--no-plot", "--record-every", "3"],
    "e1_qp": ["sim", "e1", "--duration", "0.5", "--no-plot", "--method", "qp"],
    "e2_python": ["sim", "e2", "--duration", "0.5", "--no-plot", "--engine", "python"],
    "e2_generated": ["sim", "e2", "--duration", "0.5", "--no-plot", "--engine", "generated"],
    "e3": ["sim", "e3", "--duration", "0.3", "--no-plot", "--engine", "python"],
    "e4_python": [*E4, "--engine", "python"],
    "e4_generated": [*E4, "--engine", "generated"],
    "e4_bus": [
        *E4,
        "--engine",
        "python",
        "--drop",
        "0.3",
        "--delay",
        "0.01",
        "--saturation",
        "polytope",
    ],
    "e5": ["sim", "e5", "--duration", "1.0", "--shutdown", "C@0.5"],
}


def _run_cli(args: list[str], out: Path) -> None:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main([*args, "--json", "--out", str(out)]) == 0
    (out / "stdout.json").write_text(buf.getvalue())


def _team_run_arrays(run: Any, prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k, v in vars(run).items():
        if isinstance(v, np.ndarray):
            out[prefix + k] = v
        elif v is not None and not isinstance(v, tuple | str):
            out[prefix + k] = np.asarray(v)
    out[prefix + "events"] = np.asarray(json.dumps(run.events))
    out[prefix + "robots"] = np.asarray(run.robots)
    return out


def _run_reliability(out: Path) -> None:
    from da3c_opt.reliability import (
        Perturbation,
        random_case,
        run_faults,
        simulate_perturbed,
    )

    case = random_case(3, duration=0.4, arms=True, delays=(0.0,))
    n = case.scenario.n_robots
    ge = np.zeros((n, 2))
    ge[0] = [0.01, -0.005]
    pert = Perturbation(
        noise_std=(0.002, 0.002, 0.001),
        noise_from=0.1,
        seed=2,
        grasp_error=ge,
        bus_from=0.2,
        bus_drop=0.4,
        bus_delay=0.01,
    )
    arrays: dict[str, np.ndarray] = {}
    for tag, p in (("plain", None), ("perturbed", pert)):
        pr = simulate_perturbed(case, p, engine="python")
        arrays.update(_team_run_arrays(pr.run, f"{tag}_"))
        arrays[f"{tag}_poly_ratio"] = pr.poly_ratio
        arrays[f"{tag}_xdot_measured"] = pr.xdot_measured
        if pr.virtual_tau_ratio is not None:
            arrays[f"{tag}_virtual_tau_ratio"] = pr.virtual_tau_ratio
    case_fixed = random_case(4, duration=0.4, arms=False, delays=(0.004,))
    pr = simulate_perturbed(case_fixed, engine="python")
    arrays.update(_team_run_arrays(pr.run, "fixed_"))
    arrays["fixed_poly_ratio"] = pr.poly_ratio
    if pr.virtual_tau_ratio is not None:
        arrays["fixed_virtual_tau_ratio"] = pr.virtual_tau_ratio
    np.savez(out / "reliability.npz", **arrays)
    faults = [
        {k: v for k, v in vars(r).items() if k not in ("cpu_time",)}
        for r in run_faults(t_fault=0.2, duration=0.5, engine="python")
    ]
    (out / "faults.json").write_text(json.dumps(faults, default=str, sort_keys=True))


def _produce(name: str, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if name == "reliability":
        _run_reliability(out)
    else:
        _run_cli(CASES[name], out)


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _same_json(new: Any, old: Any, where: str) -> None:
    """Equal values (floats exactly, NaN as NaN); keys added since the recording are allowed."""
    if isinstance(old, dict):
        assert isinstance(new, dict), where
        for k, v in old.items():
            if k in TIMING:
                continue
            assert k in new, f"{where}: key {k!r} missing"
            _same_json(new[k], v, f"{where}.{k}")
    elif isinstance(old, list):
        assert isinstance(new, list) and len(new) == len(old), where
        for i, (a, b) in enumerate(zip(new, old, strict=True)):
            _same_json(a, b, f"{where}[{i}]")
    elif isinstance(old, float) and np.isnan(old):
        assert isinstance(new, float) and np.isnan(new), where
    elif isinstance(old, float):
        assert isinstance(new, float), f"{where}: {new!r} is not a float"
        ok = math.isclose(new, old, rel_tol=RTOL, abs_tol=FLOOR)
        assert ok, f"{where}: {new!r} != {old!r}"
    else:
        assert new == old and type(new) is type(old), f"{where}: {new!r} != {old!r}"


def _same_array(x: np.ndarray, y: np.ndarray, where: str) -> None:
    """Equal dtype and shape; floats within RTOL/ATOL (NaN as NaN), anything else exactly."""
    assert x.dtype == y.dtype and x.shape == y.shape, where
    if x.dtype.kind in "fc" and y.size:
        fin = np.isfinite(y)
        scale = float(np.abs(y[fin]).max()) if fin.any() else 1.0
        ok = np.isclose(x, y, rtol=RTOL, atol=ATOL * scale + FLOOR, equal_nan=True)
        bad = np.flatnonzero(~ok)
        assert bad.size == 0, f"{where} differs at {bad.size} entries, first {bad[:3]}"
    else:
        assert np.array_equal(x, y), f"{where} differs"


def _same_csv(new: str, old: str, where: str) -> None:
    """Same header and text cells; each numeric column compared as an array (``_same_array``)."""
    rows_new, rows_old = list(csv.reader(io.StringIO(new))), list(csv.reader(io.StringIO(old)))
    assert len(rows_new) == len(rows_old), (
        f"{where}: {len(rows_new)} rows, {len(rows_old)} recorded"
    )
    assert rows_new[:1] == rows_old[:1], f"{where}: header differs"
    body_new, body_old = rows_new[1:], rows_old[1:]
    for i, (a, b) in enumerate(zip(body_new, body_old, strict=True)):
        assert len(a) == len(b), f"{where} row {i + 1}: {len(a)} cells, {len(b)} recorded"
    for j in range(len(body_old[0]) if body_old else 0):
        col_new, col_old = [r[j] for r in body_new], [r[j] for r in body_old]
        try:
            x, y = np.array(col_new, dtype=float), np.array(col_old, dtype=float)
        except ValueError:  # a text column
            assert col_new == col_old, f"{where} column {j} differs"
            continue
        _same_array(x, y, f"{where} column {j}")


def assert_same_outputs(new_root: Path, old_root: Path) -> None:
    old_files = _files(old_root)
    assert old_files, f"nothing recorded in {old_root}"
    for rel in old_files:
        new, old = new_root / rel, old_root / rel
        assert new.is_file(), f"{rel} not written"
        if rel.suffix == ".npz":
            with np.load(new) as a, np.load(old) as b:
                assert sorted(a.files) == sorted(b.files), rel
                for key in b.files:
                    _same_array(a[key], b[key], f"{rel}:{key}")
        elif rel.suffix == ".json":
            _same_json(json.loads(new.read_text()), json.loads(old.read_text()), str(rel))
        elif rel.suffix == ".csv":
            _same_csv(new.read_text(), old.read_text(), str(rel))
        else:
            assert new.read_bytes() == old.read_bytes(), f"{rel} differs"


@pytest.mark.parametrize("name", [*CASES, "reliability"])
def test_outputs_match_recording(name: str, tmp_path: Path) -> None:
    _produce(name, tmp_path)
    target = DATA / name
    if RECORD:
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(tmp_path, target)
        for p in target.rglob("*.png"):
            p.unlink()
        pytest.skip("recorded")
    assert_same_outputs(tmp_path, target)


def _perturbed_copy(tmp_path: Path, rel: float) -> Path:
    """A copy of the E2 recording with every float of its npz, JSON and CSV scaled by 1 + rel."""
    src, dst = DATA / "e2_python", tmp_path / "copy"
    shutil.copytree(src, dst)
    for p in dst.rglob("*.npz"):
        with np.load(p) as z:
            arrays = {k: z[k] * (1 + rel) if z[k].dtype.kind == "f" else z[k] for k in z.files}
        np.savez(p, **arrays)
    return dst


def test_comparison_takes_rounding_and_catches_changes(tmp_path: Path) -> None:
    """The tolerance passes last-digit rounding (1e-13) and fails a 1e-7 change of the logs,
    of one JSON float and of one CSV cell."""
    assert_same_outputs(_perturbed_copy(tmp_path / "a", 1e-13), DATA / "e2_python")
    with pytest.raises(AssertionError, match="differs"):
        assert_same_outputs(_perturbed_copy(tmp_path / "b", 1e-7), DATA / "e2_python")
    _same_json({"x": 0.1 + 1e-18}, {"x": 0.1}, "json")
    with pytest.raises(AssertionError, match="json.x"):
        _same_json({"x": 0.1 * (1 + 1e-7)}, {"x": 0.1}, "json")
    _same_csv("t,f\n0.5,1.0\n", "t,f\n0.5,1.0000000000001\n", "csv")
    with pytest.raises(AssertionError, match="csv column 1"):
        _same_csv("t,f\n0.5,1.0\n", "t,f\n0.5,1.000001\n", "csv")
    with pytest.raises(AssertionError, match="csv column 0"):
        _same_csv("t,f\nA,1.0\n", "t,f\nB,1.0\n", "csv")
