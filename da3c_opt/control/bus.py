"""Communication bus for deficiency messages (paper Sec. IV, "Level of Communication").

A robot publishes only when its control deficiency ΔF_k is non-zero. What it broadcasts is what
the *receivers* need for the modified reference model (``eqn:modified reference model``): the
wrench term w_k = K_fkᵀ ΔF_k (d,). K_fk is robot k's own adapted gain, which nobody else knows,
so a receiver could not form K_fkᵀ ΔF_k from ΔF_k alone; broadcasting w_k lets every robot
integrate the same reference (identical copies when nothing is lost). ΔF_k (f,) travels along for
logging and analysis.

Delivery model: messages go to every *other* registered robot after ``delay`` seconds
(delivered at the first ``deliver(t)`` with t >= t_pub + delay, up to 1e-9 s of rounding).

Loss model: every control step i (of period ``dt``) has one uniform draw U_i[s, r] in [0, 1) per
(sender s, receiver r) link of the n registered robots (registration order; the diagonal is
unused): U_i is the i-th block of n² doubles of the seeded generator
(``numpy.random.default_rng(seed)``), drawn in step order whether or not anybody publishes. A
message published at t_pub (step i = round(t_pub / dt)) by s is dropped for r iff
U_i[s, r] < ``drop_probability``. So every link of every step is lost independently with
probability p, and the draws of a run do not depend on who saturates when (an engine that runs
the bus itself reads the same draws with :meth:`CommunicationBus.link_draws`).

The byte count uses :meth:`DeficiencyMessage.encode`, a compact little-endian struct: sender
name (1-byte length + UTF-8), t (float64), d and f (uint8 each), w_k (d float64), ΔF_k
(f float64).
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError

#: slack when comparing delivery times [s] (float rounding of t = i·dt)
TIME_TOL = 1e-9


@dataclass(frozen=True)
class DeficiencyMessage:
    """A robot's broadcast while it saturates.

    Attributes:
        sender: the robot's name.
        t: publication time [s].
        deficiency: (f,) ΔF_k [N].
        wrench: (d,) K_fkᵀ ΔF_k [N, N·m], the sender's term of Σ_k K_fkᵀ ΔF_k in the modified
            reference model.
    """

    sender: str
    t: float
    deficiency: FloatArray
    wrench: FloatArray

    def encode(self) -> bytes:
        """Compact binary form (see module docstring)."""
        name = self.sender.encode("utf-8")
        d, f = len(self.wrench), len(self.deficiency)
        return struct.pack(
            f"<B{len(name)}sdBB{d}d{f}d",
            len(name),
            name,
            float(self.t),
            d,
            f,
            *np.asarray(self.wrench, dtype=float),
            *np.asarray(self.deficiency, dtype=float),
        )

    @classmethod
    def decode(cls, data: bytes) -> DeficiencyMessage:
        """Inverse of :meth:`encode`."""
        n = data[0]
        name = data[1 : 1 + n].decode("utf-8")
        t, d, f = struct.unpack_from("<dBB", data, 1 + n)
        values = struct.unpack_from(f"<{d + f}d", data, 1 + n + 10)
        return cls(
            sender=name,
            t=t,
            deficiency=np.array(values[d:], dtype=float),
            wrench=np.array(values[:d], dtype=float),
        )


class CommunicationBus:
    """Broadcast channel with optional loss and delay.

    Args:
        drop_probability: p in [0, 1), independent loss per (step, sender, receiver) link.
        delay: d >= 0 [s] between publication and delivery.
        seed: seed of the loss process (numpy default_rng).
        receivers: names of the robots on the bus. Robots are also registered on their first
            ``publish`` or ``deliver``; a message reaches only robots registered when it is
            published, so pass the team here to be exact from t = 0 (the loss draws are per
            link of the robots registered when they are drawn).
        dt: the publishers' control period [s] (required once messages can be lost: the loss
            draws are per step, module docstring).

    Counters: ``messages`` published, ``bytes`` published (sum of encoded sizes), ``delivered``
    and ``dropped`` (per link).
    """

    def __init__(
        self,
        drop_probability: float = 0.0,
        delay: float = 0.0,
        seed: int | None = None,
        receivers: Iterable[str] = (),
        dt: float | None = None,
    ) -> None:
        p = as_positive_scalar(drop_probability, "drop_probability", allow_zero=True)
        if p >= 1.0:
            raise InvalidInputError("drop_probability", "a probability in [0, 1)", p)
        self.drop_probability = p
        self.delay = as_positive_scalar(delay, "delay", allow_zero=True)
        self.dt = None if dt is None else as_positive_scalar(dt, "dt")
        self._rng = np.random.default_rng(seed)
        self._step = -1  # the step of the last loss draws taken from the generator
        self._draws = np.zeros((0, 0))  # U of step self._step
        self._index: dict[str, int] = {}
        self._queues: dict[str, deque[DeficiencyMessage]] = {}
        self.messages = 0
        self.bytes = 0
        self.delivered = 0
        self.dropped = 0
        for name in receivers:
            self.register(name)

    def register(self, name: str) -> None:
        """Add a robot to the bus (idempotent)."""
        if not isinstance(name, str) or not name:
            raise InvalidInputError("receiver", "a non-empty robot name", name)
        if name not in self._queues:
            self._index[name] = len(self._queues)
            self._queues[name] = deque()

    @property
    def receivers(self) -> tuple[str, ...]:
        """Registered robot names."""
        return tuple(self._queues)

    def link_draws(self, steps: int) -> FloatArray:
        """The loss draws U (steps, n, n) of the next ``steps`` control steps (module docstring),
        taken from the generator as :meth:`publish` takes them; for an engine that runs the bus
        itself on a fresh bus (n: the registered robots)."""
        n = len(self._queues)
        U = self._rng.random((steps, n, n))
        if steps:
            self._step += steps
            self._draws = U[-1]
        return U

    def _draws_at(self, t: float) -> FloatArray:
        """U (n, n) of the step of publication time t [s] (module docstring)."""
        if self.dt is None:
            raise InvalidInputError(
                "dt", "the control period [s] of a lossy bus (its loss draws are per step)"
            )
        i = int(round(t / self.dt))
        if i != self._step:
            if i < self._step:
                raise InvalidInputError("msg.t", "publication times in step order", t)
            n = len(self._queues)
            skip = i - self._step - 1
            if skip:
                bits: Any = self._rng.bit_generator  # PCG64: skips draws exactly
                bits.advance(skip * n * n)
            self._draws = self._rng.random((n, n))
            self._step = i
        return self._draws

    def publish(self, msg: DeficiencyMessage) -> None:
        """Broadcast ``msg`` to every other registered robot (subject to loss)."""
        if not isinstance(msg, DeficiencyMessage):
            raise InvalidInputError("msg", "a DeficiencyMessage", msg)
        self.register(msg.sender)
        self.messages += 1
        self.bytes += len(msg.encode())
        p = self.drop_probability
        U = self._draws_at(msg.t)[self._index[msg.sender]] if p > 0.0 else None
        for name, queue in self._queues.items():
            if name == msg.sender:
                continue
            if U is not None and U[self._index[name]] < p:
                self.dropped += 1
                continue
            queue.append(msg)

    def deliver(self, t: float, receiver: str) -> tuple[DeficiencyMessage, ...]:
        """Messages for ``receiver`` whose delivery time t_pub + delay is <= t, oldest first.

        Each message is delivered to each receiver at most once.
        """
        self.register(receiver)
        queue = self._queues[receiver]
        limit = float(t) + TIME_TOL
        out = []
        while queue and queue[0].t + self.delay <= limit:
            out.append(queue.popleft())
        self.delivered += len(out)
        return tuple(out)


__all__ = ["CommunicationBus", "DeficiencyMessage"]
