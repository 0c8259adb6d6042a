"""``da3c capability``, ``da3c compare-solvers`` and ``da3c polytope`` through ``cli.main``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from da3c_opt.capability import available_backends, available_solvers, get_backend
from da3c_opt.cli import main
from da3c_opt.geometry import force_polytope, wfme
from da3c_opt.problems import builtin_problem_path, builtin_problems, load

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _json(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0
    return json.loads(out)  # exactly one JSON object: json.loads fails on trailing text


# ---------------------------------------------------------------------------- capability
@pytest.mark.parametrize("name", ["planar4_a", "iiwa14_home", "iiwa14_wrench", "planar4_c"])
def test_capability_json_matches_library(capsys, name):
    out = _json(capsys, ["capability", name, "--json"])
    ref = load(name).solve()
    assert out["problem"] == name
    assert out["result"]["backend"] == "closed_form" and out["result"]["status"] == "optimal"
    np.testing.assert_allclose(out["result"]["force"], ref.force, rtol=0, atol=1e-12)
    assert out["result"]["magnitude"] == pytest.approx(ref.magnitude, rel=1e-14)
    assert out["result"]["limiting_joint"] == ref.limiting_joint
    np.testing.assert_allclose(out["bias"], load(name).build().bias, atol=1e-12)


def test_capability_by_path_and_text(capsys):
    path = str(builtin_problem_path("panda_side"))
    rc = main(["capability", path])
    text = capsys.readouterr().out
    assert rc == 0
    ref = load(path).solve()
    assert f"{ref.magnitude:.6g}" in text and "limiting joint" in text


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "closed_form"])
def test_capability_other_backends_agree(capsys, backend):
    be = get_backend(backend)
    solver = be.default_solver
    argv = ["capability", "iiwa14_side", "--backend", backend, "--json"]
    if solver is not None:
        argv += ["--solver", solver]
    out = _json(capsys, argv)
    ref = load("iiwa14_side").solve()
    err = np.linalg.norm(np.asarray(out["result"]["force"]) - ref.force) / ref.magnitude
    assert err <= be.tolerance(solver)
    assert out["result"]["backend"] == backend


def test_two_sided_flag(capsys):
    # iiwa14_home pushes down; two-sided may also push up, the larger magnitude wins
    one = _json(capsys, ["capability", "iiwa14_home", "--json"])
    two = _json(capsys, ["capability", "iiwa14_home", "--two-sided", "--json"])
    assert two["two_sided"] and not one["two_sided"]
    assert two["result"]["magnitude"] >= one["result"]["magnitude"] - 1e-9
    p = load("iiwa14_home").build()
    from da3c_opt.capability import max_force_along

    up = max_force_along(p.J, p.tau_max, -p.direction, p.bias)
    assert two["result"]["magnitude"] == pytest.approx(
        max(up.magnitude, one["result"]["magnitude"]), rel=1e-12
    )


# ---------------------------------------------------------------------------- compare-solvers
def test_compare_solvers_json_rows_within_tolerance(capsys):
    out = _json(capsys, ["compare-solvers", "planar4_b", "panda_home", "--repeat", "2", "--json"])
    pairs = {(b, s) for b in available_backends() for s in available_solvers(b)}
    assert len(out["rows"]) == 2 * len(pairs)
    assert {(r["backend"], r["solver"]) for r in out["rows"]} == pairs
    for r in out["rows"]:
        assert r["status"] == "optimal", r
        assert r["rel_error"] <= get_backend(r["backend"]).tolerance(r["solver"]), r
        assert r["repeats"] == 2 and r["ok"]
    assert out["n_failed"] == 0
    for name in ("planar4_b", "panda_home"):
        ref = out["references"][name]
        assert abs(ref["alpha"]) == pytest.approx(load(name).solve().magnitude, rel=1e-9)


def test_compare_solvers_table_is_aligned(capsys):
    rc = main(["compare-solvers", "planar4_a", "--repeat", "1", "--backend", "closed_form"])
    cap = capsys.readouterr()
    assert rc == 0
    lines = cap.out.splitlines()
    header = lines[0]
    for col in ("problem", "backend", "solver", "median µs", "abs err", "rel err", "status"):
        assert col in header
    body = [ln for ln in lines[2:] if ln.startswith("planar4_a")]
    assert len(body) == 1
    status_col = header.index("status")
    assert body[0][status_col:].startswith("optimal")
    # right-aligned numeric columns end where their header ends
    end = header.index("rel err") + len("rel err")
    assert body[0][end - 1] != " " and body[0][end] == " "
    assert "planar4_a" in cap.err  # progress goes to stderr


def test_compare_solvers_defaults_to_every_builtin(capsys):
    out = _json(capsys, ["compare-solvers", "--repeat", "1", "--backend", "closed_form", "--json"])
    assert sorted({r["problem"] for r in out["rows"]}) == builtin_problems()
    listed = _json(capsys, ["compare-solvers", "--list", "--json"])
    assert listed["problems"] == builtin_problems()


# ---------------------------------------------------------------------------- polytope
@pytest.mark.parametrize(
    ("name", "dim", "sliced"),
    [("planar4_a", 2, False), ("panda_side", 3, False), ("iiwa14_wrench", 3, True)],
)
def test_polytope_plot_written(capsys, tmp_path, name, dim, sliced):
    png = tmp_path / f"{name}.png"
    out = _json(capsys, ["polytope", name, "--plot", str(png), "--json", "--dpi", "60"])
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000
    assert out["plot"]["dim"] == dim and out["plot"]["sliced"] == sliced
    x = load(name).build()
    # the JSON vertex set is the library's exact polytope
    V = force_polytope(x.J, x.tau_max, x.bias).vertices
    np.testing.assert_allclose(np.asarray(out["vertices"]), V, atol=1e-9)
    np.testing.assert_allclose(out["wfme"]["axes"], wfme(x.J, x.tau_max).axes, rtol=1e-12)
    # the drawn arrow: full problem, or the pure-force maximum on the zero-moment slice
    from da3c_opt.capability import max_force_along

    if sliced:
        ref = max_force_along(x.J[:3], x.tau_max, x.direction[:3], x.bias)
    else:
        ref = max_force_along(x.J, x.tau_max, x.direction, x.bias, two_sided=x.two_sided)
    np.testing.assert_allclose(out["plot"]["max_force"], ref.force, atol=1e-9)


def test_polytope_text(capsys):
    rc = main(["polytope", "planar4_b"])
    text = capsys.readouterr().out
    assert rc == 0
    n = force_polytope(*(lambda x: (x.J, x.tau_max, x.bias))(load("planar4_b").build())).vertices
    assert f"{n.shape[0]} exact vertices" in text


# ---------------------------------------------------------------------------- bad input
def _bad_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('robot = "planar4_a"\nq = [0.0, 0.0]\ndirection = [1.0, 0.0]\n')
    return str(p)


@pytest.mark.parametrize(
    "argv",
    [
        ["capability", "no_such_problem"],
        ["capability", "BAD"],
        ["capability", "planar4_a", "--backend", "nope"],
        ["capability", "planar4_a", "--solver", "nope"],
        ["compare-solvers", "planar4_a", "BAD"],
        ["compare-solvers", "planar4_a", "--repeat", "0"],
        ["compare-solvers", "planar4_a", "--backend", "nope"],
        ["polytope", "BAD", "--plot", "x.png"],
        ["polytope", "planar4_a", "--plot", "/no/such/dir/x.png"],
        ["capability", "no_such_problem", "--json"],
    ],
)
def test_bad_input_exit_2_one_line(capsys, tmp_path, argv):
    argv = [_bad_file(tmp_path) if a == "BAD" else a for a in argv]
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    err = lines[0]
    assert err.startswith(f"da3c {argv[0]}: error: ")
    if any(a.endswith("bad.toml") for a in argv):
        assert "bad.toml: q: expected 4 values" in err


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for cmd in ("capability", "compare-solvers", "polytope"):
        assert cmd in out


def test_compare_solvers_strict_exit_code(capsys, monkeypatch):
    from da3c_opt.capability.registry import _BACKENDS, Backend

    def solve(p, solver, two_sided):
        raise RuntimeError("plugin crashed")

    fake = Backend("fake", lambda: ["s"], "s", solve, lambda s: 1e-6)
    monkeypatch.setitem(_BACKENDS, "fake", fake)
    argv = ["compare-solvers", "planar4_a", "--repeat", "1", "--backend", "closed_form"]
    out = _json(capsys, [*argv, "--backend", "fake", "--json"])  # not strict: still exit 0
    row = {r["backend"]: r for r in out["rows"]}["fake"]
    assert row["status"] == "RuntimeError: plugin crashed" and not row["ok"]
    assert out["n_failed"] == 1
    assert main([*argv, "--backend", "fake", "--strict"]) == 1
    text = capsys.readouterr().out
    assert "RuntimeError: plugin crashed" in text and "1 of 2 entries" in text
    assert main([*argv, "--strict"]) == 0
