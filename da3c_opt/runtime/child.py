"""One node as its own OS process: ``python -m da3c_opt.runtime.child CONFIG_JSON``.

The supervisor (:mod:`da3c_opt.runtime.supervisor`) writes the configuration; the protocol on the
pipes is line based: the node prints ``ready`` once it hears every peer it waits for, reads
``go <T0>`` (T0: the run's start, ``time.time()`` seconds), runs its slots, writes its record to
``<out>/<name>-<incarnation>.npz`` and prints ``done``; an error is one line ``error: ...``.

The node dies with its parent: ``PR_SET_PDEATHSIG`` (SIGKILL) on Linux, and a thread that ends
the process when the parent changes or stdin closes.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: prctl option of the parent-death signal (linux/prctl.h)
PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class NodeConfig:
    """Everything one node needs (JSON on the command line).

    Attributes:
        name: ``plant`` or a robot name; index: the robot's index (-1 for the plant).
        scenario: scenario name or TOML path; duration: [s].
        transport: ``zenoh`` or ``local``; listen, connect: zenoh endpoints.
        peers: the sender ids the node waits for before ``ready``.
        out: directory of the record; incarnation: 0, then 1, 2 ... after restarts.
        rejoin: a restarted robot (its controller is re-initialised).
        optimise: arms only, the null-space manipulability optimisation on.
        net_delay, net_jitter [s], net_drop, seed: faults added to every send.
        start_timeout: [s] to hear the peers.
        experiment: ``team`` (the numeric team of the scenario) or ``e5`` (the PyBullet team,
            :mod:`da3c_opt.runtime.roles_e5`).
        engine: a robot's controller step, ``auto`` or ``python`` (``TeamSpec.engine``).
        rt_priority: the ``SCHED_FIFO`` priority (1-99) of the node process's threads during
            its loop, 0: default scheduling (:func:`~da3c_opt.runtime.node.realtime`).
    """

    name: str
    index: int
    scenario: str
    duration: float
    transport: str
    out: str
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    peers: list[int] = field(default_factory=list)
    incarnation: int = 0
    rejoin: bool = False
    optimise: bool = False
    net_delay: float = 0.0
    net_jitter: float = 0.0
    net_drop: float = 0.0
    seed: int = 0
    start_timeout: float = 30.0
    experiment: str = "team"
    engine: str = "auto"
    rt_priority: int = 0

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def die_with_parent() -> None:
    """SIGKILL this process when its parent dies (PDEATHSIG), and a watcher thread for the
    cases PDEATHSIG misses (parent changed before the call, non-Linux)."""
    parent = os.getppid()
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # pragma: no cover - the parent died before prctl
        os._exit(1)

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.2)

    threading.Thread(target=watch, daemon=True).start()


def make_transport(cfg: NodeConfig, hub: Any = None) -> Any:
    """The node's transport (with the fault injector when faults are set)."""
    from da3c_opt.runtime.transport import FaultyTransport, LocalTransport

    if cfg.transport == "zenoh":
        from da3c_opt.runtime.zenoh_transport import ZenohTransport

        inner: Any = ZenohTransport(cfg.listen, cfg.connect)
    else:
        inner = LocalTransport(hub)
    if cfg.net_delay or cfg.net_jitter or cfg.net_drop:
        seed = cfg.seed * 1000 + max(cfg.index, 0) * 10 + cfg.incarnation
        return FaultyTransport(inner, cfg.net_delay, cfg.net_jitter, cfg.net_drop, seed)
    return inner


def _announce_until_go(ep: Any, ready: Any, go: Any, announce: float = 0.02) -> float:
    """Call ``ready()`` and return ``go()``'s start time T0, heartbeating every ``announce`` s
    meanwhile: a peer still waiting to hear this node (its first heartbeats lost, or sent
    before it subscribed) must keep hearing it, or it would wait until its start timeout."""
    import threading

    done = threading.Event()

    def beat() -> None:
        while not done.wait(announce):
            ep.send("heartbeat", (-1.0, 0.0, 0.0))

    th = threading.Thread(target=beat, name="announce", daemon=True)
    th.start()
    try:
        ready()
        return float(go())
    finally:
        done.set()
        th.join()


def run_node(cfg: NodeConfig, transport: Any, ready: Any, go: Any, stop: Any = None) -> Path:
    """Build the node, wait for the peers, call ``ready()``, take T0 from ``go()``, run the
    slots and write the record; returns its path (the runner of ``cfg.experiment``,
    :data:`NODE_RUNNERS`)."""
    run = NODE_RUNNERS.get(cfg.experiment)
    if run is None:
        from da3c_opt.errors import InvalidInputError

        raise InvalidInputError("experiment", f"one of {tuple(NODE_RUNNERS)}", cfg.experiment)
    return run(cfg, transport, lambda ep: _announce_until_go(ep, ready, go), stop)


def _run_e5_node(cfg: NodeConfig, transport: Any, start: Any, stop: Any = None) -> Path:
    from da3c_opt.runtime.roles_e5 import run_e5_node

    return run_e5_node(cfg, transport, start, stop)


def _run_team_node(cfg: NodeConfig, transport: Any, start: Any, stop: Any = None) -> Path:
    """A node of a numeric team (E2, E3: :mod:`da3c_opt.runtime.roles`); ``start(endpoint)``
    is the ready/go handshake that gives T0."""
    from da3c_opt.errors import Da3cError
    from da3c_opt.runtime import codec
    from da3c_opt.runtime.node import (
        Endpoint,
        paced_loop,
        prepare_loop,
        quiet_gc,
        stats_record,
        wait_for_peers,
    )
    from da3c_opt.runtime.roles import ControllerRole, PlantRole
    from da3c_opt.team.logs import LOGGED
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario(cfg.scenario)
    role: Any
    if cfg.index < 0:
        role = PlantRole(sc, cfg.duration, cfg.optimise, cfg.engine)
        own = codec.PLANT_ID
    else:
        role = ControllerRole(sc, cfg.duration, cfg.index, cfg.rejoin, cfg.optimise, cfg.engine)
        own = cfg.index
    team = sc.name
    ep = Endpoint(transport, team, cfg.name, own)
    ep.inbox.sizes["arm_states"] = codec.payload_size("arm_states", sc.n_robots)
    if cfg.index < 0:
        ep.listen("*", "force")  # unsaturated robots' forces; saturated: on deficiency
    else:
        ep.listen("plant", "state")  # the state, or with arms the snapshot of every arm
    ep.listen("*", "deficiency")
    ep.listen("*", "heartbeat")
    # a restarted robot waits for the plant only: running robots publish to the other robots
    # only when saturated (and send no heartbeat), so it may not hear them for a long time
    peers = [codec.PLANT_ID] if cfg.rejoin else cfg.peers
    if not wait_for_peers(ep, peers, cfg.start_timeout):
        raise Da3cError(
            f"node {cfg.name}: peers not heard within {cfg.start_timeout:g} s "
            f"(endpoint unreachable?)"
        )
    T0 = start(ep)
    ep.inbox.clear_latency()  # what the run measures starts with the run
    dt, N = role.setup.dt, role.setup.N
    t0 = time.monotonic() + (T0 - time.time())
    k0 = max(0, int(np.ceil((time.monotonic() - t0) / dt)))
    prepare_loop(cfg.rt_priority)
    cpu0, loop0, wall0 = time.process_time(), time.thread_time(), time.monotonic()
    with quiet_gc(ep.stats):
        paced_loop(ep, t0, dt, k0, N, lambda k: role.step(ep, k), stop)
    rec = stats_record(ep, dt)
    # the process's CPU (the transport's threads included) and the loop thread's alone [s]
    rec.update(pid=os.getpid(), k0=k0, cpu_s=time.process_time() - cpu0)
    rec["cpu_loop_s"] = time.thread_time() - loop0
    rec["wall_s"] = time.monotonic() - wall0
    rec["engine"] = getattr(role, "engine", "plant")
    rec["events"] = getattr(role, "events", []) if cfg.index >= 0 else []
    arrays: dict[str, Any] = {"record": np.array(json.dumps(rec))}
    if cfg.index < 0:
        arrays["events"] = np.array(json.dumps(role.events))
        arrays.update(zip(LOGGED, role.logs.arrays(), strict=True))
        if role.q is not None:
            arrays.update(q=role.q, tau=role.tau)
    path = Path(cfg.out) / f"{cfg.name}-{cfg.incarnation}.npz"
    np.savez(path, **arrays)
    return path


#: the node of each ``NodeConfig.experiment``: runner(cfg, transport, start, stop) -> record
NODE_RUNNERS = {"team": _run_team_node, "e5": _run_e5_node}


def main(argv: list[str]) -> int:
    """The process entry (module docstring)."""
    die_with_parent()
    transport = None
    try:
        cfg = NodeConfig(**json.loads(argv[0]))
        transport = make_transport(cfg)

        def ready() -> None:
            print("ready", flush=True)

        def go() -> float:
            line = sys.stdin.readline()
            if not line.startswith("go "):
                os._exit(1)  # the supervisor is gone
            return float(line.split()[1])

        run_node(cfg, transport, ready, go)
        print("done", flush=True)
        return 0
    except Exception as exc:  # one line for the supervisor, never a traceback
        msg = " ".join(str(exc).split())
        print(f"error: {type(exc).__name__}: {msg}", flush=True)
        return 1
    finally:
        if transport is not None:
            with contextlib.suppress(Exception):
                transport.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
