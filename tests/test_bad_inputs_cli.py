"""Every ``da3c`` subcommand with bad arguments or files exits non-zero with exactly one readable
line on stderr and no traceback.

Most cases run in-process through :func:`da3c_opt.cli.main` (stderr captured with capsys); a few
run the installed command through ``subprocess`` to check the real process (exit code, no
traceback, nothing else on stderr).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from da3c_opt.cli import main

MALFORMED = 'q = [0.0, 1.0\ndirection = "x'


@pytest.fixture(scope="module")
def bad_toml(tmp_path_factory: pytest.TempPathFactory) -> str:
    p = tmp_path_factory.mktemp("cli") / "bad.toml"
    p.write_text(MALFORMED)
    return str(p)


@pytest.fixture(scope="module")
def wrong_toml(tmp_path_factory: pytest.TempPathFactory) -> str:
    """Valid TOML, wrong content (an unknown key)."""
    p = tmp_path_factory.mktemp("cli") / "wrong.toml"
    p.write_text('colour = "red"\n')
    return str(p)


#: (argv, a word the error line must contain). "{bad}" = malformed TOML, "{wrong}" = valid TOML
#: with the wrong content.
CASES = [
    # capability / compare-solvers / polytope
    (["capability", "/nonexistent/problem.toml"], "problem.toml"),
    (["capability", "{bad}"], "TOML"),
    (["capability", "{wrong}"], "colour"),
    (["capability", "no_such_problem"], "problem"),
    (["capability", "panda_home", "--backend", "nope"], "backend"),
    (["capability", "panda_home", "--backend", "cvxpy", "--solver", "nope"], "solver"),
    (["capability", "panda_home", "--solver", "nope"], "solver"),
    (["compare-solvers", "/nonexistent/problem.toml"], "problem.toml"),
    (["compare-solvers", "panda_home", "--repeat", "-1"], "repeat"),
    (["compare-solvers", "panda_home", "--repeat", "x"], "repeat"),
    (["compare-solvers", "panda_home", "--backend", "nope"], "backend"),
    (["polytope", "{bad}"], "TOML"),
    (["polytope", "panda_home", "--plot", "/nonexistent/dir/x.png"], "/nonexistent/dir/x.png"),
    # sim (E1-E5)
    (["sim", "e9"], "e9"),
    (["sim", "e1", "--duration", "-1"], "duration"),
    (["sim", "e2", "--duration", "-1"], "duration"),
    (["sim", "e2", "--duration", "abc"], "duration"),
    (["sim", "e2", "--scenario", "/nonexistent/e2.toml"], "scenario"),
    (["sim", "e2", "--scenario", "{bad}"], "TOML"),
    (["sim", "e3", "--duration", "-1"], "duration"),
    (["sim", "e4", "--duration", "nan"], "duration"),
    (["sim", "e5", "--duration", "-1"], "duration"),
    (["sim", "e5", "--scenario", "{bad}"], "TOML"),
    (["sim", "e5", "--shutdown", "C@x"], "shutdown"),
    # demo (E5 defaults)
    (["demo", "--duration", "-1"], "duration"),
    (["demo", "--scenario", "/nonexistent/e5.toml"], "scenario"),
    # sweep
    (["sweep", "/nonexistent/spec.toml"], "spec"),
    (["sweep", "{bad}"], "TOML"),
    (["sweep", "capability_planar", "--backend", "nope"], "backend"),
    (["sweep", "capability_planar", "--workers", "-1"], "workers"),
    # bench
    (["bench", "--markdown", "/nonexistent/dir/perf.md"], "markdown"),
    (["bench", "--only", "nope"], "only"),
    # the command itself
    (["nope"], "nope"),
]


def _argv(argv: list[str], bad: str, wrong: str) -> list[str]:
    return [a.format(bad=bad, wrong=wrong) for a in argv]


@pytest.mark.parametrize(("argv", "word"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_cli_in_process(
    argv: list[str],
    word: str,
    bad_toml: str,
    wrong_toml: str,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)  # anything a command might write stays here
    try:
        code = main(_argv(argv, bad_toml, wrong_toml))
    except SystemExit as exc:  # argparse errors
        code = exc.code if isinstance(exc.code, int) else 1
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code != 0
    assert len(lines) == 1, f"expected one line on stderr, got {lines}"
    assert "Traceback" not in err
    assert lines[0].startswith("da3c"), lines[0]
    assert "error" in lines[0]
    assert word in lines[0], f"{word!r} not in {lines[0]!r}"


SUBPROCESS_CASES = [
    ["capability", "{bad}"],
    ["sim", "e2", "--duration", "-1"],
    ["sim", "e9"],
    ["sweep", "/nonexistent/spec.toml"],
    ["compare-solvers", "panda_home", "--backend", "nope"],
]


@pytest.mark.parametrize("argv", SUBPROCESS_CASES, ids=[" ".join(a) for a in SUBPROCESS_CASES])
def test_bad_cli_subprocess(
    argv: list[str], bad_toml: str, wrong_toml: str, tmp_path: Path
) -> None:
    """The real process: non-zero exit, one line on stderr, no traceback."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run(
        [sys.executable, "-m", "da3c_opt", *_argv(argv, bad_toml, wrong_toml)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith("da3c")


def test_bench_without_repository(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``da3c bench`` from an install without ``benchmarks/``: one line saying so, exit 2."""
    monkeypatch.setenv("DA3C_BENCHMARKS", str(tmp_path / "missing"))
    assert main(["bench", "--quick"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "source repository" in lines[0]
