"""The lossy and delayed bus of the generated team engine: what it needs from Python.

:mod:`da3c_opt.symbolic.bus_step` expresses a bus whose delay is a constant number L of steps
and whose use of a message (``bus_use``) is the same at every step. Here, from the scenario:

* :func:`delivery_lag` — L, reproducing :meth:`da3c_opt.control.bus.CommunicationBus.deliver`
  exactly: the message of step i (t_pub = i·dt) reaches the receivers at the first step m with
  t_pub + delay <= m·dt + 1e-9, in floating point; ``None`` when that gives different lags at
  different steps of the run (a delay within rounding of a multiple of dt ± 1e-9);
* :func:`message_use` — the ``bus_use`` of the controllers' message policy at age L·dt,
  decided with the same expressions as :meth:`da3c_opt.control.message_age.LateMessages.split`
  (``None`` when the decision is not the same at every step);
* :func:`bus_reason` — why a run's bus is not covered (``None`` if it is);
* :func:`fill_params` — the propagators (E + dt A*)ᴸ B* of ``"late"``, from the controllers'
  own :class:`~da3c_opt.control.message_age.LateMessages`;
* :class:`LinkInputs` — the per-step keep flags U_i[s, r] >= p of a lossy bus, read chunk by
  chunk from the run's own bus (:meth:`~da3c_opt.control.bus.CommunicationBus.link_draws`:
  the same draws the Python engine uses).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.bus import TIME_TOL
from da3c_opt.control.message_age import PREDICTING, LateMessages
from da3c_opt.team.scenario import BusSpec, Scenario


def delivery_lag(dt: float, delay: float, n_steps: int) -> int | None:
    """The delay in steps of every message published in steps 0 … n_steps − 1 (module
    docstring), or ``None`` if it is not the same for all of them."""
    i = np.arange(n_steps, dtype=float)
    due = i * dt + delay
    L0 = int(round(delay / dt))
    lag = np.full(n_steps, -1)
    for c in range(max(0, L0 - 2), L0 + 3):
        ok = (lag < 0) & (due <= (i + c) * dt + TIME_TOL)
        lag[ok] = c
    if lag.min() < 0 or lag.min() != lag.max():
        return None
    return int(lag[0])


def message_use(
    mode: str, max_age: float, lag: int, dt: float, n_steps: int
) -> tuple[str | None, int]:
    """(``bus_use``, steps n of the propagator) of a message of lag L received at steps
    L … n_steps − 1 under the policy (``mode``, ``max_age`` [s]); ``None`` if it changes."""
    if mode == "paper":
        return "paper", 0
    k = np.arange(lag, max(n_steps, lag + 1), dtype=float)
    age = k * dt - (k - lag) * dt  # t − t_pub, as the receiver computes it
    stale = age > max_age + 1e-9
    if stale.all():
        return "ignore", 0
    if stale.any():
        return None, 0
    if mode == "discard":
        return "now", 0
    n = np.round(age / dt).astype(int)
    if n.min() != n.max():
        return None, 0
    return ("now", 0) if n[0] <= 0 else ("late", int(n[0]))


def _n_steps(sc: Scenario, duration: float | None) -> int:
    dur = sc.duration if duration is None else float(duration)
    return int(round(dur / sc.dt)) + 1


def bus_fields(
    sc: Scenario, aware: bool, bus: BusSpec | None, duration: float | None = None
) -> tuple[dict[str, Any] | None, str | None]:
    """(the layout's bus fields and the propagator's steps, ``None``) for a covered run, else
    (``None``, the reason in a few words)."""
    b = sc.bus if bus is None else bus
    if not aware:  # the ability-agnostic baseline never publishes
        return {"bus_lag": 0, "bus_lossy": False, "bus_use": "paper", "n": 0}, None
    N = _n_steps(sc, duration)
    lag = delivery_lag(sc.dt, b.delay, N)
    if lag is None:
        return None, f"a bus delay ({b.delay} s) within rounding of a step boundary"
    c = sc.controller
    if c.exchange in PREDICTING:
        return None, f"the {c.exchange!r} message exchange (Python engine only)"
    use, n = message_use(c.exchange, c.max_message_age, lag, sc.dt, N)
    if use is None:
        return None, "message ages at the max_message_age boundary"
    return {"bus_lag": lag, "bus_lossy": b.drop > 0.0, "bus_use": use, "n": n}, None


def bus_reason(
    sc: Scenario, aware: bool, bus: BusSpec | None, duration: float | None = None
) -> str | None:
    """Why the generated engine does not cover this run's bus (``None``: it does)."""
    return bus_fields(sc, aware, bus, duration)[1]


def fill_params(controllers: Any, n: int, dt: float, p_in: FloatArray, offset: int) -> None:
    """The propagators (E + dt A*)ⁿ B* (3, 3) row-major of every robot at ``offset`` in p."""
    for k, c in enumerate(controllers):
        late = LateMessages(c.config.exchange, c.reference.A_star, c.reference.B_star)
        p_in[offset + 9 * k : offset + 9 * (k + 1)] = late.propagator(n, dt).ravel()


class LinkInputs:
    """The keep flags (U_i >= p) of a lossy bus, per chunk of steps, from the run's bus."""

    def __init__(self, bus: Any, K: int) -> None:
        self.bus = bus
        self.K = K

    def fill(self, block: FloatArray, n: int) -> None:
        """The next n steps' flags into ``block`` (>= n, K·K), row-major (sender, receiver)."""
        U = self.bus.link_draws(n)
        block[:n] = (U >= self.bus.drop_probability).reshape(n, self.K * self.K)


__all__ = [
    "LinkInputs",
    "bus_fields",
    "bus_reason",
    "delivery_lag",
    "fill_params",
    "message_use",
]
