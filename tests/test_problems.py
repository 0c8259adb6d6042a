"""Capability problem files and the solver comparison against the exact vertex set."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from da3c_opt.capability import max_force_along
from da3c_opt.capability.compare import (
    REFERENCE_RTOL,
    compare_solvers,
    vertex_reference,
)
from da3c_opt.capability.problem import directional_problem
from da3c_opt.capability.registry import _BACKENDS, Backend
from da3c_opt.errors import InvalidInputError, ScenarioError, SolverError, UnknownNameError
from da3c_opt.geometry import force_polytope
from da3c_opt.problems import (
    DATA_DIR,
    CapabilityProblem,
    builtin_problem_path,
    builtin_problems,
    load,
)
from da3c_opt.robots import load as load_robot
from da3c_opt.robots import planar_arm_urdf

REPO_PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


# ---------------------------------------------------------------------------- shipped problems
def test_builtin_list_matches_files():
    names = builtin_problems()
    assert names == sorted(p.stem for p in DATA_DIR.glob("*.toml"))
    assert len(names) >= 6


def test_repo_and_package_copies_identical():
    repo = {p.name: p.read_bytes() for p in REPO_PROBLEMS.glob("*.toml")}
    pkg = {p.name: p.read_bytes() for p in DATA_DIR.glob("*.toml")}
    assert repo.keys() == pkg.keys()
    for name in repo:
        assert repo[name] == pkg[name], f"problems/{name} differs from the packaged copy"


def test_required_problem_kinds_present():
    probs = [load(n) for n in builtin_problems()]
    planar = {p.robot for p in probs if p.robot and p.robot.startswith("planar4_")}
    assert planar == {"planar4_a", "planar4_b", "planar4_c"}
    moving_iiwa = {p.q for p in probs if p.robot == "iiwa14" and any(p.dq) and any(p.ddq)}
    assert len(moving_iiwa) >= 2  # two configurations, with motion (gravity always acts)
    assert len({p.q for p in probs if p.robot == "panda"}) >= 2
    assert any(p.rows == (0, 1, 2, 3, 4, 5) for p in probs)


@pytest.mark.parametrize("name", builtin_problems())
def test_builtin_problem_builds_consistently(name):
    p = load(name)
    assert isinstance(p, CapabilityProblem)
    assert p.name == name == Path(p.source or "").stem
    robot = p.robot_model()
    x = p.build()
    rows = p.task_rows()
    n = robot.n
    assert x.J.shape == (len(rows), n)
    assert x.tau_max.shape == x.bias.shape == (n,)
    # independent evaluation: rows of the full Jacobian, bias = H q̈ + nle(q, q̇)
    q, dq, ddq = (np.asarray(v) for v in (p.q, p.dq, p.ddq))
    np.testing.assert_allclose(x.J, robot.jacobian(q)[list(rows)], rtol=0, atol=1e-12)
    bias = robot.mass_matrix(q) @ ddq + robot.nonlinear_effects(q, dq)
    np.testing.assert_allclose(x.bias, bias, rtol=1e-10, atol=1e-10)
    assert np.all(np.abs(x.bias) < x.tau_max)  # the motion itself is feasible
    # by name and by path: the same problem
    assert load(builtin_problem_path(name)).q == p.q


@pytest.mark.parametrize("name", builtin_problems())
def test_reference_equals_lp_and_lies_on_boundary(name):
    p = load(name)
    x = p.build()
    dp = directional_problem(x.J, x.tau_max, x.direction, x.bias)
    ref = vertex_reference(dp, x.two_sided)
    assert ref.discrepancy <= REFERENCE_RTOL
    # independent LP (HiGHS via scipy): max α s.t. A (α d) <= b, α >= 0 (and <= 0)
    poly = force_polytope(x.J, x.tau_max, x.bias)
    Ad = poly.A @ dp.d
    lp = linprog([-1.0], A_ub=Ad[:, None], b_ub=poly.b, bounds=[(0, None)], method="highs")
    assert lp.status == 0
    assert ref.alpha_with == pytest.approx(lp.x[0], rel=1e-9)
    if x.two_sided:
        lp2 = linprog([1.0], A_ub=Ad[:, None], b_ub=poly.b, bounds=[(None, 0)], method="highs")
        assert ref.alpha_against == pytest.approx(-lp2.x[0], rel=1e-9)
    # α* d on the boundary: feasible, and a hair further is not
    assert poly.contains(ref.force, tol=1e-9 * max(1.0, ref.magnitude))
    assert not poly.contains(ref.force * (1 + 1e-6), tol=0.0)
    # the library's closed form (the default backend) gives the same force
    res = p.solve()
    assert min(np.linalg.norm(res.force - f) for f in ref.optimal_forces()) <= 1e-9 * ref.magnitude


def test_two_sided_tie_accepts_both_senses():
    # planar4_c is at rest: no bias, the polytope is symmetric, ±α d are both optimal
    p = load("planar4_c")
    x = p.build()
    assert p.two_sided and not np.any(x.bias)
    ref = vertex_reference(directional_problem(x.J, x.tau_max, x.direction, x.bias), True)
    forces = ref.optimal_forces()
    assert len(forces) == 2
    np.testing.assert_allclose(forces[0], -forces[1], atol=1e-12)
    assert ref.error_of(-ref.force) == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------------- malformed files
GOOD = """
robot = "planar4_a"
q = [0.9, -0.9, -0.7, -0.6]
dq = [0.0, 0.0, 0.0, 0.0]
ddq = [0.0, 0.0, 0.0, 0.0]
direction = [1.0, 0.0]
"""


def _replace(text: str, key: str, value: str | None) -> str:
    lines = [ln for ln in text.strip().splitlines() if not ln.startswith(f"{key} ")]
    if value is not None:
        lines.append(f"{key} = {value}")
    return "\n".join(lines) + "\n"


MALFORMED = [
    ("unknown key", _replace(GOOD, "colour", '"red"'), ScenarioError, "colour"),
    ("missing q", _replace(GOOD, "q", None), ScenarioError, "q"),
    ("missing direction", _replace(GOOD, "direction", None), ScenarioError, "direction"),
    ("missing robot", _replace(GOOD, "robot", None), ScenarioError, "robot"),
    ("robot and urdf", _replace(GOOD, "urdf", '"x.urdf"'), ScenarioError, "robot"),
    ("unknown robot", _replace(GOOD, "robot", '"r2d2"'), UnknownNameError, "robot"),
    ("robot not a string", _replace(GOOD, "robot", "3"), ScenarioError, "robot"),
    ("q a string", _replace(GOOD, "q", '"home"'), ScenarioError, "q"),
    ("q entry a string", _replace(GOOD, "q", '[0.9, "a", 0.0, 0.0]'), ScenarioError, "q[1]"),
    ("q entry a bool", _replace(GOOD, "q", "[0.9, true, 0.0, 0.0]"), ScenarioError, "q[1]"),
    ("q nan", _replace(GOOD, "q", "[0.9, nan, 0.0, 0.0]"), ScenarioError, "q[1]"),
    ("q too short", _replace(GOOD, "q", "[0.9, 0.1, 0.0]"), ScenarioError, "q"),
    ("dq wrong length", _replace(GOOD, "dq", "[0.0, 0.0]"), ScenarioError, "dq"),
    ("ddq inf", _replace(GOOD, "ddq", "[0.0, inf, 0.0, 0.0]"), ScenarioError, "ddq[1]"),
    ("direction wrong length", _replace(GOOD, "direction", "[1.0, 0.0, 0.0]"), ScenarioError,
     "direction"),
    ("direction zero", _replace(GOOD, "direction", "[0.0, 0.0]"), ScenarioError, "direction"),
    ("rows out of range", _replace(GOOD, "rows", "[0, 7]"), ScenarioError, "rows"),
    ("rows duplicate", _replace(GOOD, "rows", "[0, 0]"), ScenarioError, "rows"),
    ("rows not ints", _replace(GOOD, "rows", "[0.0, 1.0]"), ScenarioError, "rows"),
    ("rows vs direction", _replace(GOOD, "rows", "[0, 1, 5]"), ScenarioError, "direction"),
    ("tau_max negative", _replace(GOOD, "tau_max", "[1.0, -1.0, 1.0, 1.0]"), ScenarioError,
     "tau_max"),
    ("tau_max wrong length", _replace(GOOD, "tau_max", "[1.0, 1.0]"), ScenarioError, "tau_max"),
    ("two_sided not bool", _replace(GOOD, "two_sided", '"yes"'), ScenarioError, "two_sided"),
    ("ee_frame with builtin", _replace(GOOD, "ee_frame", '"ee"'), ScenarioError, "ee_frame"),
    ("name empty", _replace(GOOD, "name", '""'), ScenarioError, "name"),
    ("description not str", _replace(GOOD, "description", "1"), ScenarioError, "description"),
    ("bad toml", GOOD + "q = [1, 2\n", ScenarioError, None),
    ("bad toml syntax", "robot = planar4_a\n", ScenarioError, None),
]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "error", "field"),
    [pytest.param(t, e, f, id=i) for i, t, e, f in MALFORMED],
)
def test_malformed_file_names_field_and_file(tmp_path, text, error, field):
    path = tmp_path / "broken_problem.toml"
    path.write_text(text)
    with pytest.raises(error) as info:
        load(path)
    msg = str(info.value)
    # the error names the file and the field (bad TOML: the file alone)
    assert info.value.argument == (str(path) if field is None else f"{path}: {field}")
    assert "\n" not in msg  # one line for the CLI
    if isinstance(info.value, UnknownNameError):
        assert "planar4_a" in info.value.known


def test_good_template_loads(tmp_path):
    path = tmp_path / "fine.toml"
    path.write_text(GOOD)
    p = load(path)
    assert p.name == "fine" and p.robot == "planar4_a" and p.rows is None and not p.two_sided


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(ScenarioError, match="nothere.toml"):
        load(tmp_path / "nothere.toml")
    with pytest.raises(UnknownNameError) as info:
        load("no_such_problem")
    assert "planar4_a" in info.value.known and info.value.argument == "problem"


def test_defaults_and_tau_override(tmp_path):
    path = tmp_path / "static.toml"
    path.write_text(
        'robot = "planar4_b"\nq = [0.1, 0.2, 0.3, 0.4]\ndirection = [0.0, 1.0]\n'
        "tau_max = [2.0, 2.0, 2.0, 2.0]\n"
    )
    p = load(path)
    assert p.dq == p.ddq == (0.0,) * 4
    x = p.build()
    np.testing.assert_array_equal(x.tau_max, [2.0] * 4)
    np.testing.assert_array_equal(x.bias, np.zeros(4))
    # no bias: the capability scales linearly with the limits (0.6 -> 2.0 N·m)
    base = load_robot("planar4_b")
    ref = max_force_along(base.task_jacobian(p.q), base.tau_max, p.direction)
    assert p.solve().magnitude == pytest.approx(ref.magnitude * 2.0 / 0.6, rel=1e-12)


# ---------------------------------------------------------------------------- URDF problems
def _write_urdf(tmp_path: Path) -> Path:
    urdf = tmp_path / "robots" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(planar_arm_urdf((0.3, 0.25, 0.2, 0.15), (0.4, 0.3, 0.2, 0.1), effort=[0.8] * 4))
    return urdf


def test_urdf_problem_matches_builtin(tmp_path):
    _write_urdf(tmp_path)
    path = tmp_path / "urdf_problem.toml"
    body = GOOD.replace('robot = "planar4_a"', 'urdf = "robots/arm.urdf"\nee_frame = "ee"')
    path.write_text(body + "rows = [0, 1]\n")  # URDF robots default to rows x, y, z
    p = load(path)
    assert p.robot is None and Path(p.urdf or "").is_file()
    ref = load(_good(tmp_path))
    np.testing.assert_allclose(p.build().J, ref.build().J, atol=1e-12)
    assert p.solve().magnitude == pytest.approx(ref.solve().magnitude, rel=1e-12)


def _good(tmp_path: Path) -> Path:
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    return path


@pytest.mark.parametrize(
    ("edit", "error", "field"),
    [
        ('urdf = "robots/missing.urdf"\nee_frame = "ee"', ScenarioError, "urdf"),
        ('urdf = "robots/arm.urdf"', ScenarioError, "ee_frame"),
        ('urdf = "robots/arm.urdf"\nee_frame = "nope"', UnknownNameError, "ee_frame"),
    ],
)
def test_urdf_problem_errors(tmp_path, edit, error, field):
    _write_urdf(tmp_path)
    path = tmp_path / "bad_urdf.toml"
    path.write_text(GOOD.replace('robot = "planar4_a"', edit) + "rows = [0, 1]\n")
    with pytest.raises(error) as info:
        load(path)
    assert info.value.argument == f"{path}: {field}"


# ---------------------------------------------------------------------------- compare_solvers
def test_compare_every_backend_within_tolerance():
    rows = compare_solvers(["planar4_a", "iiwa14_side", "iiwa14_wrench"], repeat=1)
    pairs = {(r.backend, r.solver) for r in rows}
    from da3c_opt.capability import available_backends, available_solvers

    assert pairs == {(b, s) for b in available_backends() for s in available_solvers(b)}
    assert len(rows) == 3 * len(pairs)
    for r in rows:
        assert r.status == "optimal", r
        assert r.rel_error is not None and r.rel_error <= r.tolerance, r
        assert r.median_time is not None and r.median_time > 0
        assert r.ok
    cf = [r for r in rows if r.backend == "closed_form"]
    assert all(r.rel_error is not None and r.rel_error <= 1e-12 for r in cf)


def _fake_backend(name: str, fail: str) -> Backend:
    from da3c_opt.capability.result import CapabilityResult

    def solve(p, solver, two_sided):
        if fail == "raise":
            raise SolverError("exploded", backend=name, solver=solver, status="numerical_error")
        if fail == "crash":
            raise ZeroDivisionError("bug in a plugin")
        if fail == "nan":
            return CapabilityResult(p.d * math.nan, math.nan, None, "optimal", name, solver, 1e-6)
        return CapabilityResult(1.01 * p.d, 1.01, None, "optimal", name, solver, 1e-6)

    return Backend(
        name=name, solvers=lambda: ["s1"], default_solver="s1", solve=solve,
        tolerance=lambda s: 1e-6,
    )  # fmt: skip


def test_compare_failures_become_rows(monkeypatch):
    for fail in ("raise", "crash", "nan", "wrong"):
        monkeypatch.setitem(_BACKENDS, f"fake_{fail}", _fake_backend(f"fake_{fail}", fail))
    rows = compare_solvers(
        ["planar4_b"], repeat=2, backends=["closed_form", "fake_raise", "fake_crash", "fake_nan",
                                           "fake_wrong"],
    )  # fmt: skip
    by = {r.backend: r for r in rows}
    assert by["closed_form"].ok
    assert not by["fake_raise"].ok and "SolverError" in by["fake_raise"].status
    assert "numerical_error" in by["fake_raise"].status
    assert "ZeroDivisionError" in by["fake_crash"].status and by["fake_crash"].rel_error is None
    assert "invalid force" in by["fake_nan"].status and by["fake_nan"].abs_error is None
    wrong = by["fake_wrong"]
    assert wrong.status == "optimal" and not wrong.ok
    # F = 1.01 d against α* d: the error is |α* − 1.01|
    assert wrong.abs_error == pytest.approx(abs(wrong.reference - 1.01), rel=1e-12)
    for r in rows:  # every row serialises without NaN
        d = r.to_dict()
        assert all(not (isinstance(v, float) and math.isnan(v)) for v in d.values())


def test_compare_bad_arguments():
    with pytest.raises(InvalidInputError, match="repeat"):
        compare_solvers(["planar4_a"], repeat=0)
    with pytest.raises(UnknownNameError):
        compare_solvers(["planar4_a"], repeat=1, backends=["nope"])
    with pytest.raises(UnknownNameError):
        compare_solvers(["nope"], repeat=1)


@pytest.mark.parametrize(("m", "n"), [(2, 4), (3, 7), (6, 7)])
def test_vertex_reference_random_problems(rng, m, n):
    from conftest import random_problem

    for k in range(15):
        J, tau, bias = random_problem(rng, m, n)
        d = rng.normal(size=m)
        two_sided = bool(k % 2)
        dp = directional_problem(J, tau, d, bias)
        ref = vertex_reference(dp, two_sided)  # raises if the closed form disagrees
        poly = force_polytope(J, tau, bias)
        Ad = poly.A @ dp.d
        lp = linprog([-1.0], A_ub=Ad[:, None], b_ub=poly.b, bounds=[(0, None)], method="highs")
        assert ref.alpha_with == pytest.approx(lp.x[0], rel=1e-9)
        assert ref.n_vertices == poly.vertices.shape[0]
        if two_sided:
            lp2 = linprog([1.0], A_ub=Ad[:, None], b_ub=poly.b, bounds=[(None, 0)], method="highs")
            assert abs(ref.alpha) == pytest.approx(max(lp.x[0], -lp2.x[0]), rel=1e-9)
