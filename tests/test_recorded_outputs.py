"""Every experiment's outputs bit for bit against outputs recorded from an earlier version.

E1–E5 run through the ``da3c sim`` command on short horizons (E4 on a copy of its scenario
with the events moved into the first 0.3 s, E5 with a shutdown), the reliability loop on a
random arm team with noise, a grasp-point error and a bus change, and one fault per kind. Every
JSON value, CSV byte and logged array must equal the recording exactly (NaN where NaN was).

To record anew (only when an output is meant to change): ``DA3C_RECORD=1 python -m pytest
tests/test_recorded_outputs.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from da3c_opt.cli import main

DATA = Path(__file__).parent / "data" / "recorded"
RECORD = os.environ.get("DA3C_RECORD") == "1"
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
        pr = simulate_perturbed(case, p) if p is not None else simulate_perturbed(case)
        arrays.update(_team_run_arrays(pr.run, f"{tag}_"))
        arrays[f"{tag}_poly_ratio"] = pr.poly_ratio
        arrays[f"{tag}_xdot_measured"] = pr.xdot_measured
        if pr.virtual_tau_ratio is not None:
            arrays[f"{tag}_virtual_tau_ratio"] = pr.virtual_tau_ratio
    case_fixed = random_case(4, duration=0.4, arms=False, delays=(0.004,))
    pr = simulate_perturbed(case_fixed)
    arrays.update(_team_run_arrays(pr.run, "fixed_"))
    arrays["fixed_poly_ratio"] = pr.poly_ratio
    if pr.virtual_tau_ratio is not None:
        arrays["fixed_virtual_tau_ratio"] = pr.virtual_tau_ratio
    np.savez(out / "reliability.npz", **arrays)
    faults = [
        {k: v for k, v in vars(r).items() if k not in ("cpu_time",)}
        for r in run_faults(t_fault=0.2, duration=0.5)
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
    else:
        assert new == old and type(new) is type(old), f"{where}: {new!r} != {old!r}"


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
                    x, y = a[key], b[key]
                    assert x.dtype == y.dtype and x.shape == y.shape, f"{rel}:{key}"
                    same = np.array_equal(x, y, equal_nan=x.dtype.kind in "fc")
                    assert same, f"{rel}:{key} differs"
        elif rel.suffix == ".json":
            _same_json(json.loads(new.read_text()), json.loads(old.read_text()), str(rel))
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
