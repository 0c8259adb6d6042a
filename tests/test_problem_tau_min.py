"""Asymmetric torque limits (tau_min) in problem files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.capability import max_force_along
from da3c_opt.cli import main
from da3c_opt.errors import ScenarioError
from da3c_opt.problems import load

TEXT = """robot = "planar4_a"
q = [0.9, -0.9, -0.7, -0.6]
direction = [-1.0, 0.0]
tau_min = [-0.3, -0.3, -0.3, -0.3]
"""


def test_tau_min_changes_the_answer_as_the_lp_says(tmp_path: Path) -> None:
    from scipy.optimize import linprog

    f = tmp_path / "p.toml"
    f.write_text(TEXT)
    prob = load(f)
    x = prob.build()
    assert np.allclose(x.tau_min, [-0.3, -0.3, -0.3, -0.3])
    res = prob.solve()
    g = x.J.T @ x.direction
    lp = linprog(
        [-1.0],
        A_ub=np.vstack([g[:, None], -g[:, None]]),
        b_ub=np.concatenate([x.tau_max - x.bias, x.bias - x.tau_min]),
        bounds=[(0, None)],
        method="highs",
    )
    assert res.magnitude == pytest.approx(-lp.fun, rel=1e-12)
    sym = max_force_along(x.J, x.tau_max, x.direction, x.bias)
    assert res.magnitude < sym.magnitude  # the tighter lower limit binds here
    assert main(["capability", str(f), "--json"]) == 0


def test_cli_capability_uses_tau_min(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "p.toml"
    f.write_text(TEXT)
    assert main(["capability", str(f), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["result"]["magnitude"] == pytest.approx(load(f).solve().magnitude)


@pytest.mark.parametrize(
    "bad", ["tau_min = [-0.3, -0.3, -0.3]", "tau_min = [0.9, -0.3, -0.3, -0.3]"]
)
def test_bad_tau_min(tmp_path: Path, bad: str) -> None:
    f = tmp_path / "p.toml"
    f.write_text(TEXT.replace("tau_min = [-0.3, -0.3, -0.3, -0.3]", bad))
    with pytest.raises(ScenarioError, match="tau_min"):
        load(f)
