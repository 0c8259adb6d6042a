"""Numerics at the edges give typed errors (never NaN), and every CLI failure is one line."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.capability.compare import vertex_reference
from da3c_opt.capability.problem import directional_problem
from da3c_opt.cli import escape_control, main
from da3c_opt.errors import InvalidInputError, ScenarioError, SolverError
from da3c_opt.geometry.ellipsoids import wfme

J = np.array([[1.0, 0.5, 0.2], [0.1, 1.0, 0.3]])
PLANAR = Path(__file__).resolve().parents[1] / "problems" / "planar4_a.toml"


# ------------------------------------------------------------------ WFME at tiny / huge limits
@pytest.mark.parametrize("scale", [1e-150, 1e-100, 1e-20, 1e20, 1e100, 1e150])
def test_wfme_scales_exactly_with_the_limits(scale):
    # M^f = (J W² Jᵀ)⁻¹ with W = 1/tau: scaling tau by s scales the axes by s exactly
    ref = wfme(J, [1.0, 2.0, 0.5]).axes
    got = wfme(J, np.array([1.0, 2.0, 0.5]) * scale).axes
    np.testing.assert_allclose(got / scale, ref, rtol=1e-12)


@pytest.mark.parametrize("tau", [1e-160, 1e-200, 1e-300, 5e-324, 1e160, 1e300])
def test_wfme_out_of_range_limits_raise_never_nan(tau):
    with pytest.raises(InvalidInputError) as info:
        wfme(J, np.full(3, tau))
    assert info.value.argument == "tau_max" and "float range" in str(info.value)


def test_wfme_of_a_tiny_full_rank_jacobian_is_not_called_singular():
    np.testing.assert_allclose(wfme(J * 1e-9, [1, 1, 1]).axes, wfme(J, [1, 1, 1]).axes * 1e9)


# ------------------------------------------------------------------ vertex reference / qhull
@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e-100, 1e100, 1e300])
def test_vertex_reference_at_extreme_limits_matches_the_closed_form(scale):
    p1 = directional_problem(J, np.ones(3), [1.0, 0.3], np.full(3, 0.2))
    ps = directional_problem(J, np.full(3, scale), [1.0, 0.3], np.full(3, 0.2 * scale))
    r1, rs = vertex_reference(p1), vertex_reference(ps)
    assert rs.alpha == pytest.approx(r1.alpha * scale, rel=1e-12)
    assert rs.closed_form_alpha == pytest.approx(rs.alpha, rel=1e-12)


def test_qhull_failure_is_a_solver_error_and_one_cli_line(monkeypatch, capsys):
    import scipy.spatial

    def broken(*a, **k):
        raise scipy.spatial.QhullError("QH6214 qhull input error: not enough points\nmore")

    monkeypatch.setattr(scipy.spatial, "ConvexHull", broken)
    p = directional_problem(J, np.ones(3), [1.0, 0.3], np.zeros(3))
    with pytest.raises(SolverError, match="qhull cannot build") as info:
        vertex_reference(p)
    assert info.value.solver == "qhull" and "\n" not in str(info.value)
    assert main(["compare-solvers", str(PLANAR), "--repeat", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "qhull" in err and "Traceback" not in err


# ------------------------------------------------------------------ one line on stderr
def _cli(args, **kw):
    proc = subprocess.run(
        [sys.executable, "-m", "da3c_opt", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        **kw,
    )
    return proc.returncode, proc.stderr


def _in_process(args, capfd):
    """``main(args)`` in this process, stderr captured at fd level: for input errors raised
    before any work starts, where a subprocess adds only the interpreter's start-up (the
    file-system, signal and rlimit tests above and below keep a real process)."""
    capfd.readouterr()
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse
        rc = exc.code
    return rc, capfd.readouterr().err


def assert_one_line(rc, err, *words):
    assert rc != 0, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err


def test_output_path_that_is_a_file_or_unwritable(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    assert_one_line(*_cli(["polytope", str(PLANAR), "--plot", str(f / "x.png")]), "afile")
    # a short motion: the output directory is written after the run, whatever its length
    assert_one_line(*_cli(["sim", "e1", "--duration", "0.1", "--out", str(f)]), "afile")
    sweep = ["sweep", "capability_planar", "--out", str(f), "--no-progress"]
    assert_one_line(*_cli(sweep), "afile")


def _small_files() -> None:  # in the child: files may not grow beyond 2 kB (as a full disk)
    import resource
    import signal

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE semantics")
def test_full_disk(tmp_path):
    rc, err = _cli(
        ["polytope", str(PLANAR), "--plot", str(tmp_path / "x.png")], preexec_fn=_small_files
    )
    assert_one_line(rc, err, "File too large")
    spec = tmp_path / "s.toml"
    spec.write_text('target = "capability"\nsamples = 60\n')
    rc, err = _cli(
        ["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress", "--workers", "1"],
        preexec_fn=_small_files,
    )
    assert_one_line(rc, err)


def test_read_only_file_system_or_permission_denied(tmp_path):
    ro = Path("/proc/self")  # read-only for everyone, root included
    assert_one_line(*_cli(["polytope", str(PLANAR), "--plot", str(ro / "x.png")]), "x.png")
    assert_one_line(*_cli(["sim", "e1", "--duration", "0.1", "--out", str(ro / "out")]), "out")


def test_deep_toml_huge_integers_and_overflowing_bounds(tmp_path, capfd):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    for cmd in (["sweep", str(deep)], ["capability", str(deep)]):
        rc, err = _in_process(cmd, capfd)
        assert_one_line(rc, err)
        assert rc == 2, err  # a typed error, not an internal one
    big = tmp_path / "big.toml"
    big.write_text(f'target = "capability"\nseed = {"9" * 400}\nsamples = 1\n')
    rc, err = _in_process(["sweep", str(big), "--dry-run"], capfd)
    assert_one_line(rc, err, "seed", "huge integer")
    for low, high in (("-1e308", "1e308"), (f"-{'9' * 400}", "1.0")):
        ov = tmp_path / "ov.toml"
        ov.write_text(
            'target = "capability"\nsamples = 2\n[parameters.tau_scale]\n'
            f'dist = "uniform"\nlow = {low}\nhigh = {high}\n'
        )
        rc, err = _in_process(["sweep", str(ov), "--dry-run"], capfd)
        assert_one_line(rc, err, "parameters.tau_scale")
        assert rc == 2
    norm = tmp_path / "norm.toml"
    norm.write_text(
        'target = "capability"\nsamples = 2\n[parameters.tau_scale]\n'
        'dist = "normal"\nmean = 1e308\nstd = 1e307\nlow = 0.5\nhigh = 1.5\n'
    )
    assert_one_line(*_in_process(["sweep", str(norm), "--dry-run"], capfd), "parameters.tau_scale")


def test_deep_toml_through_the_python_api_is_a_scenario_error(tmp_path):
    from da3c_opt.problems import load
    from da3c_opt.sweep import load_spec

    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    for loader in (load, load_spec):
        with pytest.raises(ScenarioError):
            loader(deep)


def test_runtime_warnings_before_an_error_are_dropped(monkeypatch, capsys):
    import da3c_opt.cli.capability_cmd as cap

    def noisy(args):
        np.log(np.zeros(1))  # a numpy RuntimeWarning
        raise InvalidInputError("direction", "a non-zero direction")

    monkeypatch.setattr(cap, "run_capability", noisy)
    parser_args = ["capability", str(PLANAR)]
    import da3c_opt.cli as cli

    real = cli.build_parser

    def build():
        p = real()
        p._subparsers._group_actions[0].choices["capability"].set_defaults(func=noisy)
        return p

    monkeypatch.setattr(cli, "build_parser", build)
    assert main(parser_args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "RuntimeWarning" not in err and "direction" in err


def test_unexpected_exception_is_one_line_and_debug_shows_it(monkeypatch, capsys):
    import da3c_opt.cli as cli

    real = cli.build_parser

    def boom(args):
        raise ZeroDivisionError("bug\nsecond line")

    def build():
        p = real()
        p._subparsers._group_actions[0].choices["capability"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(cli, "build_parser", build)
    assert main(["capability", "x"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: ZeroDivisionError: bug\\nsecond" in err
    monkeypatch.setenv("DA3C_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["capability", "x"])


@pytest.mark.parametrize(
    "text, shown",
    [
        ("a\nb", "a\\nb"),
        ("\x1b[31mred", "\\x1b[31mred"),
        ("tab\there", "tab\\there"),
        ("line\u2028sep", "line\\u2028sep"),
        ("bell\x07\r", "bell\\x07\\r"),
    ],
)
def test_control_characters_are_escaped(text, shown):
    assert escape_control(text) == shown


def test_control_characters_in_user_strings_never_reach_the_terminal(tmp_path, capfd):
    prob = tmp_path / "p.toml"
    prob.write_text(
        PLANAR.read_text().replace('robot = "planar4_a"', 'robot = "x\\u001b]0;pwn\\u0007\\nFAKE"')
    )
    rc, err = _in_process(["capability", str(prob)], capfd)
    assert_one_line(rc, err, "\\x1b]0;pwn\\x07\\nFAKE")
    assert "\x1b" not in err and "\x07" not in err
    rc, err = _in_process(["sim", "e1\nfake", "--json"], capfd)
    assert_one_line(rc, err, "e1\\nfake")


def test_sigterm_and_broken_pipe_are_quiet(tmp_path):
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, "-m", "da3c_opt", "compare-solvers", "--list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader went away (da3c ... | head -0)
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and err.count("\n") <= 1, err


# a ``da3c`` process whose one command ("hang") starts a second thread and waits for a signal
_HANGING_COMMAND = """
import argparse, sys, threading, time
import da3c_opt.cli as cli

def func(args):
    threading.Thread(target=threading.Event().wait, daemon=True).start()
    print("ready", flush=True)
    time.sleep(60)

def build_parser():
    parser = argparse.ArgumentParser(prog="da3c")
    sub = parser.add_subparsers(dest="command")
    hang = sub.add_parser("hang")
    hang.set_defaults(func=func)
    return parser

cli.build_parser = build_parser
sys.argv = ["da3c", "hang"]
cli.entry()
"""


def _hanging() -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-c", _HANGING_COMMAND],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def test_sigusr1_dumps_the_stacks_and_sigterm_still_ends_the_command():
    import signal

    from conftest import ended

    with ended(_hanging()) as proc:
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        os.kill(proc.pid, signal.SIGUSR1)  # stacks to the original stderr, the command goes on
        time.sleep(0.5)
        assert proc.poll() is None
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    text = err.decode()
    assert proc.returncode == 143 and text.rstrip().endswith("da3c: terminated"), text
    assert "Thread" in text and "in func" in text and "in wait" in text, text  # both threads
