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
  (:meth:`AdaptiveController.compute`), publishes its deficiency message when saturated, advances
  with the deficiency messages received since its last step, and publishes its force.

Liveness. Every node publishes a heartbeat every :data:`HEARTBEAT_STEPS` steps; a peer with no
heartbeat nor force for :data:`PEER_TIMEOUT` seconds is *off*: the plant applies no force of it
(and logs it inactive) and the controllers drop its messages until it is heard again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.runtime import codec
from da3c_opt.runtime.transport import Transport, key

#: steps between two heartbeats (20 ms at 500 Hz)
HEARTBEAT_STEPS = 10
#: a peer silent for this long is off [s] (5 heartbeats at 500 Hz)
PEER_TIMEOUT = 0.1


@dataclass
class NodeStats:
    """What a node measures: steps, deadline misses, start-to-start periods [s], messages sent,
    messages and bytes by topic, rejected messages by reason, and the latency [s] of every
    message received, by kind."""

    steps: int = 0
    deadline_misses: int = 0
    periods: list[float] = field(default_factory=list)
    sent: int = 0
    bytes_sent: int = 0
    by_topic: dict[str, list[int]] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    latency: dict[str, list[float]] = field(default_factory=dict)

    def jitter_ms(self, dt: float) -> float:
        """Standard deviation of the loop period about dt [ms] (0 with fewer than 2 periods)."""
        p = np.asarray(self.periods)
        return float(np.sqrt(np.mean((p - dt) ** 2)) * 1e3) if p.size > 1 else 0.0


class Inbox:
    """The latest message of each (kind, sender), the queued deficiency messages, and when each
    sender was last heard; filled by the transport's callbacks (lock-protected)."""

    def __init__(self, stats: NodeStats, own_id: int) -> None:
        self.stats, self.own_id = stats, own_id
        self._lock = threading.Lock()
        self.latest: dict[tuple[str, int], codec.Message] = {}
        self.deficiency: list[codec.Message] = []
        self.heard: dict[int, float] = {}

    def receive(self, k: str, data: bytes) -> None:
        """Transport callback: decode, count or store (never raises)."""
        now_ns = time.time_ns()
        m = codec.decode(data)
        with self._lock:
            if isinstance(m, codec.Rejected):
                self.stats.rejected[m.reason] = self.stats.rejected.get(m.reason, 0) + 1
                return
            if m.sender == self.own_id:
                return
            self.stats.latency.setdefault(m.kind, []).append((now_ns - m.t_send_ns) * 1e-9)
            self.heard[m.sender] = time.monotonic()
            if m.kind == "deficiency":
                self.deficiency.append(m)
            else:
                self.latest[(m.kind, m.sender)] = m

    def clear_latency(self) -> None:
        with self._lock:
            self.stats.latency.clear()

    def get(self, kind: str, sender: int) -> codec.Message | None:
        with self._lock:
            return self.latest.get((kind, sender))

    def take_deficiency(self) -> list[codec.Message]:
        with self._lock:
            out, self.deficiency = self.deficiency, []
        return out

    def alive(self, sender: int, now: float) -> bool:
        """Heard within :data:`PEER_TIMEOUT` of monotonic time ``now``."""
        with self._lock:
            last = self.heard.get(sender)
        return last is not None and now - last <= PEER_TIMEOUT


class Endpoint:
    """A node's side of the transport: its id, its inbox and counted, timestamped sends."""

    def __init__(self, transport: Transport, team: str, node: str, own_id: int) -> None:
        self.transport, self.team, self.node, self.own_id = transport, team, node, own_id
        self.stats = NodeStats()
        self.inbox = Inbox(self.stats, own_id)
        self._seq: dict[str, int] = {}

    def listen(self, node: str, topic: str) -> None:
        """Subscribe to ``node``'s ``topic`` (``*``: every node)."""
        self.transport.subscribe(f"da3c/{self.team}/{node}/{topic}", self.inbox.receive)

    def send(self, topic: str, values: FloatArray | list[float]) -> None:
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        data = codec.encode(topic, self.own_id, seq, time.time_ns(), values)
        self.transport.put(key(self.team, self.node, topic), data)
        self.stats.sent += 1
        self.stats.bytes_sent += len(data)
        count = self.stats.by_topic.setdefault(topic, [0, 0])
        count[0] += 1
        count[1] += len(data)


def paced_loop(
    ep: Endpoint,
    t0: float,
    dt: float,
    k0: int,
    N: int,
    step: Callable[[int], None],
    stop: threading.Event | None = None,
) -> None:
    """Run ``step(k)`` for k = k0 .. N-1 at monotonic time t0 + k dt (module docstring: timing
    model), with a heartbeat every :data:`HEARTBEAT_STEPS` steps; ``stop`` ends it early."""
    st = ep.stats
    last_start = None
    for k in range(k0, N):
        slot = t0 + k * dt
        now = time.monotonic()
        if now < slot:
            time.sleep(slot - now)
            now = time.monotonic()
        if last_start is not None:
            st.periods.append(now - last_start)
        last_start = now
        step(k)
        if k % HEARTBEAT_STEPS == 0:
            ep.send("heartbeat", [k * dt, st.steps, st.deadline_misses])
        st.steps += 1
        if time.monotonic() > slot + dt:
            st.deadline_misses += 1
        if stop is not None and stop.is_set():
            return


def wait_for_peers(ep: Endpoint, peers: list[int], timeout: float, announce: float = 0.02) -> bool:
    """Publish heartbeats (t = -1) every ``announce`` s until every id of ``peers`` is heard
    (True) or ``timeout`` s pass (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ep.send("heartbeat", [-1.0, 0.0, 0.0])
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
        "period_jitter_ms": st.jitter_ms(dt),
        "messages_sent": st.sent,
        "bytes_sent": st.bytes_sent,
        "by_topic": {k: list(v) for k, v in st.by_topic.items()},
        "rejected": dict(st.rejected),
        "latency": {k: list(v) for k, v in st.latency.items()},
    }


__all__ = [
    "HEARTBEAT_STEPS",
    "PEER_TIMEOUT",
    "Endpoint",
    "Inbox",
    "NodeStats",
    "paced_loop",
    "stats_record",
    "wait_for_peers",
]
