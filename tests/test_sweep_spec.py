"""Sweep specs: validation before any run, deterministic sampling, stable run ids."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.errors import Da3cError, ScenarioError, UnknownNameError
from da3c_opt.sweep import expand, get_target, load_spec, make_run, spec_from_dict
from da3c_opt.sweep.spec import SPECS_DIR

REPO = Path(__file__).resolve().parents[1]

BASE_SPEC = {
    "target": "capability",
    "seed": 5,
    "samples": 4,
    "base": {"velocity_scale": 0.5},
    "parameters": {
        "robot": {"grid": ["planar4_a", "planar4_b", "planar4_c"]},
        "two_sided": {"grid": [False, True]},
        "tau_scale": {"dist": "uniform", "low": 0.5, "high": 1.5},
        "accel_scale": {"dist": "normal", "mean": 1.0, "std": 0.5, "low": 0.0, "high": 2.0},
        "backend": {"dist": "choice", "values": ["closed_form", "cvxpy"], "weights": [3, 1]},
    },
    "metrics": ["magnitude", "box_half_width"],
}


def spec(**changes):
    d = copy.deepcopy(BASE_SPEC)
    d.update(changes)
    return spec_from_dict(d)


def test_grid_is_a_cartesian_product_repeated_samples_times():
    s = spec()
    runs = expand(s)
    assert s.grid_size == 6 and s.n_runs == 24 == len(runs)
    combos = Counter((r.params["robot"], r.params["two_sided"]) for r in runs)
    assert set(combos) == {
        (rb, ts) for rb in ("planar4_a", "planar4_b", "planar4_c") for ts in (False, True)
    }
    assert set(combos.values()) == {4}
    # grid-point major order, last grid parameter fastest
    assert [r.params["two_sided"] for r in runs[:8]] == [False] * 4 + [True] * 4
    assert [r.index for r in runs] == list(range(24))


def test_draws_follow_the_documented_seed_sequence():
    """Independent re-implementation: run i draws from SeedSequence(seed).spawn(n)[i].spawn(2)."""
    s = spec()
    children = np.random.SeedSequence(5).spawn(s.n_runs)
    for i, run in enumerate(expand(s)):
        p_ss, r_ss = children[i].spawn(2)
        rng = np.random.default_rng(p_ss)
        tau = rng.uniform(0.5, 1.5)
        while True:
            acc = rng.normal(1.0, 0.5)
            if 0.0 <= acc <= 2.0:
                break
        be = ["closed_form", "cvxpy"][rng.choice(2, p=[0.75, 0.25])]
        assert run.params["tau_scale"] == tau
        assert run.params["accel_scale"] == acc
        assert run.params["backend"] == be
        assert run.seed == int(r_ss.generate_state(1, dtype=np.uint64)[0]) >> 1


def test_run_i_does_not_depend_on_the_sweep_size():
    small = spec(samples=3, parameters={"tau_scale": BASE_SPEC["parameters"]["tau_scale"]})
    large = spec(samples=50, parameters={"tau_scale": BASE_SPEC["parameters"]["tau_scale"]})
    assert expand(small) == expand(large)[:3]
    assert make_run(large, 2) == expand(small)[2]


def test_run_id_is_the_documented_hash_and_depends_on_base():
    s = spec()
    r = make_run(s, 7)
    payload = json.dumps(
        {"target": "capability", "base": s.base, "params": r.params, "seed": r.seed},
        sort_keys=True,
        separators=(",", ":"),
    )
    assert r.run_id == hashlib.sha256(payload.encode()).hexdigest()[:16]
    other = spec(base={"velocity_scale": 0.25})
    assert make_run(other, 7).params == r.params and make_run(other, 7).run_id != r.run_id
    assert len({x.run_id for x in expand(s)}) == s.n_runs


def test_distributions_respect_their_bounds_and_weights():
    s = spec_from_dict(
        {
            "target": "capability",
            "seed": 1,
            "samples": 3000,
            "parameters": {
                "tau_scale": {"dist": "normal", "mean": 1.0, "std": 1.0, "low": 0.8, "high": 1.1},
                "payload": {"dist": "uniform", "low": 2.0, "high": 3.0},
                "robot": {"dist": "choice", "values": ["planar4_a", "iiwa14"], "weights": [4, 1]},
            },
        }
    )
    runs = expand(s)
    tau = np.array([r.params["tau_scale"] for r in runs])
    pay = np.array([r.params["payload"] for r in runs])
    assert tau.min() >= 0.8 and tau.max() <= 1.1
    assert pay.min() >= 2.0 and pay.max() < 3.0
    assert abs(pay.mean() - 2.5) < 0.03  # 3000 draws: std of the mean 0.005
    frac = np.mean([r.params["robot"] == "iiwa14" for r in runs])
    assert abs(frac - 0.2) < 0.03  # std 0.007
    # a truncated standard normal on [-0.2, 0.1] around the mean: mean of the truncation
    a, b = -0.2, 0.1
    pdf = lambda z: math.exp(-z * z / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    cdf = lambda z: 0.5 * (1 + math.erf(z / math.sqrt(2)))  # noqa: E731
    expected = 1.0 + (pdf(a) - pdf(b)) / (cdf(b) - cdf(a))
    assert abs(tau.mean() - expected) < 0.01  # std of the mean ~0.0016


def test_types_are_converted_to_the_parameter_type():
    s = spec_from_dict({"target": "capability", "parameters": {"tau_scale": {"grid": [1, 2]}}})
    assert s.samples == 1 and [r.params["tau_scale"] for r in expand(s)] == [1.0, 2.0]
    assert all(isinstance(r.params["tau_scale"], float) for r in expand(s))


BAD = [
    ({"target": "nope"}, UnknownNameError, "target"),
    ({"trget": "capability"}, ScenarioError, "trget"),
    ({"samples": 0}, ScenarioError, "samples"),
    ({"samples": -3}, ScenarioError, "samples"),
    ({"samples": 2.5}, ScenarioError, "samples"),
    ({"samples": 10**7}, ScenarioError, "samples"),  # x 6 grid points > 10 million runs
    ({"seed": -1}, ScenarioError, "seed"),
    ({"metrics": ["magnitude", "speed"]}, UnknownNameError, "metrics"),
    ({"metrics": []}, ScenarioError, "metrics"),
    ({"base": {"mass": 3.0}}, UnknownNameError, "base.mass"),
    ({"base": {"tau_scale": 0.0}}, ScenarioError, "base.tau_scale"),
    ({"base": {"robot": "r2d2"}}, UnknownNameError, "base.robot"),
    ({"base": {"tau_scale": "big"}}, ScenarioError, "base.tau_scale"),
    ({"base": {"robot": "planar4_a"}}, ScenarioError, "parameters.robot"),
    ({"imports": ["no_such_module_xyz"]}, ScenarioError, "imports"),
]
BAD_PARAMS = [
    ({"mass": {"grid": [1.0]}}, UnknownNameError, "parameters.mass"),
    ({"tau_scale": {"grid": []}}, ScenarioError, "parameters.tau_scale.grid"),
    ({"tau_scale": {"grid": [1.0, -1.0]}}, ScenarioError, "parameters.tau_scale.grid[1]"),
    ({"tau_scale": {"dist": "uniform", "low": 1.0, "high": 1.0}}, ScenarioError, ".high"),
    ({"tau_scale": {"dist": "uniform", "low": 2.0, "high": 1.0}}, ScenarioError, ".high"),
    ({"tau_scale": {"dist": "uniform", "low": 0.0, "high": 1.0}}, ScenarioError, ".low"),
    ({"tau_scale": {"dist": "uniform", "low": 0.5}}, ScenarioError, ".high"),
    ({"tau_scale": {"dist": "normal", "mean": 1.0, "std": 0.0, "low": 0.1}}, ScenarioError, "std"),
    ({"tau_scale": {"dist": "normal", "mean": 1.0, "std": 0.1}}, ScenarioError, "tau_scale"),
    (
        {"tau_scale": {"dist": "normal", "mean": 1.0, "std": 0.1, "low": 5.0, "high": 6.0}},
        ScenarioError,
        "tau_scale",
    ),
    ({"tau_scale": {"dist": "lognormal", "mean": 1.0}}, UnknownNameError, ".dist"),
    ({"tau_scale": {"dist": "uniform", "low": 0.5, "high": 1, "step": 1}}, ScenarioError, "step"),
    ({"tau_scale": {"grid": [1.0], "dist": "uniform"}}, ScenarioError, "tau_scale"),
    ({"tau_scale": 1.0}, ScenarioError, "parameters.tau_scale"),
    ({"robot": {"dist": "uniform", "low": 0, "high": 1}}, ScenarioError, "robot.dist"),
    ({"robot": {"dist": "choice", "values": []}}, ScenarioError, "robot.values"),
    ({"robot": {"dist": "choice", "values": ["iiwa14", "hal"]}}, UnknownNameError, "values[1]"),
    ({"robot": {"dist": "choice", "values": ["iiwa14"], "weights": [1, 2]}}, ScenarioError, "w"),
    ({"robot": {"dist": "choice", "values": ["iiwa14"], "weights": [-1]}}, ScenarioError, "w"),
    ({"two_sided": {"grid": [0, 1]}}, ScenarioError, "two_sided.grid[0]"),
]


@pytest.mark.parametrize(("change", "error", "argument"), BAD)
def test_bad_top_level_is_rejected(change, error, argument):
    d = copy.deepcopy(BASE_SPEC)
    d.update(change)
    if "trget" in change:
        d.pop("target")
    with pytest.raises(error) as info:
        spec_from_dict(d)
    assert argument in info.value.argument


@pytest.mark.parametrize(("params", "error", "argument"), BAD_PARAMS)
def test_bad_parameter_is_rejected(params, error, argument):
    d = {"target": "capability", "samples": 2, "parameters": params}
    with pytest.raises(error) as info:
        spec_from_dict(d)
    assert argument in info.value.argument


def test_samples_required_with_distributions():
    with pytest.raises(ScenarioError, match="samples"):
        spec_from_dict(
            {
                "target": "capability",
                "parameters": {"payload": {"dist": "uniform", "low": 0, "high": 1}},
            }
        )


def test_bad_toml_file_and_unknown_spec(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("target = [\n")
    with pytest.raises(ScenarioError, match="valid TOML"):
        load_spec(bad)
    with pytest.raises(ScenarioError, match="shipped spec"):
        load_spec(tmp_path / "missing.toml")
    assert isinstance(ScenarioError("a", "b"), Da3cError)


def test_shipped_specs_load_and_match_the_user_copies():
    shipped = sorted(p.name for p in SPECS_DIR.glob("*.toml"))
    users = sorted(p.name for p in (REPO / "sweeps").glob("*.toml"))
    assert shipped and shipped == users
    for name in shipped:
        assert (SPECS_DIR / name).read_text() == (REPO / "sweeps" / name).read_text()
        s = load_spec(SPECS_DIR / name)
        assert s.n_runs == len(expand(s)) >= 20
        assert load_spec(Path(name).stem).name == s.name  # by name


def test_capability_target_defaults_are_valid():
    t = get_target("capability")
    assert set(t.defaults) == set(t.parameters)
    out = t.run(dict(t.defaults), 3)
    assert set(out) == set(t.metrics) and all(math.isfinite(v) for v in out.values())
