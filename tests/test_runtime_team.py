"""The team as separate nodes (da3c_opt.runtime): logs, kill and rejoin, orphans, bad input."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime.supervisor import TeamSpec, run_team
from da3c_opt.team.plant import PlanarObjectPlant
from da3c_opt.team.scenario import load_scenario

E2 = Path(__file__).resolve().parents[1] / "da3c_opt" / "scenarios" / "e2.toml"


def _on_from_start(active: np.ndarray, t: np.ndarray, before: float) -> bool:
    """Every robot in ``active`` (N, k) is on from its first force (the plant counts a robot on
    once its first force arrived: a few steps after the start, more on a loaded machine) to
    the end, and that first force came before ``before`` [s]."""
    on = active.all(axis=1)
    k0 = int(np.argmax(on))
    return bool(on[k0:].all() and t[k0] < before)


def _replay_plant(run):
    """The true object integrated again under the logged forces: it must pass through every
    logged state (the plant node applies exactly what it logs)."""
    sc = load_scenario("e2")
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=sc.object.xdot0)
    for k in range(len(run.t)):
        np.testing.assert_allclose(plant.pose, run.pose[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(plant.xdot, run.xdot[k], rtol=0, atol=1e-12)
        plant.step(run.F_applied[k], run.dt)


def test_local_run_logs_like_sim():
    run, info = run_team(TeamSpec("e2", 2.0, transport="local"))
    N = int(round(2.0 / 0.002)) + 1
    assert run.t.shape == (N,) and run.F_applied.shape == (N, 3, 2)
    _replay_plant(run)
    for name in ("plant", "A", "B", "C"):
        (rec,) = info["records"][name]
        assert rec["steps"] == N and rec["rejected"] == {}
    # every robot's force reached the plant; |F| within each robot's limit
    assert _on_from_start(run.active, run.t, 1.0)
    assert (np.abs(run.F_applied) <= run.F_max + 1e-12).all()
    # the deficiency messages counted are the robots' sends
    sent = sum(info["records"][n][0]["by_topic"].get("deficiency", [0])[0] for n in "ABC")
    assert run.messages == sent > 0


@pytest.mark.slow
def test_zenoh_kill_and_rejoin():
    pytest.importorskip("zenoh")
    # 10 s after the restart: a cold start (imports, setup, zenoh session) took 1.7 s at load
    # 15 and 6.5-14 s at load 16; a restart not ready before the end of the run cannot rejoin
    run, info = run_team(
        TeamSpec("e2", 12.0, transport="zenoh", kills={"C": 1.0}, restarts={"C": 2.0})
    )
    _replay_plant(run)
    kinds = [(e["kind"], e["node"]) for e in info["events"]]
    for ev in ("killed", "peer_lost", "restarted", "rejoined", "peer_rejoined"):
        assert (ev, "C") in kinds, kinds
    # C's return is its last peer_rejoined, its loss the last peer_lost before (on a loaded
    # machine the plant may also lose and regain a robot for a moment when it stalls itself)
    ev = info["events"]
    t_back = max(e["t"] for e in ev if e["kind"] == "peer_rejoined" and e["node"] == "C")
    t_lost = max(
        e["t"] for e in ev if e["kind"] == "peer_lost" and e["node"] == "C" and e["t"] < t_back
    )
    off = (run.t > t_lost + 0.01) & (run.t < t_back - 0.01)
    back = run.t > t_back + 0.1
    # C is off between lost and rejoined: no force of C; A and B carry on meanwhile
    assert off.any() and not run.active[off, 2].any()
    assert (run.F_applied[off, 2] == 0.0).all()
    assert (run.active[off, :2].mean(axis=0) > 0.9).all()
    # after the rejoin C contributes again
    assert run.active[back, 2].all() and np.abs(run.F_applied[back, 2]).max() > 0.0
    pids = {r["pid"] for r in info["records"]["C"]}
    killed = next(e["pid"] for e in info["events"] if e["kind"] == "killed")
    assert killed not in pids and len(pids) == 1  # the record is the new process's
    lat = [x for r in info["records"]["plant"] for x in r["latency"]["force"]]
    assert len(lat) > 0 and min(lat) > -0.01  # one clock on one machine


def test_zenoh_e3_short_run_on_loopback():
    """E3's arms over zenoh (one process per node, 127.0.0.1, multicast scouting off): the
    plant applies what it logs, every logged torque is within the arm's limits and every force
    within the limit its robot computed, each robot's force reached the plant, and no message
    was rejected. Correctness only: on a loaded machine the nodes run late (no timing here)."""
    pytest.importorskip("zenoh")
    run, info = run_team(TeamSpec("e3", 1.0, transport="zenoh"))
    sc = load_scenario("e3")
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=run.xdot[0])
    for k in range(len(run.t)):
        np.testing.assert_allclose(plant.pose, run.pose[k], rtol=0, atol=1e-12)
        plant.step(run.F_applied[k], run.dt)
    assert run.q is not None and run.tau is not None and run.tau_max is not None
    assert (np.abs(run.tau) <= run.tau_max[None] + 1e-9).all()
    assert (np.abs(run.F_applied) <= run.F_max + 1e-12).all()
    assert run.active.any(axis=0).all()  # each robot was on (its force reached the plant)
    assert _grip_drift(sc, run) < 1e-2  # [m]: each gripper on its grasp point (local: 0.5 mm)
    # a robot starved of CPU may fault (its arm's bias beyond τmax): it stops, the plant
    # takes it off; every other node runs every slot
    faulted = {e["node"] for e in info["events"] if e["kind"] == "fault"}
    for name in ("plant", "A", "B", "C"):
        (rec,) = info["records"][name]
        assert rec["rejected"] == {}
        assert rec["steps"] == len(run.t) or name in faulted
    for e in info["events"]:
        if e["kind"] == "fault":
            j = "ABC".index(e["node"])
            assert not run.active[run.t > e["t"] + 0.2, j].any()  # off 0.1 s after its last
    # the robots read the plant's one snapshot of every arm, the plant the robots' forces
    assert set(info["records"]["plant"][0]["latency"]) <= {"force_arm", "heartbeat"}
    for name in "ABC":
        assert "arm_states" in info["records"][name][0]["latency"]


def _marker_procs(marker: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if marker.encode() in cmd and b"da3c_opt.runtime.child" in cmd:
            out.append(int(d.name))
    return out


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.1)
    return pred()


def _free_port_block(n: int) -> int:
    """A port p with p .. p+n-1 free now."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            p = int(s.getsockname()[1])
        if p + n > 65535:
            continue
        try:
            socks = []
            for i in range(n):
                t = socket.socket()
                socks.append(t)
                t.bind(("127.0.0.1", p + i))
            return p
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free port block")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_no_child_survives_a_killed_supervisor(tmp_path):
    pytest.importorskip("zenoh")
    from da3c_opt.runtime.zenoh_transport import ZenohTransport

    sc = tmp_path / "orphan_probe_e2.toml"
    shutil.copy(E2, sc)
    port = _free_port_block(5)
    sup = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "da3c_opt",
            "team",
            "e2",
            "--scenario",
            str(sc),
            "--duration",
            "60",
            "--no-reference",
            "--port",
            str(port),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # a listener of our own that connects to the plant: the nodes run once states arrive
    probe = ZenohTransport(listen=[f"tcp/127.0.0.1:{port + 4}"], connect=[f"tcp/127.0.0.1:{port}"])
    states: list[bytes] = []
    probe.subscribe("da3c/e2/plant/state", lambda k, d: states.append(d))
    try:
        assert _wait(lambda: len(states) > 100, 120.0)
        assert len(_marker_procs(str(sc))) == 4
        sup.send_signal(signal.SIGKILL)
        sup.wait()
        assert _wait(lambda: not _marker_procs(str(sc)), 15.0), _marker_procs(str(sc))
    finally:
        probe.close()
        if sup.poll() is None:
            sup.kill()
        for pid in _marker_procs(str(sc)):
            os.kill(pid, signal.SIGKILL)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "da3c_opt", "team", "e2", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize(
    "args, words",
    [
        (["--transport", "carrier-pigeon"], "--transport"),
        (["--kill", "C4"], "--kill"),
        (["--host", "192.0.2.1"], "--host"),
        (["--start-timeout", "0.001"], "peers not heard"),
        (["--rt-priority", "-1"], "--rt-priority"),
        (["--rt-priority", "100"], "--rt-priority"),
        (["--rt-priority", "5", "--transport", "local"], "--rt-priority"),
    ],
)
def test_bad_input_one_line_nothing_left(tmp_path, args, words):
    sc = tmp_path / "bad_probe_e2.toml"
    shutil.copy(E2, sc)
    r = _cli("--scenario", str(sc), "--duration", "2", "--no-reference", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], r.stderr
    assert _wait(lambda: not _marker_procs(str(sc)), 10.0)


@pytest.mark.parametrize(
    "kw, option",
    [
        ({"kills": {"Z": 1.0}}, "--kill"),
        ({"kills": {"C": 5.0}}, "--kill"),
        ({"restarts": {"C": 0.5}}, "--restart"),
        ({"kills": {"C": 0.5}, "restarts": {"C": 0.2}}, "--restart"),
        ({"kills": {"C": 0.5}, "transport": "local"}, "--kill"),
        ({"port": 70000}, "--port"),
    ],
)
def test_bad_fault_plans(kw, option):
    with pytest.raises(InvalidInputError, match=option):
        run_team(TeamSpec("e2", 1.0, **kw))


def test_parse_at():
    from da3c_opt.cli.team_cmd import parse_at

    assert parse_at(["C@4", "A@0.5"], "--kill") == {"C": 4.0, "A": 0.5}
    for bad in (["C"], ["C@"], ["C@-1"], ["C@1", "C@2"]):
        with pytest.raises(InvalidInputError, match="--kill"):
            parse_at(bad, "--kill")


def test_duplicate_robot_names(tmp_path):
    text = E2.read_text().replace('names = ["A", "B", "C"]', 'names = ["A", "B", "A"]')
    sc = tmp_path / "dup.toml"
    sc.write_text(text)
    with pytest.raises(Exception) as exc:  # the scenario loader or the supervisor
        run_team(TeamSpec(str(sc), 1.0, transport="local"))
    assert "names" in str(exc.value)
    with pytest.raises(InvalidInputError, match="--duration"):
        run_team(TeamSpec("e2", -1.0, transport="local"))


@pytest.mark.parametrize(
    "args, steps",
    [(["e2", "--duration", "0.5"], "251"), (["e3", "--duration", "0.3", "--optimise"], "151")],
)
def test_cli_table_local(capsys, args, steps):
    from da3c_opt.cli import main

    assert main(["team", *args, "--transport", "local"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:] if line.strip()}
    for name in ("plant", "A", "B", "C"):
        assert rows[name][2] == steps  # 500 Hz, both ends
    assert "in-process" in out


def test_net_drop_reaches_the_nodes():
    run, info = run_team(TeamSpec("e2", 1.0, transport="local", net_drop=0.5))
    sent = sum(info["records"][n][0]["by_topic"]["force"][0] for n in "ABC")
    got = len(info["records"]["plant"][0]["latency"]["force"])
    # each force message reaches the plant with probability 0.5: within 5 standard deviations
    assert abs(got - 0.5 * sent) < 5 * np.sqrt(sent * 0.25)
    _replay_plant(run)


def _grip_drift(sc, run) -> float:
    """[m] the largest distance of a gripper (the logged q) from its grasp point on the
    logged object."""
    from da3c_opt.team.arms import PlanarArmTeam

    arms = PlanarArmTeam(sc.arms, sc.team.grasp_points, run.pose[0], optimise=False)
    drift = 0.0
    for k in range(len(run.t)):
        x, y, th = run.pose[k]
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        for j in range(len(sc.team.names)):
            grasp = np.array([x, y]) + rot @ sc.team.grasp_points[j]
            drift = max(drift, float(np.linalg.norm(arms.ee_world(j, run.q[k, j]) - grasp)))
    return drift


def test_local_e3_arms_follow_the_object():
    """E3 on the local transport: the plant applies what it logs, every arm's gripper stays on
    its grasp point of the integrated object, and every logged torque is within the arm's
    limits (the robots' forces stay inside the capability they computed)."""
    run, info = run_team(TeamSpec("e3", 0.5, transport="local"))
    sc = load_scenario("e3")
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=run.xdot[0])
    for k in range(len(run.t)):  # the plant's replay (E3 starts on the circle, at rest pose)
        np.testing.assert_allclose(plant.pose, run.pose[k], rtol=0, atol=1e-12)
        plant.step(run.F_applied[k], run.dt)
    assert _on_from_start(run.active, run.t, 0.4)
    # [m] (0.5 mm measured: the joints follow a command one slot old)
    assert _grip_drift(sc, run) < 2e-3
    assert (np.abs(run.tau) <= run.tau_max[None] + 1e-9).all()
    assert (np.abs(run.F_applied) <= run.F_max + 1e-12).all()
    for name in ("plant", "A", "B", "C"):
        assert info["records"][name][0]["rejected"] == {}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, tgkill")
def test_local_team_stops_on_a_sigint_taken_by_a_node_thread():
    # the local transport runs the nodes as threads of the supervisor; a SIGINT the kernel
    # hands to one of them must still stop the run (the main thread looks at its signals)
    from conftest import SIGINT_DEFAULT, ended, tgkill

    proc = subprocess.Popen(
        [*SIGINT_DEFAULT, sys.executable, "-m", "da3c_opt", "team", "e2", "--transport", "local"]
        + ["--duration", "120", "--no-reference"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    with ended(proc):
        deadline = time.monotonic() + 120
        threads: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None and len(threads) < 4:
            with contextlib.suppress(OSError):  # the main thread's others (nodes among them)
                threads = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")]
                threads = [t for t in threads if t != proc.pid]
            time.sleep(0.2)
        assert len(threads) >= 4, proc.stderr.read().decode() if proc.stderr else ""
        time.sleep(4.0)  # the node loops run
        tgkill(proc.pid, threads[0], signal.SIGINT)
        rc = proc.wait(timeout=30)
        err = proc.stderr.read().decode() if proc.stderr else ""
        assert rc == 130 and err.strip().endswith("da3c: interrupted"), err


def test_rt_priority_not_permitted_is_one_error_before_any_node(monkeypatch):
    from da3c_opt.runtime import supervisor

    def refuse(*args):  # what an unprivileged user gets
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(supervisor, "_Child", None)  # no node may start
    with pytest.raises(InvalidInputError, match="not permitted") as exc:
        run_team(TeamSpec("e2", 1.0, transport="zenoh", rt_priority=3))
    assert exc.value.argument == "--rt-priority"


def _may_use_fifo() -> bool:
    import threading

    ok: list[bool] = []

    def probe() -> None:  # in a thread of its own: the policy is per thread
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            ok.append(True)
        except (AttributeError, OSError):
            ok.append(False)

    th = threading.Thread(target=probe)
    th.start()
    th.join()
    return ok[0]


def test_rt_priority_puts_every_node_under_sched_fifo():
    pytest.importorskip("zenoh")
    if not _may_use_fifo():
        pytest.skip("SCHED_FIFO not permitted to this user")
    _, info = run_team(TeamSpec("e2", 0.5, transport="zenoh", rt_priority=1))
    for name in ("plant", "A", "B", "C"):
        assert [r["scheduler"] for r in info["records"][name]] == ["fifo 1"], name
    _, info = run_team(TeamSpec("e2", 0.5, transport="zenoh"))
    assert {r["scheduler"] for rs in info["records"].values() for r in rs} == {"other"}


def test_an_interrupted_local_run_waits_for_its_node_threads(monkeypatch):
    """Ctrl-C during a ``--transport local`` run: the nodes stop, write their records and end
    before the run's directory is removed (else the removal races their writes: "Directory not
    empty"). The records are made slow to write so that a supervisor that does not wait shows."""
    import _thread
    import threading

    real = np.savez

    def slow_savez(*args, **kwargs):
        time.sleep(1.0)
        real(*args, **kwargs)

    monkeypatch.setattr(np, "savez", slow_savez)
    timer = threading.Timer(5.0, _thread.interrupt_main)  # KeyboardInterrupt in this thread
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_team(TeamSpec("e2", 60.0, transport="local"))
    finally:
        timer.cancel()
    nodes = [t for t in threading.enumerate() if t.name.endswith("(body)") and t.is_alive()]
    assert not nodes, f"{len(nodes)} node threads outlived the interrupted run"
