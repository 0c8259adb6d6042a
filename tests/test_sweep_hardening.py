"""Sweeps that cannot mix or leak: spec record, safe names, no writes through links, imports only
when allowed, no worker left behind a killed driver, streaming dry runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import da3c_opt.sweep as sweep_pkg
from da3c_opt.cli import main
from da3c_opt.errors import OutputError, ScenarioError
from da3c_opt.sweep import run_sweep, spec_from_dict
from da3c_opt.sweep import spec as spec_module

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from test_sweep_targets_helper import start_slow_sweep  # noqa: E402  (registers slow_echo)

from conftest import ended, tgkill  # noqa: E402

ECHO = {
    "target": "slow_echo",
    "seed": 3,
    "samples": 4,
    "parameters": {"x": {"dist": "uniform", "low": -1.0, "high": 1.0}, "k": {"grid": [0, 1]}},
}


def _run(spec, out, **kw):
    return run_sweep(spec, out, workers=1, progress=False, plot=False, **kw)


# ------------------------------------------------------------------ one experiment per directory
def test_resume_with_a_changed_spec_is_refused_naming_the_fields(tmp_path):
    spec = spec_from_dict(ECHO)
    _run(spec, tmp_path / "o")
    changed = dict(ECHO, seed=4, parameters=dict(ECHO["parameters"], k={"grid": [0, 2]}))
    table = (tmp_path / "o" / "results.csv").read_bytes()
    with pytest.raises(ScenarioError, match=r"changed: parameters\.k, seed") as info:
        _run(spec_from_dict(changed), tmp_path / "o")
    assert info.value.argument == "out" and "--new" in str(info.value)
    assert (tmp_path / "o" / "results.csv").read_bytes() == table  # nothing mixed in
    # --new starts a separate run beside it; the first table is untouched
    s = _run(spec_from_dict(changed), tmp_path / "o", new=True)
    assert Path(s.table) == tmp_path / "o-2" / "results.csv" and s.n_executed == 8
    assert (tmp_path / "o" / "results.csv").read_bytes() == table
    # the same spec (name and description do not count) resumes
    again = _run(spec_from_dict(dict(ECHO, name="renamed", description="d")), tmp_path / "o")
    assert again.n_executed == 0 and again.n_skipped == 8
    record = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert record["spec"]["seed"] == 3 and len(record["spec_sha256"]) == 64


def test_a_damaged_spec_record_is_refused(tmp_path):
    spec = spec_from_dict(ECHO)
    _run(spec, tmp_path)
    rec = tmp_path / "sweep.json"
    data = json.loads(rec.read_text())
    data["spec"]["seed"] = 99  # edited by hand: the hash no longer matches
    rec.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match="damaged"):
        _run(spec, tmp_path)


@pytest.mark.parametrize(
    "name", ["../escape", "/abs/path", "a/b", "..", ".hidden", "a\\b", "a\nb", "C:x", "x" * 101]
)
def test_name_cannot_escape_the_output_root(name):
    with pytest.raises(ScenarioError) as info:
        spec_from_dict(dict(ECHO, name=name))
    assert info.value.argument == "name"
    assert "\n" not in str(info.value)


def test_cli_spec_name_stays_under_the_output_root(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "../../pwned"\ntarget = "capability"\nsamples = 1\n')
    assert main(["sweep", str(spec)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "name" in err
    assert not (tmp_path.parent / "pwned").exists() and not (tmp_path / "da3c_out").exists()


# ------------------------------------------------------------------ symbolic links
def _planted_link(tmp_path: Path, name: str, content: str = "precious\n") -> tuple[Path, Path]:
    """(output dir, victim file) with OUT/name a symbolic link to the victim."""
    victim = tmp_path / "victim.txt"
    victim.write_text(content)
    out = tmp_path / "out"
    out.mkdir()
    (out / name).symlink_to(victim)
    return out, victim


@pytest.mark.parametrize("victim_name", ["results.csv", "results.csv.lock", "sweep.json"])
@pytest.mark.parametrize("content", ["", "precious\n"])
def test_results_are_never_written_through_a_symlink(tmp_path, victim_name, content):
    out, victim = _planted_link(tmp_path, victim_name, content)
    with pytest.raises((OutputError, ScenarioError)):
        _run(spec_from_dict(ECHO), out)
    assert victim.read_text() == content


@pytest.mark.parametrize("victim_name", ["summary.json", "sweep.png"])
def test_replaced_outputs_replace_a_link_never_its_target(tmp_path, victim_name):
    out, victim = _planted_link(tmp_path, victim_name)
    run_sweep(spec_from_dict(ECHO), out, workers=1, progress=False, plot=True)
    assert victim.read_text() == "precious\n"
    assert not (out / victim_name).is_symlink() and (out / victim_name).stat().st_size > 0


def test_output_directory_that_is_a_link_or_a_file_is_refused(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(OutputError, match="symbolic link"):
        _run(spec_from_dict(ECHO), tmp_path / "link")
    assert not any(real.iterdir())
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        _run(spec_from_dict(ECHO), tmp_path / "file")


# ------------------------------------------------------------------ imports run code
def _marker_module(tmp_path: Path, monkeypatch) -> tuple[Path, Path]:
    """A module that writes a marker file when imported; (spec file, marker)."""
    marker = tmp_path / "imported.txt"
    mod = tmp_path / "mods" / "da3c_marker_mod.py"
    mod.parent.mkdir()
    mod.write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    monkeypatch.syspath_prepend(str(mod.parent))
    spec = tmp_path / "imp.toml"
    spec.write_text('target = "slow_echo"\nimports = ["da3c_marker_mod"]\nsamples = 2\n')
    return spec, marker


def test_imports_need_allow_imports_and_never_run_in_a_dry_run(tmp_path, monkeypatch, capsys):
    spec, marker = _marker_module(tmp_path, monkeypatch)
    with pytest.raises(ScenarioError, match="--allow-imports") as info:
        spec_module.load_spec(spec)
    assert info.value.argument == "imports"
    assert main(["sweep", str(spec), "--dry-run", "--allow-imports"]) == 2
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all("imports" in line for line in err)
    assert not marker.exists()
    spec_module.load_spec(spec, allow_imports=True)
    assert marker.read_text() == "ran"  # the same spec, allowed: it does import


# ------------------------------------------------------------------ streaming dry run
def test_dry_run_streams(monkeypatch, capsys):
    big = dict(ECHO, samples=5_000_000)  # 10 million runs
    calls = [0]
    real = spec_module.make_run

    def counting(spec, index):
        calls[0] += 1
        if calls[0] > 1000:
            raise AssertionError("the dry run builds every run")
        return real(spec, index)

    monkeypatch.setattr(spec_module, "make_run", counting)
    monkeypatch.setattr(sweep_pkg, "load_spec", lambda *a, **k: spec_from_dict(big))
    assert main(["sweep", "big", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "10000000 runs" in out and "9999980 more" in out and calls[0] == 20
    # --json streams the same runs expand() gives
    monkeypatch.setattr(spec_module, "make_run", real)
    monkeypatch.setattr(spec_module, "expand", None)  # must not be used
    monkeypatch.setattr(sweep_pkg, "load_spec", lambda *a, **k: spec_from_dict(ECHO))
    assert main(["sweep", "small", "--dry-run", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    runs = [real(spec_from_dict(ECHO), i) for i in range(8)]
    assert data["n_runs"] == 8
    assert [(r["index"], r["run_id"], r["seed"], r["params"]) for r in data["runs"]] == [
        (r.index, r.run_id, r.seed, r.params) for r in runs
    ]


# ------------------------------------------------------------------ killing the driver
def _children(pid: int) -> set[int]:
    kids = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(d))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_killing_the_driver_leaves_no_worker(tmp_path, sig):
    proc = start_slow_sweep(tmp_path, stderr=subprocess.PIPE)
    with ended(proc):
        deadline = time.monotonic() + 120
        workers: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            workers = {p for p in _children(proc.pid) if _alive(p)}
            # two pool workers (plus multiprocessing's resource tracker), all started
            if len(workers) >= 3 and all(_cmd_ok(p) for p in workers):
                break
            time.sleep(0.2)
        assert len(workers) >= 3, proc.stderr.read().decode() if proc.stderr else ""
        time.sleep(1.0)  # the workers are now inside their 60 s runs
        os.kill(proc.pid, sig)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:  # where does it hang? the da3c process dumps its stacks
            os.kill(proc.pid, signal.SIGUSR1)
            time.sleep(1.0)
            os.killpg(proc.pid, signal.SIGKILL)
            _, err = proc.communicate()
            pytest.fail(f"the driver outlived {sig.name} by 30 s; its stacks:\n{err.decode()}")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        assert not left, f"workers {left} outlived the driver killed by {sig.name}"
        if sig != signal.SIGKILL:
            err = proc.stderr.read().decode() if proc.stderr else ""
            assert "Traceback" not in err and err.count("\n") <= 1, err


def _cmd_ok(pid: int) -> bool:
    try:
        return b"python" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, tgkill")
def test_sigint_taken_by_another_thread_of_the_driver_still_stops_it(tmp_path):
    # the kernel hands a process-directed signal to any thread that does not block it; when a
    # helper thread takes SIGINT, only the main thread's next wake-up raises KeyboardInterrupt
    proc = start_slow_sweep(tmp_path, stderr=subprocess.PIPE)
    with ended(proc):
        deadline = time.monotonic() + 120
        helpers: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = {p for p in _children(proc.pid) if _alive(p)}
            helpers = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task") if int(t) != proc.pid]
            if len(workers) >= 3 and all(_cmd_ok(p) for p in workers) and helpers:
                break
            time.sleep(0.2)
        assert helpers, "the driver has no helper thread"
        time.sleep(1.0)
        tgkill(proc.pid, helpers[0], signal.SIGINT)
        rc = proc.wait(timeout=30)
        assert rc == 130, proc.stderr.read().decode() if proc.stderr else rc
