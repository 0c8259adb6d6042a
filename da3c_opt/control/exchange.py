"""One synchronous team step with the bus in the loop (two phases, no artificial delay).

Every robot's output at t depends only on its own state and measurements, while the bus
messages only enter the *update* of its reference model. So a team step can be exact:

1. every controller computes its output at t (:meth:`AdaptiveController.compute`);
2. the deficiency messages of step 1 are published;
3. every controller receives what the bus delivers at t and advances by dt.

With a zero-delay, loss-free bus every robot then integrates the same Σ_k K_fkᵀ ΔF_k at t and
the copies of the modified reference stay identical; a bus ``delay`` or ``drop_probability``
acts on top of that. Calling :meth:`AdaptiveController.step` robot after robot instead gives
each robot the others' messages one step late or not, depending on the calling order.
"""

from __future__ import annotations

from collections.abc import Sequence

from da3c_opt.control.adaptive import AdaptiveController, ControlOutput, Observation
from da3c_opt.control.bus import CommunicationBus
from da3c_opt.errors import InvalidInputError


def step_team(
    controllers: Sequence[AdaptiveController],
    observations: Sequence[Observation],
    bus: CommunicationBus,
    dt: float,
) -> tuple[ControlOutput, ...]:
    """Advance a team by one control period dt [s] (module docstring).

    Args:
        controllers: the robots' controllers (each keeps only its own state).
        observations: one per controller, at the same t; their ``messages`` are ignored (the
            bus delivers them).
        bus: the communication bus.
        dt: control period [s].

    Returns:
        Each robot's output at t, in order.
    """
    if len(controllers) != len(observations):
        raise InvalidInputError(
            "observations",
            f"one observation per controller ({len(controllers)}), got {len(observations)}",
        )
    outs = tuple(c.compute(o, dt) for c, o in zip(controllers, observations, strict=True))
    for out in outs:
        if out.message is not None:
            bus.publish(out.message)
    for c, o, out in zip(controllers, observations, outs, strict=True):
        c.advance(out, bus.deliver(o.t, c.name), dt)
    return outs


__all__ = ["step_team"]
