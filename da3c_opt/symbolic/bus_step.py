"""The lossy and delayed deficiency bus inside the generated team step (CasADi SX).

Expresses, for :mod:`da3c_opt.symbolic.team_step`, what :class:`da3c_opt.control.bus.
CommunicationBus` and :mod:`da3c_opt.control.message_age` do between the two phases of a team
step (:func:`da3c_opt.control.exchange.step_team`), for a bus whose delivery delay is a constant
number L of control steps (``TeamStepLayout.bus_lag``; the Python side checks that the bus's
rounding rule t_pub + delay <= t + 1e-9 gives the same L for every step of the run):

* the messages of step i (sender s: published iff s is on and saturated, wrench w_s =
  K_f,s⁺ᵀ ΔF_s) reach receiver r at step i + L (same step when L = 0), unless the link is lost;
* a lossy bus (``bus_lossy``) gets one per-step input block keep (K, K), row-major,
  keep[s, r] = 1 iff U_i[s, r] >= p for the bus's loss draws U_i of the publication step
  (:meth:`~da3c_opt.control.bus.CommunicationBus.link_draws`); the delay line carries each
  message's per-receiver fate;
* the delay line (state, after the robots' states) holds L slots, slot j the messages published
  j + 1 steps ago: per sender w_s (3) and its delivery flags (K per receiver when lossy, else 1).
  The step function sees only the slot it delivers (:func:`line_view`) and returns its fresh
  messages in that place; the chunk shifts the other L − 1 slots as one block
  (:func:`line_advance`), so the step's expression and C do not grow with L;
* how a delivered message enters receiver r's copy of the modified reference model
  (``eqn:modified reference model``), ``bus_use`` (constant over the run, decided in Python from
  the message age L dt and the receiver's :class:`~da3c_opt.control.message_age.MessagePolicy`):
  ``"paper"`` — added to the input u in message (sender) order; ``"now"`` — summed first, the sum
  added to u (``discard``, or ``compensate`` of an age that rounds to 0 steps); ``"late"`` — the
  increment dt M_r w with M_r = (E + dt A*)ᴸ B* (a parameter, computed in Python by
  :class:`~da3c_opt.control.message_age.LateMessages`) summed and added to the reference state
  after the Euler step (``compensate``); ``"ignore"`` — not used (older than ``max_age``).

Missing messages are zeros in the sums (x + 0 = x exactly), so the arithmetic matches the Python
path's "skip" branches.

What a robust adaptation law may need is returned per receiver (:class:`BusExchange`):
``late[r]`` — 1 iff a message older than dt/2 was delivered to r this step (the condition under
which :meth:`AdaptiveController.advance` calls ``GainUpdater.saw_late``); ``age[r]`` — the
largest age [s] of the messages delivered to r this step (0 if none; L dt on this bus);
``received[r]`` — how many messages r received this step (whatever ``bus_use`` does with them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

D = 3  # planar state dimension (as team_step.D)

#: how delivered messages enter the receiver's reference (module docstring)
USES = ("paper", "now", "late", "ignore")


def _flags_per_sender(layout: Any) -> int:
    return layout.n_robots if layout.bus_lossy else 1


def bus_state_size(layout: Any) -> int:
    """Entries of the delay line in the state (0 without delay)."""
    return layout.bus_lag * layout.n_robots * (D + _flags_per_sender(layout))


def bus_view_size(layout: Any) -> int:
    """Entries of the delay line in the step function's state: the one slot delivered in the
    step (:func:`line_view`; 0 without delay)."""
    return layout.n_robots * (D + _flags_per_sender(layout)) if layout.bus_lag > 0 else 0


def line_view(layout: Any, x: Any, xo: int) -> Any:
    """The step function's state from the chunk's state ``x`` (CasADi, the delay line of L
    slots at ``x[xo]``, newest first): the line replaced by its oldest slot, the one delivered
    in this step. The step sees one slot whatever L, so its expression (and the C compiled
    from it) does not grow with the delay; the chunk moves the line as a block
    (:func:`line_advance`)."""
    L = layout.bus_lag
    if L == 0:
        return x
    per = bus_view_size(layout)
    return ca.vertcat(x[:xo], x[xo + (L - 1) * per : xo + L * per], x[xo + L * per :])


def line_advance(layout: Any, x: Any, x_step: Any, xo: int) -> Any:
    """The chunk's next state: the step function's next state ``x_step`` (whose line slot is
    the step's fresh messages) with the line's L − 1 newest slots of ``x`` after that slot."""
    L = layout.bus_lag
    if L == 0:
        return x_step
    per = bus_view_size(layout)
    return ca.vertcat(x_step[: xo + per], x[xo : xo + (L - 1) * per], x_step[xo + per :])


def bus_input_size(layout: Any) -> int:
    """Per-step input entries of the bus (the keep flags of a lossy bus)."""
    return layout.n_robots * layout.n_robots if layout.bus_lossy else 0


def bus_param_size(layout: Any) -> int:
    """Parameter entries of the bus (the propagators M_r (3, 3) row-major of ``"late"``)."""
    return layout.n_robots * D * D if layout.bus_use == "late" else 0


def bus_active(layout: Any) -> bool:
    """Whether the step needs this module (else the lossless zero-delay exchange of
    :func:`da3c_opt.symbolic.team_step.build_step` is the same)."""
    return bool(layout.aware) and (
        layout.bus_lag > 0 or layout.bus_lossy or layout.bus_use != "paper"
    )


@dataclass
class BusExchange:
    """One step of the bus: per receiver r the reference input u_r (3,), the state increment of
    late-entered messages (3,) or None, the exposed ``late``, ``age`` [s], ``received``
    (module docstring), and the next delay line (flat list)."""

    u: list[list[Any]]
    increment: list[list[Any] | None]
    late: list[Any]
    age: list[Any]
    received: list[Any]
    line_next: list[Any]


def _sum(values: Sequence[Any]) -> Any:
    acc = values[0]
    for v in values[1:]:
        acc = acc + v
    return acc


def _arriving(layout: Any, x: Any, xo: int) -> list[list[Any]]:
    """Per sender, the slot of the delay line delivered in this step (the step's view of the
    line at x[xo], :func:`line_view`): the messages published L steps ago (wrench (3), then the
    delivery flags); L >= 1."""
    per = D + _flags_per_sender(layout)
    return [[x[xo + s * per + i] for i in range(per)] for s in range(layout.n_robots)]


def _present(layout: Any, arriving: list[list[Any]], r: int) -> tuple[list[int], list[Any]]:
    """(the other senders, whether each one's arriving message reaches receiver r)."""
    others = [s for s in range(layout.n_robots) if s != r]
    return others, [arriving[s][D + (r if layout.bus_lossy else 0)] for s in others]


def _received(layout: Any, present: list[Any]) -> tuple[Any, Any]:
    """(how many messages arrive, 1 iff one of them is older than dt / 2, i.e. L >= 1)."""
    zero = ca.SX(0.0)
    got = _sum([ca.if_else(m, 1.0, 0.0) for m in present]) if present else zero
    return got, (ca.if_else(got > 0, 1.0, 0.0) if layout.bus_lag > 0 else zero)


def delivered_ages(layout: Any, x: Any, p: Any, xo: int) -> list[Any]:
    """Per receiver, the largest age [s] of the messages the bus delivers in this step (L dt,
    or 0 if none; None on a bus without delay): the ``age`` of :class:`BusExchange`, from the
    delay line (state x from x[xo]) alone, so it is known before the robots' gain updates
    (the leak window of :func:`da3c_opt.symbolic.adaptation_step.leak_state`)."""
    K, L = layout.n_robots, layout.bus_lag
    if L == 0:
        return [None] * K
    arriving = _arriving(layout, x, xo)
    return [_received(layout, _present(layout, arriving, r)[1])[1] * (L * p[0]) for r in range(K)]


def exchange_step(
    layout: Any,
    robots: Sequence[dict[str, Any]],
    F_ref: Sequence[Any],
    x: Any,
    u: Any,
    p: Any,
    offsets: tuple[int, int, int],
) -> BusExchange:
    """The bus between the two phases of one step (module docstring).

    Args:
        layout: the :class:`~da3c_opt.symbolic.team_step.TeamStepLayout`.
        robots: per robot the terms of ``team_step._robot_step`` (``on``, ``sat``, ``own``).
        F_ref: F_t* (3,) of the step (N_cg = 0, planar).
        x, u, p: the step's state, per-step input and parameters.
        offsets: where the delay line starts in x, the keep flags in u, the propagators in p.
    """
    K, L = layout.n_robots, layout.bus_lag
    xo, uo, po = offsets
    dt = p[0]
    zero = ca.SX(0.0)
    sent = [ca.logic_and(r["on"], r["sat"]) for r in robots]
    if layout.bus_lossy:
        keep = [[u[uo + s * K + r] for r in range(K)] for s in range(K)]
        fresh_flags = [[ca.logic_and(sent[s], keep[s][r]) for r in range(K)] for s in range(K)]
    else:
        fresh_flags = [[sent[s]] for s in range(K)]
    fresh = [[*robots[s]["own"], *fresh_flags[s]] for s in range(K)]
    if L == 0:
        arriving = fresh
        line_next: list[Any] = []
    else:
        arriving = _arriving(layout, x, xo)
        line_next = [v for s in range(K) for v in fresh[s]]  # the chunk shifts the rest
    out = BusExchange([], [], [], [], [], line_next)
    ages = delivered_ages(layout, x, p, xo)  # the ages the gain updates read (build_step)
    for r in range(K):
        base = [F_ref[i] + robots[r]["own"][i] for i in range(D)]
        others, present = _present(layout, arriving, r)
        wrench = [
            [ca.if_else(m, arriving[s][i], zero) for i in range(D)]
            for m, s in zip(present, others, strict=True)
        ]
        inc = None
        ur = base
        if layout.bus_use == "paper":
            for w in wrench:
                ur = [ur[i] + w[i] for i in range(D)]
        elif layout.bus_use == "now" and wrench:
            acc = [_sum([w[i] for w in wrench]) for i in range(D)]
            ur = [base[i] + acc[i] for i in range(D)]
        elif layout.bus_use == "late" and wrench:
            M = ca.reshape(p[po + r * D * D : po + (r + 1) * D * D], D, D).T
            incs = []
            for w in wrench:
                Mw = [_sum([M[i, j] * w[j] for j in range(D)]) for i in range(D)]
                incs.append([dt * v for v in Mw])
            inc = [_sum([v[i] for v in incs]) for i in range(D)]
        out.u.append(ur)
        out.increment.append(inc)
        got, late = _received(layout, present)
        out.received.append(got)
        out.late.append(late)
        out.age.append(zero if ages[r] is None else ages[r])
    return out


__all__ = [
    "USES",
    "BusExchange",
    "bus_active",
    "delivered_ages",
    "bus_input_size",
    "bus_param_size",
    "bus_state_size",
    "bus_view_size",
    "exchange_step",
    "line_advance",
    "line_view",
]
