"""The runtime's nodes: one plant node and one controller node per robot, each paced by its own
wall clock and talking only through a transport (:mod:`da3c_opt.runtime.transport`).

Timing model. A node runs slot k of the run at t0 + k dt on its own monotonic clock (``dt`` of
the scenario, 500 Hz for E2) and sleeps until the next slot; a step that ends after its slot's
deadline t0 + (k+1) dt is a *deadline miss* and the next steps run back to back until the node is
on time again (no step is skipped, so the plant's logs and the controllers' reference models see
every dt). A node never waits for a peer: it uses the latest message it has of each kind.

- the plant publishes the state (pose, ẋ_o) of slot k, then integrates [t_k, t_k+1] under the
  latest force of every robot it considers on (RK4, zero-order hold) and logs the step;
- a controller at slot k reads the latest state, computes its output
  (:meth:`AdaptiveController.compute`), publishes its one message of the step (its force; when
  saturated, the force merged with its deficiency message, :data:`~da3c_opt.runtime.codec.MERGED`),
  and advances with the deficiency messages received since its last step.

Liveness. A node that published nothing for :data:`HEARTBEAT_STEPS` steps publishes a
heartbeat (in a run the plant's state and every controller's message go out at each step, so
the heartbeat is folded into them and is only sent while waiting for the peers); a peer with no
message of any kind for :data:`PEER_TIMEOUT` seconds is *off*: the plant applies no force of it
(and logs it inactive) and the controllers drop its messages until it is heard again.

Per-step cost. The transport's callback only queues the bytes with their arrival time; the
node's own thread decodes them at the start of its step (:meth:`Inbox.poll`), so no lock is
taken and the callback holds the interpreter for a few hundred nanoseconds. Messages are
packed with a precompiled layout (:class:`~da3c_opt.runtime.codec.Encoder`).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt.runtime import codec
from da3c_opt.runtime.transport import Transport, key

#: a node silent for this many steps publishes a heartbeat (20 ms at 500 Hz)
HEARTBEAT_STEPS = 10
#: a peer silent for this long is off [s] (5 heartbeat periods at 500 Hz)
PEER_TIMEOUT = 0.1
#: prctl option of the timer slack (linux/prctl.h)
PR_SET_TIMERSLACK = 29


@dataclass
class NodeStats:
    """What a node measures: steps, deadline misses, start-to-start periods [s], messages sent,
    messages and bytes by topic, rejected messages by reason, the latency [s] of every
    message received, by kind, the slots whose step ended late (``late``), and the objects
    the garbage collector found unreachable after a loop run by :func:`quiet_gc` (None: not
    run so)."""

    steps: int = 0
    deadline_misses: int = 0
    late: list[int] = field(default_factory=list)
    periods: list[float] = field(default_factory=list)
    sent: int = 0
    bytes_sent: int = 0
    by_topic: dict[str, list[int]] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    latency: dict[str, list[float]] = field(default_factory=dict)
    gc_collected: int | None = None

    def jitter_ms(self, dt: float) -> float:
        """Standard deviation of the loop period about dt [ms] (0 with fewer than 2 periods)."""
        p = np.asarray(self.periods)
        return float(np.sqrt(np.mean((p - dt) ** 2)) * 1e3) if p.size > 1 else 0.0


class Inbox:
    """The latest message of each (kind, sender), the queued deficiency messages, and when each
    sender was last heard. The transport's callback (:meth:`receive`, any thread) only queues
    the bytes with their arrival time; :meth:`poll`, on the node's thread, decodes, counts and
    stores them.

    A merged message (:data:`~da3c_opt.runtime.codec.MERGED`: a saturated robot's force and
    deficiency in one publication) is stored as the latest of its force kind, and, at a robot
    (``own_id`` not the plant), queued as a deficiency message. Its latency is filed under the
    part the node reads: ``force`` (``force_arm``) at the plant, ``deficiency`` at a robot, so
    the per-kind latencies keep their meaning."""

    def __init__(self, stats: NodeStats, own_id: int) -> None:
        self.stats, self.own_id = stats, own_id
        self._queue: deque[tuple[int, bytes]] = deque()
        self.latest: dict[tuple[str, int], codec.Message] = {}
        self.deficiency: list[codec.Message] = []
        self.heard: dict[int, float] = {}
        #: payload sizes the node's team implies for variable kinds (arm_states: of its K
        #: robots); a message of another size is rejected as ``length``
        self.sizes: dict[str, int] = {}
        part = 0 if own_id == codec.PLANT_ID else 1
        #: merged kind -> (kind stored as, kind its latency is filed under, queued)
        self._merged = {
            k: (force, (force, "deficiency")[part], part == 1)
            for k, (force, _) in codec.MERGED.items()
        }

    def receive(self, k: str, data: bytes) -> None:
        """Transport callback: queue ``data`` with its arrival time (never raises)."""
        self._queue.append((time.time_ns(), data))

    def poll(self) -> None:
        """Decode what arrived since the last poll: rejected bytes counted by reason, the
        node's own messages ignored, the others stored with their latency; a sender is heard
        at the time of the poll."""
        q, st, own = self._queue, self.stats, self.own_id
        latest, heard, merged = self.latest, self.heard, self._merged
        if not q:
            return
        mono = time.monotonic()
        while q:
            now_ns, data = q.popleft()
            m = codec.decode(data)
            if isinstance(m, codec.Rejected):
                st.rejected[m.reason] = st.rejected.get(m.reason, 0) + 1
                continue
            if m.sender == own:
                continue
            size = self.sizes.get(m.kind)
            if size is not None and len(m.values) != size:
                st.rejected["length"] = st.rejected.get("length", 0) + 1
                continue
            kind, filed, queued = m.kind, m.kind, m.kind == "deficiency"
            if kind in merged:
                kind, filed, queued = merged[kind]
            lat = st.latency.get(filed)
            if lat is None:
                lat = st.latency[filed] = []
            lat.append((now_ns - m.t_send_ns) * 1e-9)
            heard[m.sender] = mono
            if queued:
                self.deficiency.append(m)
            if kind != "deficiency":
                latest[(kind, m.sender)] = m

    def clear_latency(self) -> None:
        self.poll()
        self.stats.latency.clear()

    def get(self, kind: str, sender: int) -> codec.Message | None:
        """The latest ``kind`` message of ``sender`` polled so far."""
        return self.latest.get((kind, sender))

    def take_deficiency(self) -> list[codec.Message]:
        out, self.deficiency = self.deficiency, []
        return out

    def alive(self, sender: int, now: float) -> bool:
        """Heard within :data:`PEER_TIMEOUT` of monotonic time ``now`` (as of the last poll)."""
        last = self.heard.get(sender)
        return last is not None and now - last <= PEER_TIMEOUT


class Endpoint:
    """A node's side of the transport: its id, its inbox and counted, timestamped sends."""

    def __init__(self, transport: Transport, team: str, node: str, own_id: int) -> None:
        self.transport, self.team, self.node, self.own_id = transport, team, node, own_id
        self.stats = NodeStats()
        self.inbox = Inbox(self.stats, own_id)
        # per kind: key, encoder, [next sequence number]
        self._out = {
            kind: (key(team, node, topic), codec.Encoder(kind, own_id), [0])
            for kind, topic in codec.TOPIC.items()
        }
        self._keys: dict[tuple[str, str], str] = {}

    def listen(self, node: str, topic: str) -> None:
        """Subscribe to ``node``'s ``topic`` (``*``: every node)."""
        self.transport.subscribe(f"da3c/{self.team}/{node}/{topic}", self.inbox.receive)

    def send(
        self, kind: str, values: tuple[float, ...] | list[float], node: str | None = None
    ) -> None:
        """Publish ``values`` (the node's own: PAYLOAD[kind] floats) on the kind's topic of
        this node, or of ``node`` (the plant's ``joints`` of each robot)."""
        k, enc, seq = self._out[kind]
        if node is not None:
            k = self._keys.get((kind, node)) or self._keys.setdefault(
                (kind, node), key(self.team, node, codec.TOPIC[kind])
            )
        data = enc.pack(seq[0], time.time_ns(), values)
        seq[0] += 1
        self.transport.put(k, data)
        topic = codec.TOPIC[kind]
        st = self.stats
        count = st.by_topic.get(topic)
        if count is None:
            count = st.by_topic[topic] = [0, 0]
        count[0] += 1
        count[1] += len(data)
        st.sent += 1
        st.bytes_sent += len(data)


def fine_timer() -> None:
    """Ask the kernel for a 1 µs timer slack for this thread (Linux; default 50 µs): the
    paced loop's sleeps then end on time without spinning."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0)


def realtime(priority: int, whole_process: bool = True) -> None:
    """Put this process's threads (the loop's and the transport's), or with ``whole_process``
    False only the calling thread, under the ``SCHED_FIFO`` policy at ``priority`` (1-99,
    Linux); 0 leaves the default scheduling. The nodes call it just before their loop, so their
    setup (imports, compiling) runs at the default policy.

    A node's loop then preempts every normally scheduled process of the machine when its slot
    comes. Needs the privilege (root, ``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` of at least
    ``priority``: ``ulimit -r``).

    Raises:
        InvalidInputError: ``--rt-priority`` not permitted here.
    """
    if priority <= 0:
        return
    from da3c_opt.errors import InvalidInputError

    try:
        param = os.sched_param(priority)
        tids = [0]
        if whole_process and os.path.isdir("/proc/self/task"):
            tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
    except (AttributeError, OSError) as exc:
        raise InvalidInputError(
            "--rt-priority",
            f"a real-time priority this user may set ({exc}; needs root, CAP_SYS_NICE or "
            "ulimit -r)",
            priority,
        ) from None


def prepare_loop(rt_priority: int) -> None:
    """What a node does just before its loop: :func:`fine_timer`, then :func:`realtime` at
    ``rt_priority`` (0: the default policy)."""
    fine_timer()
    realtime(rt_priority)


def scheduler() -> str:
    """This thread's scheduling policy, e.g. ``"fifo 10"`` or ``"other"`` (for the record)."""
    try:
        policy = os.sched_getscheduler(0)
        prio = os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return "unknown"
    names = {getattr(os, f"SCHED_{n.upper()}", None): n for n in ("other", "fifo", "rr", "batch")}
    name = names.get(policy, str(policy))
    return f"{name} {prio}" if prio else name


@contextlib.contextmanager
def quiet_gc(stats: NodeStats) -> Iterator[None]:
    """No cyclic garbage collection during a node's loop, in a node that is its own process
    (the main thread; elsewhere, threads sharing one interpreter, nothing changes).

    What the setup built (the scenario, CasADi, NumPy, the transport: hundreds of thousands of
    objects) is collected once and frozen (``gc.freeze``), and the collector is off while the
    loop runs: a full collection would otherwise stop the loop for tens of milliseconds, tens of
    deadline misses in a row. The loop's per-step objects are freed by reference counting; at
    the end one collection counts what it would have reclaimed (``stats.gc_collected``, in the
    node's record), so a loop that leaks cycles shows.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        stats.gc_collected = gc.collect()
        if was:
            gc.enable()


def paced_loop(
    ep: Endpoint,
    t0: float,
    dt: float,
    k0: int,
    N: int,
    step: Callable[[int], Any],
    stop: threading.Event | None = None,
) -> None:
    """Run ``step(k)`` for k = k0 .. N-1 at monotonic time t0 + k dt (module docstring: timing
    model), polling the inbox before each step and publishing a heartbeat when the node sent
    nothing for :data:`HEARTBEAT_STEPS` steps; ``stop`` ends it early, and so does a step that
    returns False (a faulted controller: that step is not counted, nothing more is sent)."""
    st = ep.stats
    poll = ep.inbox.poll
    periods = st.periods
    monotonic, sleep = time.monotonic, time.sleep
    last_start = None
    last_sent, quiet = st.sent, 0
    for k in range(k0, N):
        slot = t0 + k * dt
        now = monotonic()
        if now < slot:
            sleep(slot - now)
            now = monotonic()
        if last_start is not None:
            periods.append(now - last_start)
        last_start = now
        poll()
        if step(k) is False:
            return
        if st.sent == last_sent:
            quiet += 1
            if quiet >= HEARTBEAT_STEPS:
                ep.send("heartbeat", (k * dt, float(st.steps), float(st.deadline_misses)))
                quiet = 0
        else:
            quiet = 0
        last_sent = st.sent
        st.steps += 1
        if monotonic() > slot + dt:
            st.deadline_misses += 1
            st.late.append(k)
        if stop is not None and stop.is_set():
            return


def wait_for_peers(ep: Endpoint, peers: list[int], timeout: float, announce: float = 0.02) -> bool:
    """Publish heartbeats (t = -1) every ``announce`` s until every id of ``peers`` is heard
    (True) or ``timeout`` s pass (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ep.send("heartbeat", (-1.0, 0.0, 0.0))
        ep.inbox.poll()
        now = time.monotonic()
        if all(ep.inbox.alive(p, now) for p in peers):
            return True
        time.sleep(announce)
    return False


def stats_record(ep: Endpoint, dt: float) -> dict[str, Any]:
    """The node's counters as plain data (the latencies as lists of seconds, by kind)."""
    st = ep.stats
    return {
        "steps": st.steps,
        "deadline_misses": st.deadline_misses,
        "late_slots": list(st.late),
        "period_jitter_ms": st.jitter_ms(dt),
        "messages_sent": st.sent,
        "bytes_sent": st.bytes_sent,
        "by_topic": {k: list(v) for k, v in st.by_topic.items()},
        "rejected": dict(st.rejected),
        "gc_collected": st.gc_collected,
        "scheduler": scheduler(),
        "latency": {k: list(v) for k, v in st.latency.items()},
    }


__all__ = [
    "HEARTBEAT_STEPS",
    "PEER_TIMEOUT",
    "Endpoint",
    "Inbox",
    "NodeStats",
    "fine_timer",
    "paced_loop",
    "prepare_loop",
    "quiet_gc",
    "realtime",
    "scheduler",
    "stats_record",
    "wait_for_peers",
]
