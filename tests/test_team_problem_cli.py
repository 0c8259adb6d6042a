"""Team problem files and ``da3c team-capability``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.capability.team import team_max_wrench_along
from da3c_opt.capability.team_problem import load_team, parse_team
from da3c_opt.cli import main
from da3c_opt.control.object_model import grasp_wrench_map
from da3c_opt.errors import ScenarioError
from da3c_opt.geometry import force_polytope
from da3c_opt.robots import load

TRIO = Path(__file__).resolve().parents[1] / "problems" / "team" / "planar_trio.toml"


def test_trio_matches_hand_built_members() -> None:
    prob = load_team(TRIO)
    members = []
    for name, r in [
        ("planar4_a", [0.25, 0.0]),
        ("planar4_b", [-0.125, 0.2165063509]),
        ("planar4_c", [-0.125, -0.2165063509]),
    ]:
        rb = load(name)
        q = np.array([0.9, -0.9, -0.7, -0.6])
        P = force_polytope(rb.task_jacobian(q), rb.tau_max, rb.gravity_torque(q))
        members.append((P, grasp_wrench_map(np.array(r), True)))
    a = team_max_wrench_along(prob.build(), prob.direction).magnitude
    assert a == pytest.approx(team_max_wrench_along(members, [1, 0, 0]).magnitude, rel=1e-12)


def test_grasp_from_base_and_object_position() -> None:
    raw = {
        "direction": [0.0, 1.0, 0.0],
        "object_position": [0.3, 0.1],
        "robot": [{"robot": "planar4_a", "q": [0.9, -0.9, -0.7, -0.6], "base": [0.0, 0.0]}],
    }
    prob = parse_team(raw)
    ee = load("planar4_a").ee_position(np.array([0.9, -0.9, -0.7, -0.6]))[:2]
    assert np.allclose(prob.members[0][1], ee - np.array([0.3, 0.1]))


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"direction": [1.0, 0.0]}, "direction"),
        ({"extra": 1}, "extra"),
        ({"robot": []}, "robot"),
        ({"robot": [{"robot": "planar4_a", "q": [0.0] * 4}]}, "grasp"),
        ({"robot": [{"robot": "planar4_a", "q": [0.0] * 3, "grasp": [0, 0]}]}, "q"),
        ({"robot": [{"robot": "planar4_a", "q": [0.0] * 4, "grasp": [0.0, 0.0], "x": 1}]}, "x"),
    ],
)
def test_malformed_team_files(change: dict, field: str) -> None:
    raw = {
        "direction": [1.0, 0.0, 0.0],
        "robot": [{"robot": "planar4_a", "q": [0.0] * 4, "grasp": [0.1, 0.0]}],
    }
    raw.update(change)
    with pytest.raises(ScenarioError, match=field):
        parse_team(raw, "t.toml")


def test_cli_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "team.png"
    assert main(["team-capability", str(TRIO), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000
    shares = np.array(out["result"]["shares"])
    assert np.allclose(shares.sum(axis=0), out["result"]["wrench"])
    assert out["polytope"]["rank"] == 3
    bad = tmp_path / "bad.toml"
    bad.write_text("direction = [1, 0, 0]\n")
    assert main(["team-capability", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot" in err[0]
