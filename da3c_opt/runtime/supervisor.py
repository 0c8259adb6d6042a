"""The supervisor of ``da3c team``: starts the plant node and one node per robot, each an OS
process (``zenoh``) or a thread of this process (``local``), kills and restarts robots on
schedule, and gathers the nodes' records into one :class:`~da3c_opt.team.logs.TeamRun` and the
measured timing (:func:`summarise`).

Nothing outlives it: every child is killed in a ``finally`` (also on an error, SIGINT or SIGTERM),
and a child dies by itself when the supervisor is killed
(:func:`da3c_opt.runtime.child.die_with_parent`).
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.runtime.child import NodeConfig
from da3c_opt.runtime.codec import PLANT_ID
from da3c_opt.team.logs import LOGGED, TeamRun

TRANSPORTS = ("zenoh", "local")
#: [s] a stopped run waits at most this long for its node threads (``--transport local``)
STOP_GRACE_S = 10.0
#: the robot nodes' controller steps (``TeamSpec.engine``)
NODE_ENGINES = ("auto", "python")


@dataclass(frozen=True)
class TeamSpec:
    """One distributed run.

    Attributes:
        scenario: name or TOML path; duration: [s]; transport: ``zenoh`` or ``local``.
        host: the address every node listens on (zenoh); port: first port (0: free ports).
        kills, restarts: {robot: t [s]} of the run.
        net_delay, net_jitter [s], net_drop: faults added to every send.
        start_timeout: [s] for every node to hear its peers.
        optimise: arms only, the null-space manipulability optimisation on.
        engine: the robot nodes' controller step, ``auto`` (compiled where
            :func:`~da3c_opt.runtime.compiled_robot.reason` allows, else the Python step) or
            ``python`` (:class:`~da3c_opt.runtime.roles.ControllerRole`).
        rt_priority: every thread of every node process under ``SCHED_FIFO`` at this
            priority during the node's loop (1-99; zenoh transport;
            :func:`~da3c_opt.runtime.node.realtime`), 0: default scheduling.
    """

    scenario: str
    duration: float
    transport: str = "zenoh"
    host: str = "127.0.0.1"
    port: int = 0
    kills: dict[str, float] = field(default_factory=dict)
    restarts: dict[str, float] = field(default_factory=dict)
    net_delay: float = 0.0
    net_jitter: float = 0.0
    net_drop: float = 0.0
    start_timeout: float = 60.0
    optimise: bool = False
    engine: str = "auto"
    rt_priority: int = 0


def check_rt_priority(priority: Any, transport: str) -> int:
    """A ``SCHED_FIFO`` priority this user may set (0: none), checked in a throwaway thread
    (the policy is per thread) before any node starts; InvalidInputError naming
    ``--rt-priority`` otherwise."""
    top = os.sched_get_priority_max(os.SCHED_FIFO) if hasattr(os, "SCHED_FIFO") else 0
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= top:
        raise InvalidInputError("--rt-priority", f"an integer in [0, {top}]", priority)
    if priority == 0:
        return 0
    if transport != "zenoh":
        raise InvalidInputError("--rt-priority", "--transport zenoh (node processes)", transport)
    from da3c_opt.runtime.node import realtime

    errors: list[InvalidInputError] = []

    def probe() -> None:
        try:
            realtime(priority, whole_process=False)
        except InvalidInputError as exc:
            errors.append(exc)

    th = threading.Thread(target=probe, name="rt-probe")
    th.start()
    th.join()
    if errors:
        raise errors[0]
    return priority


def check_spec(spec: TeamSpec, names: tuple[str, ...]) -> None:
    """Refuse what cannot run (InvalidInputError naming the option)."""
    if spec.transport not in TRANSPORTS:
        raise InvalidInputError("--transport", f"one of {TRANSPORTS}", spec.transport)
    if spec.engine not in NODE_ENGINES:
        raise InvalidInputError("--engine", f"one of {NODE_ENGINES}", spec.engine)
    if len(set(names)) != len(names):
        raise InvalidInputError("team.names", "distinct robot names", list(names))
    if not (np.isfinite(spec.duration) and spec.duration > 0):
        raise InvalidInputError("--duration", "a positive duration [s]", spec.duration)
    for opt, times in (("--kill", spec.kills), ("--restart", spec.restarts)):
        for name, t in times.items():
            if name not in names:
                raise InvalidInputError(opt, f"a robot of {list(names)}", name)
            if not 0.0 < t < spec.duration:
                raise InvalidInputError(opt, f"a time in (0, {spec.duration:g}) s", t)
    for name, t in spec.restarts.items():
        if name not in spec.kills or t <= spec.kills[name]:
            raise InvalidInputError("--restart", f"a time after --kill {name}@T", t)
    if (spec.kills or spec.restarts) and spec.transport != "zenoh":
        raise InvalidInputError("--kill", "--transport zenoh (processes to kill)", spec.transport)
    if not 0 <= spec.port <= 65535 - len(names):
        raise InvalidInputError("--port", "a port in [0, 65535]", spec.port)
    check_rt_priority(spec.rt_priority, spec.transport)


def free_ports(host: str, n: int) -> list[int]:
    """n ports free on ``host`` now (bound then released)."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind((host, 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    except OSError as exc:
        raise InvalidInputError("--host", f"an address of this machine ({exc})", host) from None
    finally:
        for s in socks:
            s.close()
    return ports


def node_configs(spec: TeamSpec, names: tuple[str, ...], out: str) -> list[NodeConfig]:
    """Plant first, then the robots; each listens on its own port and connects to every other
    node's (a full mesh: no node routes for another)."""
    nodes = ["plant", *names]
    ids = [PLANT_ID, *range(len(names))]
    if spec.transport == "zenoh":
        ports = free_ports(spec.host, len(nodes)) if spec.port == 0 else None
        ports = ports or [spec.port + i for i in range(len(nodes))]
        eps = [f"tcp/{spec.host}:{p}" for p in ports]
    else:
        eps = ["" for _ in nodes]
    cfgs = []
    for i, name in enumerate(nodes):
        zen = spec.transport == "zenoh"
        cfgs.append(
            NodeConfig(
                name=name,
                index=i - 1,
                scenario=spec.scenario,
                duration=spec.duration,
                transport=spec.transport,
                out=out,
                listen=[eps[i]] if zen else [],
                connect=[e for e in eps[:i]] if zen else [],
                peers=[p for p in ids if p != ids[i]],
                net_delay=spec.net_delay,
                net_jitter=spec.net_jitter,
                net_drop=spec.net_drop,
                start_timeout=spec.start_timeout,
                optimise=spec.optimise,
                engine=spec.engine,
                rt_priority=spec.rt_priority,
            )
        )
    return cfgs


class _Child:
    """A node process and the lines it prints (read by a thread)."""

    def __init__(self, cfg: NodeConfig) -> None:
        self.cfg = cfg
        self.lines: queue.Queue[str] = queue.Queue()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "da3c_opt.runtime.child", cfg.to_json()],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            start_new_session=False,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.strip())
        self.lines.put("eof")

    def expect(self, word: str, deadline: float) -> None:
        """Wait for the line ``word``; raise Da3cError on an error line, exit or timeout."""
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise Da3cError(f"node {self.cfg.name}: no '{word}' in time") from None
            if line == word:
                return
            if line.startswith("error:") or line == "eof":
                why = line if line != "eof" else f"exited with {self.proc.wait()}"
                raise Da3cError(f"node {self.cfg.name}: {why}")

    def go(self, T0: float) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"go {T0!r}\n")
        self.proc.stdin.flush()

    def kill(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(OSError):
                self.proc.send_signal(signal.SIGKILL)
        with contextlib.suppress(Exception):
            self.proc.wait(timeout=5)
        for f in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(Exception):
                if f is not None:
                    f.close()


def _restart(
    spec: TeamSpec,
    cfgs: list[NodeConfig],
    name: str,
    old: _Child,
    T0: float,
    t: float,
    every: list[_Child],
    by_name: dict[str, _Child],
    events: list[dict[str, Any]],
) -> None:
    """Start robot ``name`` again (a cold start: a new process, controller re-initialised) and
    let it in as soon as it hears its peers; it joins at the slot of that moment (event
    ``rejoined``), or not at all if the run ends first (event ``rejoin_failed``)."""
    import dataclasses

    i = next(i for i, c in enumerate(cfgs) if c.name == name)
    left = T0 + spec.duration - time.time()
    cfg = dataclasses.replace(
        cfgs[i],
        incarnation=old.cfg.incarnation + 1,
        rejoin=True,
        connect=[c.listen[0] for c in cfgs if c.name != name],
        start_timeout=max(0.1, left),
    )
    new = _Child(cfg)
    every.append(new)
    events.append({"t": t, "kind": "restarted", "node": name, "pid": new.proc.pid})
    try:
        new.expect("ready", time.monotonic() + max(0.1, left) + 5.0)
    except Da3cError as exc:
        events.append(
            {"t": time.time() - T0, "kind": "rejoin_failed", "node": name, "why": str(exc)}
        )
        new.kill()
        return
    new.go(T0)
    by_name[name] = new
    events.append({"t": time.time() - T0, "kind": "rejoined", "node": name, "pid": new.proc.pid})


def run_processes(spec: TeamSpec, cfgs: list[NodeConfig], events: list[dict[str, Any]]) -> None:
    """Start, supervise (kills, restarts) and wait for the node processes."""
    children = [_Child(c) for c in cfgs]
    by_name = {c.cfg.name: c for c in children}
    every = list(children)
    try:
        ready_by = time.monotonic() + spec.start_timeout + 30.0
        for c in children:
            c.expect("ready", ready_by)
        T0 = time.time() + 0.5
        for c in children:
            c.go(T0)
        plan = sorted(
            [(t, "kill", n) for n, t in spec.kills.items()]
            + [(t, "restart", n) for n, t in spec.restarts.items()]
        )
        for t, what, name in plan:
            time.sleep(max(0.0, T0 + t - time.time()))
            old = by_name.get(name) or next(c for c in every[::-1] if c.cfg.name == name)
            if what == "kill":
                old.kill()
                by_name.pop(name)
                events.append({"t": t, "kind": "killed", "node": name, "pid": old.proc.pid})
                continue
            _restart(spec, cfgs, name, old, T0, t, every, by_name, events)
        end_by = time.monotonic() + max(0.0, T0 - time.time()) + spec.duration + 60.0
        for c in by_name.values():
            c.expect("done", end_by)
    finally:
        for c in every:
            c.kill()


def run_threads(spec: TeamSpec, cfgs: list[NodeConfig]) -> None:
    """The ``local`` transport: every node a thread of this process on one in-process hub."""
    from da3c_opt.runtime.child import make_transport, run_node
    from da3c_opt.runtime.transport import LocalHub

    hub = LocalHub()
    transports = [make_transport(c, hub) for c in cfgs]
    start: list[float] = []
    # T0 is taken when every node is built and has met its peers (building may take long)
    barrier = threading.Barrier(len(cfgs) + 1, action=lambda: start.append(time.time() + 0.5))
    errors: list[BaseException] = []
    stop = threading.Event()

    def body(c: NodeConfig, tr: Any) -> None:
        def go() -> float:
            barrier.wait()
            return start[0]

        try:
            run_node(c, tr, lambda: None, go, stop)
        except BaseException as exc:  # reported by the supervisor
            errors.append(exc)
            stop.set()
            barrier.abort()

    threads = [
        threading.Thread(target=body, args=(c, tr), daemon=True)
        for c, tr in zip(cfgs, transports, strict=True)
    ]
    try:
        for th in threads:
            th.start()
        with contextlib.suppress(threading.BrokenBarrierError):
            barrier.wait(timeout=spec.start_timeout + 30.0)
        for th in threads:
            while th.is_alive():  # with a timeout: a SIGINT taken by another thread is seen
                th.join(0.25)
    finally:
        stop.set()
        barrier.abort()
        # the nodes end their loops at the stop and write their records into the run's
        # directory: wait for them (bounded), or an interrupted run would remove the directory
        # while they write into it
        end = time.monotonic() + STOP_GRACE_S
        for th in threads:
            th.join(max(0.0, end - time.monotonic()))
        for tr in transports:
            with contextlib.suppress(Exception):
                tr.close()
    if errors:
        raise errors[0] if isinstance(errors[0], Da3cError) else Da3cError(str(errors[0]))


def gather(out: str) -> tuple[dict[str, list[dict[str, Any]]], dict[str, Any]]:
    """The records the nodes wrote to ``out``: {name: [record of each incarnation]} and the
    plant's arrays (every array of its file but the record)."""
    records: dict[str, list[dict[str, Any]]] = {}
    plant: dict[str, Any] = {}
    for path in sorted(Path(out).glob("*.npz")):
        name, inc = path.stem.rsplit("-", 1)
        with np.load(path) as z:
            rec = json.loads(str(z["record"]))
            rec["incarnation"] = int(inc)
            records.setdefault(name, []).append(rec)
            if name == "plant":
                plant = {f: z[f] for f in z.files if f != "record"}
    if "plant" not in records:
        raise Da3cError("node plant: no record")
    return records, plant


def run_team(spec: TeamSpec) -> tuple[TeamRun, dict[str, Any]]:
    """Run ``spec``; the plant's :class:`TeamRun` and the nodes' records (``records``: {name:
    [record of each incarnation]}, ``events``)."""
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario(spec.scenario)
    names = tuple(sc.team.names)
    check_spec(spec, names)
    from da3c_opt.runtime.roles import runtime_setup

    setup = runtime_setup(sc, spec.duration, spec.optimise)
    events: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="da3c_team_") as out:
        cfgs = node_configs(spec, names, out)
        if spec.transport == "zenoh":
            run_processes(spec, cfgs, events)
        else:
            run_threads(spec, cfgs)
        records, plant = gather(out)
    arrays = {f: plant[f] for f in LOGGED}
    arm_logs = {f: plant[f] for f in ("q", "tau") if f in plant}
    events.extend(json.loads(str(plant["events"])))
    events.extend(e for recs in records.values() for r in recs for e in r.pop("events", []))
    msgs = sum(
        r.get("by_topic", {}).get("deficiency", [0, 0])[0]
        for n in names
        for r in records.get(n, [])
    )
    nbytes = sum(
        r.get("by_topic", {}).get("deficiency", [0, 0])[1]
        for n in names
        for r in records.get(n, [])
    )
    from da3c_opt.team.logs import TeamLogs

    logs = TeamLogs(**arrays)
    steps = records["plant"][0]["steps"]
    n = None if steps >= setup.N else steps
    tau_max = None if setup.arms is None else np.array(setup.arms.tau_max)
    run = logs.to_run(sc, "runtime", setup.ref, msgs, nbytes, n=n, tau_max=tau_max, **arm_logs)
    events.sort(key=lambda e: e["t"])
    return run, {"records": records, "events": events}


__all__ = [
    "NODE_ENGINES",
    "TRANSPORTS",
    "TeamSpec",
    "check_rt_priority",
    "check_spec",
    "free_ports",
    "gather",
    "node_configs",
    "run_processes",
    "run_team",
    "run_threads",
]
