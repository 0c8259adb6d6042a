"""Delay-aware use of the deficiency messages: the receiver reads each message's age.

Every :class:`~da3c_opt.control.bus.DeficiencyMessage` carries its publication time t_pub, so a
receiver stepping at t knows its age a = t − t_pub (a multiple n·dt of the control period up to
rounding; 0 on a zero-delay bus). The modified reference model (``eqn:modified reference
model``) integrated by forward Euler,

    x*_{i+1} = (E + dt A*) x*_i + dt B* (F_t* + Σ_j w_j − N_cg)_i,

is linear in the wrenches w_j = K_fjᵀ ΔF_j, so a message of age n·dt can be entered late *as if
it had arrived on time*: its on-time effect on the state n steps later is
(E + dt A*)ⁿ dt B* w_j. Policies (:data:`EXCHANGES`):

``paper``
    w_j enters the current step, whatever its age (today's behaviour; with a delay, the copy
    of the reference lags the plant by the delay).
``discard``
    messages older than ``max_age`` are ignored (a stale deficiency is treated as lost); the
    others enter the current step.
``compensate``
    messages older than ``max_age`` are ignored; the others enter with the propagated
    increment above. When every message has arrived (constant delay, no loss), a robot's copy
    of the reference equals, to rounding, the copy a zero-delay bus would give minus the
    effect of the messages still in flight (tested exactly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.bus import DeficiencyMessage
from da3c_opt.errors import InvalidInputError

EXCHANGES = ("paper", "discard", "compensate")


@dataclass(frozen=True)
class MessagePolicy:
    """How a receiver uses a message's age (module docstring).

    Attributes:
        mode: one of :data:`EXCHANGES`.
        max_age: messages older than this are ignored by ``discard`` and ``compensate`` [s]
            (> 0, may be inf).
    """

    mode: str = "paper"
    max_age: float = math.inf

    def __post_init__(self) -> None:
        if self.mode not in EXCHANGES:
            raise InvalidInputError("exchange", f"one of {EXCHANGES}", self.mode)
        a = self.max_age
        if isinstance(a, bool) or not isinstance(a, (int, float)) or math.isnan(a) or a <= 0:
            raise InvalidInputError("max_message_age", "a positive age [s] (may be inf)", a)
        object.__setattr__(self, "max_age", float(a))


def as_policy(value: object) -> MessagePolicy:
    """A :class:`MessagePolicy` from a policy or a mode name."""
    if isinstance(value, MessagePolicy):
        return value
    if not isinstance(value, str):
        raise InvalidInputError("exchange", f"one of {EXCHANGES}", value)
    return MessagePolicy(mode=value)


class LateMessages:
    """A receiver's use of its delivered messages (one per controller; caches the powers of
    E + dt A*).

    Args:
        policy: the :class:`MessagePolicy`.
        A: (d, d) A* of the reference model.
        B: (d, d) B* of the reference model.
    """

    def __init__(self, policy: MessagePolicy, A: FloatArray, B: FloatArray) -> None:
        self.policy = policy
        self._A = np.asarray(A, dtype=float)
        self._B = np.asarray(B, dtype=float)
        self._powers: dict[tuple[int, float], FloatArray] = {}

    def propagator(self, n: int, dt: float) -> FloatArray:
        """(E + dt A*)ⁿ B* (d, d), cached per (n, dt)."""
        key = (n, dt)
        M = self._powers.get(key)
        if M is None:
            step = np.eye(self._A.shape[0]) + dt * self._A
            M = np.linalg.matrix_power(step, n) @ self._B
            if len(self._powers) > 4096:  # bounded cache (ages are bounded by max_age anyway)
                self._powers.clear()
            self._powers[key] = M
        return M

    def split(
        self,
        wrenches: Sequence[tuple[float, FloatArray]],
        t: float,
        dt: float,
    ) -> tuple[FloatArray | None, FloatArray | None]:
        """(Σ w entering the current step's input, state increment of late messages) from
        (t_pub [s], w (d,)) pairs received at t [s] with period dt [s]; None where empty."""
        mode = self.policy.mode
        now: FloatArray | None = None
        late: FloatArray | None = None
        for t_pub, w in wrenches:
            age = t - t_pub
            if mode != "paper" and age > self.policy.max_age + 1e-9:
                continue
            n = int(round(age / dt)) if mode == "compensate" else 0
            if n <= 0:
                now = w if now is None else now + w
            else:
                inc = dt * (self.propagator(n, dt) @ w)
                late = inc if late is None else late + inc
        return now, late


def receive(
    messages: Sequence[DeficiencyMessage],
    receiver: str,
    u: FloatArray,
    t: float,
    dt: float,
    late: LateMessages | None,
) -> tuple[FloatArray, FloatArray | None, float]:
    """The other robots' messages delivered to ``receiver`` at t [s] with period dt [s]:
    (u (d,) plus the wrenches entering the current step, in message order; the state
    increment of late-entered messages or None; the largest age [s]). ``late`` None is the
    ``paper`` policy.

    Raises:
        InvalidInputError: a wrench that is not (d,).
    """
    d = u.shape[0]
    received = []
    oldest = 0.0
    for msg in messages:
        if msg.sender == receiver:
            continue
        w = msg.wrench
        if np.shape(w) != (d,):
            raise InvalidInputError(
                "messages", f"wrench of shape ({d},) from {msg.sender!r}", np.shape(w)
            )
        oldest = max(oldest, t - msg.t)
        if late is None:
            u = u + w
        else:
            received.append((float(msg.t), w))
    if not received or late is None:
        return u, None, oldest
    now, inc = late.split(received, t, dt)
    return (u if now is None else u + now), inc, oldest


__all__ = ["EXCHANGES", "LateMessages", "MessagePolicy", "as_policy", "receive"]
