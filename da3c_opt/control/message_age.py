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
``hold``
    ``compensate``, and the steps still in flight are predicted: each sender's last wrench w,
    held (ZOH) or decaying as w·exp(−(s − t_pub)/``hold_decay``), stands for every step s in
    (t_pub, t]. The prediction is recomputed every step and added to the copy the robot uses
    (its effect H(n) w on the state, :meth:`LateMessages.held`); the received part is the
    ``compensate`` copy, so a prediction is replaced by the true messages when they arrive.
    It lasts while the sender's last message arrived at most ``hold`` seconds ago (a robot
    that stops saturating stops publishing) and only for messages that arrived late (age >
    dt/2 at arrival): on a zero-delay bus, lossy or not, ``hold`` is ``compensate``, which
    is the ``paper`` policy to rounding. Dropped steps are not filled: a receiver cannot
    tell a dropped message from a sender that stopped saturating for a step.
``predict``
    ``hold`` with a ramp: each sender's wrench is extrapolated linearly from its time-stamped
    messages, w(s) = w + (s − t_pub) r for the steps s in (t_pub, t] still in flight. The rate
    r (d,) [N/s] is the slope between the sender's last message and its oldest one published
    at most ``rate_window`` seconds earlier (0 with a single message in the window), then
    clipped per component to |r_i| a <= ``rate_clip`` |w_i|, a = t − t_pub the message's
    age: the extrapolation moves no component by more than ``rate_clip`` times its last
    value over the time in flight (the sender's force limits are private, so the clip is
    relative to what it sent). The prediction's effect on the state is H(n) w + H₁(n) r with
    H₁(n) = Σ_{i=1..n} (E + dt A*)^{n−i} (i dt) dt B* (:meth:`LateMessages.ramp`). On a
    zero-delay bus it predicts nothing, like ``hold``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.bus import DeficiencyMessage
from da3c_opt.errors import InvalidInputError

EXCHANGES = ("paper", "discard", "compensate", "hold", "predict")
#: exchanges that predict the messages in flight
PREDICTING = ("hold", "predict")


@dataclass(frozen=True)
class MessagePolicy:
    """How a receiver uses a message's age (module docstring).

    Attributes:
        mode: one of :data:`EXCHANGES`.
        max_age: messages older than this are ignored by ``discard``, ``compensate`` and
            ``hold`` [s] (> 0, may be inf).
        hold: ``hold``: how long after a sender's last arrival its wrench is predicted [s]
            (> 0).
        hold_decay: ``hold``: time constant of the prediction's decay [s] (> 0; inf: held).
        rate_window: ``predict``: the rate is the slope over the sender's messages of this
            last span [s] (> 0, finite).
        rate_clip: ``predict``: bound on |rate| · age relative to |w| per component [-]
            (> 0, may be inf: no clip).
    """

    mode: str = "paper"
    max_age: float = math.inf
    hold: float = 0.02
    hold_decay: float = math.inf
    rate_window: float = 0.01
    rate_clip: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in EXCHANGES:
            raise InvalidInputError("exchange", f"one of {EXCHANGES}", self.mode)
        a = self.max_age
        if isinstance(a, bool) or not isinstance(a, (int, float)) or math.isnan(a) or a <= 0:
            raise InvalidInputError("max_message_age", "a positive age [s] (may be inf)", a)
        object.__setattr__(self, "max_age", float(a))
        for key in ("hold", "hold_decay"):
            v = getattr(self, key)
            bad = isinstance(v, bool) or not isinstance(v, (int, float))
            if bad or math.isnan(v) or v <= 0 or (key == "hold" and math.isinf(v)):
                raise InvalidInputError(f"message_{key}", "a positive time [s]", v)
            object.__setattr__(self, key, float(v))
        for key, finite in (("rate_window", True), ("rate_clip", False)):
            v = getattr(self, key)
            bad = isinstance(v, bool) or not isinstance(v, (int, float))
            if bad or math.isnan(v) or v <= 0 or (finite and math.isinf(v)):
                what = "a positive finite time [s]" if finite else "a positive factor (may be inf)"
                raise InvalidInputError(f"message_{key}", what, v)
            object.__setattr__(self, key, float(v))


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
        self._held: dict[tuple[int, float], FloatArray] = {}
        self._ramp: dict[tuple[int, float], FloatArray] = {}
        #: ``hold``: each sender's last message (t_pub [s], w (d,), arrival t [s])
        self._last: dict[str, tuple[float, FloatArray, float]] = {}
        #: ``predict``: each sender's messages (t_pub [s], w (d,)) of the last rate_window
        self._history: dict[str, deque[tuple[float, FloatArray]]] = {}

    @property
    def predicts(self) -> bool:
        """True when the policy predicts the messages in flight (``hold``, ``predict``)."""
        return self.policy.mode in PREDICTING

    def reset(self) -> None:
        """Forget the senders' last messages (``hold``, ``predict``)."""
        self._last.clear()
        self._history.clear()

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

    def held(self, n: int, dt: float) -> FloatArray:
        """H(n) = Σ_{i=1..n} (E + dt A*)^{n−i} ρ^i dt B* (d, d), ρ = exp(−dt / hold_decay):
        the effect on the state of a wrench held (decaying) over the n steps after its
        publication; cached per (n, dt)."""
        key = (n, dt)
        H = self._held.get(key)
        if H is None:
            rho = math.exp(-dt / self.policy.hold_decay)
            step = np.eye(self._A.shape[0]) + dt * self._A
            H = np.zeros_like(self._B)
            for i in range(1, n + 1):
                H = step @ H + (rho**i * dt) * self._B
            if len(self._held) > 4096:
                self._held.clear()
            self._held[key] = H
        return H

    def ramp(self, n: int, dt: float) -> FloatArray:
        """H₁(n) = Σ_{i=1..n} (E + dt A*)^{n−i} (i dt) dt B* (d, d) [s]: the effect on the
        state of a wrench growing at a unit rate over the n steps after its publication;
        cached per (n, dt)."""
        key = (n, dt)
        H = self._ramp.get(key)
        if H is None:
            step = np.eye(self._A.shape[0]) + dt * self._A
            H = np.zeros_like(self._B)
            for i in range(1, n + 1):
                H = step @ H + (i * dt * dt) * self._B
            if len(self._ramp) > 4096:
                self._ramp.clear()
            self._ramp[key] = H
        return H

    def rate(self, sender: str, age: float) -> FloatArray | None:
        """``predict``: the clipped rate r (d,) [N/s] of ``sender``'s wrench for a last
        message of age ``age`` [s] (module docstring), or None without two messages."""
        hist = self._history.get(sender)
        if hist is None or len(hist) < 2:
            return None
        (t0, w0), (t1, w1) = hist[0], hist[-1]
        r = (w1 - w0) / (t1 - t0)
        c = self.policy.rate_clip
        if math.isinf(c):
            return r
        lim = (c / age) * np.abs(w1)
        return np.clip(r, -lim, lim)

    def _record(self, sender: str, t_pub: float, w: FloatArray) -> None:
        """``predict``: add a message to the sender's history of the last rate_window."""
        hist = self._history.setdefault(sender, deque())
        if hist and t_pub <= hist[-1][0]:
            return
        hist.append((t_pub, w))
        while t_pub - hist[0][0] > self.policy.rate_window + 1e-9:
            hist.popleft()

    def prediction(self, t: float, dt: float) -> FloatArray | None:
        """``hold`` / ``predict``: the predicted effect on the state after the step at t [s]
        of every sender's messages still in flight (module docstring), or None."""
        out: FloatArray | None = None
        ramp = self.policy.mode == "predict"
        for sender, (t_pub, w, t_arr) in self._last.items():
            if t - t_arr > self.policy.hold + 1e-9 or t_arr - t_pub < 0.5 * dt:
                continue
            n = int(round((t - t_pub) / dt))
            if n <= 0:
                continue
            inc = self.held(n, dt) @ w
            r = self.rate(sender, t - t_pub) if ramp else None
            if r is not None:
                inc = inc + self.ramp(n, dt) @ r
            out = inc if out is None else out + inc
        return out

    def split(
        self,
        wrenches: Sequence[tuple[float, FloatArray, str]],
        t: float,
        dt: float,
    ) -> tuple[FloatArray | None, FloatArray | None]:
        """(Σ w entering the current step's input, state increment of late messages) from
        (t_pub [s], w (d,), sender) triples received at t [s] with period dt [s]; None where
        empty. ``hold`` and ``predict`` also record each sender's last message(s)."""
        mode = self.policy.mode
        now: FloatArray | None = None
        late: FloatArray | None = None
        for t_pub, w, sender in wrenches:
            age = t - t_pub
            if mode != "paper" and age > self.policy.max_age + 1e-9:
                continue
            n = int(round(age / dt)) if mode in ("compensate", *PREDICTING) else 0
            if n <= 0:
                now = w if now is None else now + w
            else:
                inc = dt * (self.propagator(n, dt) @ w)
                late = inc if late is None else late + inc
            if mode in PREDICTING:
                prev = self._last.get(sender)
                if prev is None or t_pub >= prev[0]:
                    self._last[sender] = (t_pub, w, t)
                if mode == "predict":
                    self._record(sender, t_pub, w)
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
            received.append((float(msg.t), w, msg.sender))
    if not received or late is None:
        return u, None, oldest
    now, inc = late.split(received, t, dt)
    return (u if now is None else u + now), inc, oldest


__all__ = ["EXCHANGES", "PREDICTING", "LateMessages", "MessagePolicy", "as_policy", "receive"]
