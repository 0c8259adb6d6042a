"""Ability-agnostic baseline (the paper's comparison, after Culbertson et al. 2018).

The same adaptive controller as DA3C, but without any knowledge of its limits in the loop: no
µ-modification, no deficiency feedback into the reference model, no messages. Its nominal output
F_k is clipped to the limits (per axis to ±F_max, or projected onto the force polytope) because
a real robot cannot apply more, and the gains keep adapting against the unmodified reference.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from da3c_opt.control.adaptive import AdaptiveConfig, AdaptiveController


def agnostic_config(config: AdaptiveConfig) -> AdaptiveConfig:
    """``config`` with ``aware=False``."""
    return replace(config, aware=False)


class AgnosticController(AdaptiveController):
    """:class:`AdaptiveController` forced to ``aware=False`` (same arguments)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """The arguments of :class:`AdaptiveController`; its ``config`` gets ``aware=False``."""
        if "config" in kwargs:
            kwargs["config"] = agnostic_config(kwargs["config"])
        elif len(args) > 3:
            args = (*args[:3], agnostic_config(args[3]), *args[4:])
        super().__init__(*args, **kwargs)


__all__ = ["AgnosticController", "agnostic_config"]
