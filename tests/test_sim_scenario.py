"""Scenario files: built-ins load, user copies are identical, malformed files name the field."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.errors import ScenarioError, UnknownNameError
from da3c_opt.team.scenario import (
    BUILTIN_SCENARIOS,
    SCENARIO_DIR,
    builtin_scenario_text,
    friction_coefficients,
    load_scenario,
    scenario_from_dict,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtin_scenarios_load_and_copies_are_identical(name: str) -> None:
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.dt == pytest.approx(0.002)  # 500 Hz, paper Sec. V
    assert sc.n_robots == 3
    assert sc.nominal_fraction == pytest.approx(0.8)
    assert sc.object.mass == pytest.approx(20.0) and sc.object.inertia == pytest.approx(20.0)
    assert sc.object.friction == pytest.approx(0.2)
    user_copy = ROOT / "sims" / "scenarios" / f"{name}.toml"
    assert user_copy.read_bytes() == (SCENARIO_DIR / f"{name}.toml").read_bytes()
    # loading the user copy by path gives the same scenario
    sc2 = load_scenario(user_copy)
    assert sc2.team.names == sc.team.names
    np.testing.assert_array_equal(sc2.team.grasp_points, sc.team.grasp_points)


def test_paper_numbers_in_scenarios() -> None:
    e2 = load_scenario("e2")
    np.testing.assert_allclose(e2.reference.amplitude[:2], [4.0, 4.0])
    np.testing.assert_allclose(e2.reference.omega[:2], [0.4, 0.3])
    assert e2.team.F_max is not None
    np.testing.assert_allclose(e2.team.F_max, np.ones((3, 2)))
    assert e2.team.delta_fraction == pytest.approx(0.1)
    e3 = load_scenario("e3")
    assert e3.arms is not None and e3.arms.models == ("planar4_a", "planar4_b", "planar4_c")
    assert e3.reference.kind == "circle"
    assert e3.reference.radius == pytest.approx(0.1)
    assert e3.reference.rate == pytest.approx(np.pi / 6)
    e4 = load_scenario("e4")
    kinds = [(e.t, e.kind, e.robot, e.value) for e in e4.events]
    assert (30.0, "mass", None, 30.0) in kinds
    assert (50.0, "friction", None, 0.1) in kinds
    assert (70.0, "robot_off", "C", 0.0) in kinds
    assert any(k[:3] == (70.0, "force_scale", "B") and k[3] == pytest.approx(1 / 3) for k in kinds)
    assert e4.duration >= 90.0


def test_friction_models() -> None:
    mu_l, mu_r = friction_coefficients(0.2, "load", 20.0, 20.0)
    assert mu_l == pytest.approx(0.2 * 9.81 * 20.0)
    assert mu_r == pytest.approx(0.2 * 9.81 * 20.0)
    assert friction_coefficients(0.2, "viscous", 20.0, 5.0) == (0.2, 0.2)
    sc = load_scenario("e2")
    nom = sc.nominal_object
    assert nom.mass == pytest.approx(16.0) and nom.mu_l == pytest.approx(
        0.8 * sc.object.params.mu_l
    )


def _data(name: str = "e2") -> dict:
    return tomllib.loads(builtin_scenario_text(name))


def assert_scenario_error(data: dict, field: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.argument == field, str(info.value)
    assert field in str(info.value)
    return info.value


def test_unknown_keys_name_the_field() -> None:
    d = _data()
    d["object"]["colour"] = "red"
    assert_scenario_error(d, "object.colour")
    d = _data()
    d["extra"] = {}
    assert_scenario_error(d, "extra")
    d = _data("e4")
    d["events"][0]["when"] = 3.0
    assert_scenario_error(d, "events[0].when")


def test_missing_values_name_the_field() -> None:
    d = _data()
    del d["object"]["mass"]
    assert_scenario_error(d, "object.mass")
    d = _data()
    del d["controller"]
    assert_scenario_error(d, "controller")
    d = _data()
    del d["team"]["F_max"]
    assert_scenario_error(d, "team.F_max")  # required without arms
    d = _data("e4")
    del d["events"][2]["robot"]
    assert_scenario_error(d, "events[2].robot")


def test_robot_count_must_match_grasp_points() -> None:
    d = _data()
    d["team"]["grasp_points"] = d["team"]["grasp_points"][:2]
    err = assert_scenario_error(d, "team.grasp_points")
    assert "3 robots" in str(err)
    d = _data()
    d["team"]["F_max"] = [[1.0, 1.0]]
    assert_scenario_error(d, "team.F_max")
    d = _data("e3")
    d["arms"]["bases"] = d["arms"]["bases"][:2]
    assert_scenario_error(d, "arms.bases")
    d = _data("e3")
    d["arms"]["models"] = ["planar4_a"]
    assert_scenario_error(d, "arms.models")


@pytest.mark.parametrize(
    ("section", "key", "value", "field"),
    [
        ("object", "mass", -1.0, "object.mass"),
        ("object", "mass", "heavy", "object.mass"),
        ("object", "friction_model", "coulomb", "object.friction_model"),
        ("simulation", "dt", 0.0, "simulation.dt"),
        ("team", "delta_fraction", 1.0, "team.delta_fraction"),
        ("team", "F_max", [[1.0, 0.0], [1.0, 1.0], [1.0, 1.0]], "team.F_max"),
        ("team", "names", ["A", "A", "B"], "team.names"),
        ("controller", "mu", 0.0, "controller.mu"),
        ("controller", "Q", [1.0, -1.0, 1.0], "controller.Q"),
        ("controller", "saturation", "ellipse", "controller.saturation"),
        ("reference", "kind", "square", "reference.kind"),
        ("bus", "drop", 1.0, "bus.drop"),
        ("bus", "seed", -3, "bus.seed"),
    ],
)
def test_bad_values_name_the_field(section: str, key: str, value: object, field: str) -> None:
    d = _data()
    d.setdefault(section, {})[key] = value
    assert_scenario_error(d, field)


def test_event_robot_must_be_in_team() -> None:
    d = _data("e4")
    d["events"][2]["robot"] = "Z"
    assert_scenario_error(d, "events[2].robot")


def test_unknown_builtin_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError):
        load_scenario("e9")
    p = tmp_path / "bad.toml"
    p.write_text("[object\nmass = 1\n")
    with pytest.raises(ScenarioError):
        load_scenario(p)


def test_builtin_name_wins_over_a_directory_of_the_same_name(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "e2").mkdir()  # e.g. the output directory of a previous run
    monkeypatch.chdir(tmp_path)
    assert load_scenario("e2").name == "e2"
    with pytest.raises(ScenarioError):
        load_scenario(tmp_path / "missing.toml")
