"""The transport interface of the runtime, its key expressions, the in-process ``local``
transport and the fault injector (delay, jitter, drop) that wraps any transport.

A transport moves opaque bytes (:mod:`da3c_opt.runtime.codec`) on keys::

    da3c/<team>/<node>/<topic>      topic in state, force, deficiency, heartbeat, joints, command

``<node>`` is a robot name or ``plant`` (``joints``: the robot whose arm it is; the plant
publishes it; ``command``: E5's joint command of a robot). Subscriptions take a key expression
where ``*`` matches one chunk (``da3c/e2/*/deficiency``); callbacks run on the transport's
thread and must only store what they receive (the nodes put it in a lock-protected inbox).
"""

from __future__ import annotations

import heapq
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from da3c_opt.errors import InvalidInputError

TOPICS = ("state", "force", "deficiency", "heartbeat", "joints", "command")
Callback = Callable[[str, bytes], None]


def key(team: str, node: str, topic: str) -> str:
    """The key of ``node``'s ``topic`` in ``team``."""
    if topic not in TOPICS:
        raise InvalidInputError("topic", f"one of {TOPICS}", topic)
    for arg, v in (("team", team), ("node", node)):
        if not v or any(c in v for c in "/*$?#") or not v.isprintable():
            raise InvalidInputError(arg, "a name without / * $ ? # or control characters", v)
    return f"da3c/{team}/{node}/{topic}"


def matches(expr: str, k: str) -> bool:
    """Whether key ``k`` matches ``expr`` (``*``: exactly one chunk)."""
    a, b = expr.split("/"), k.split("/")
    return len(a) == len(b) and all(x == "*" or x == y for x, y in zip(a, b, strict=True))


class Transport(Protocol):
    """Publish bytes on a key; subscribe a callback to a key expression; close."""

    def put(self, key: str, data: bytes) -> None: ...

    def subscribe(self, expr: str, callback: Callback) -> None: ...

    def close(self) -> None: ...


class LocalHub:
    """The shared medium of :class:`LocalTransport` endpoints in one process (the callbacks of
    each key are looked up once, until a subscription changes)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: list[tuple[str, Callback]] = []
        self._routes: dict[str, list[Callback]] = {}

    def add(self, expr: str, callback: Callback) -> None:
        with self._lock:
            self._subs.append((expr, callback))
            self._routes = {}

    def remove(self, callbacks: list[Callback]) -> None:
        with self._lock:
            self._subs = [(e, c) for e, c in self._subs if c not in callbacks]
            self._routes = {}

    def send(self, k: str, data: bytes) -> None:
        routes = self._routes
        cbs = routes.get(k)
        if cbs is None:
            with self._lock:
                cbs = [cb for expr, cb in self._subs if matches(expr, k)]
                self._routes[k] = cbs
        for cb in cbs:
            cb(k, data)


class LocalTransport:
    """In-process transport on a :class:`LocalHub`: ``put`` calls the matching callbacks of
    every endpoint of the hub (its own included) synchronously."""

    def __init__(self, hub: LocalHub) -> None:
        self.hub = hub
        self._mine: list[Callback] = []

    def put(self, key: str, data: bytes) -> None:
        self.hub.send(key, data)

    def subscribe(self, expr: str, callback: Callback) -> None:
        self._mine.append(callback)
        self.hub.add(expr, callback)

    def close(self) -> None:
        self.hub.remove(self._mine)
        self._mine = []


class FaultyTransport:
    """Wraps a transport: each ``put`` is dropped with probability ``drop`` (seeded), else sent
    after ``delay`` + U(0, ``jitter``) seconds by a sender thread (in order of due time).

    Args:
        inner: the transport that sends.
        delay: [s] >= 0; jitter: [s] >= 0; drop: probability in [0, 1); seed: of the loss and
            jitter draws.
    """

    def __init__(
        self,
        inner: Transport,
        delay: float = 0.0,
        jitter: float = 0.0,
        drop: float = 0.0,
        seed: int | None = None,
    ) -> None:
        for name, v in (("net_delay", delay), ("net_jitter", jitter)):
            if not (np.isfinite(v) and v >= 0.0):
                raise InvalidInputError(name, "a non-negative time [s]", v)
        if not 0.0 <= drop < 1.0:
            raise InvalidInputError("net_drop", "a probability in [0, 1)", drop)
        self.inner, self.delay, self.jitter, self.drop = inner, delay, jitter, drop
        self.dropped = 0
        self._rng = np.random.default_rng(seed)
        self._heap: list[tuple[float, int, str, bytes]] = []
        self._n = 0
        self._cv = threading.Condition()
        self._closed = False
        self._thread: threading.Thread | None = None
        if delay > 0.0 or jitter > 0.0:
            self._thread = threading.Thread(target=self._pump, daemon=True)
            self._thread.start()

    def put(self, key: str, data: bytes) -> None:
        if self.drop > 0.0 and self._rng.random() < self.drop:
            self.dropped += 1
            return
        if self._thread is None:
            self.inner.put(key, data)
            return
        due = time.monotonic() + self.delay + self.jitter * self._rng.random()
        with self._cv:
            self._n += 1
            heapq.heappush(self._heap, (due, self._n, key, data))
            self._cv.notify()

    def _pump(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (not self._heap or self._heap[0][0] > time.monotonic()):
                    wait = None if not self._heap else self._heap[0][0] - time.monotonic()
                    self._cv.wait(wait)
                if self._closed:
                    return
                _, _, k, data = heapq.heappop(self._heap)
            self.inner.put(k, data)

    def subscribe(self, expr: str, callback: Callback) -> None:
        self.inner.subscribe(expr, callback)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.inner.close()


__all__ = [
    "TOPICS",
    "FaultyTransport",
    "LocalHub",
    "LocalTransport",
    "Transport",
    "key",
    "matches",
]
