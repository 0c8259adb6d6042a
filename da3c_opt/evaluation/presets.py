"""Presets of the team experiments: ``paper`` (the paper's stated values only) and ``tuned``.

The paper (Yan, Stouraitis, Vijayakumar, RA-L 2021, Sec. V) gives the object (20 kg,
20 kg m², friction coefficient 0.2), the 80 % nominal values, F_t*, F_max = 1 N, δ = 10 % of
F_max and 500 Hz, but none of the adaptation gains Γ (``eqn:adaptive_law``), Q, µ or the RBF
layout. The presets live in the scenario files (``[presets.<name>.<section>]``, read and
validated by :func:`da3c_opt.team.scenario.load_scenario` into ``Scenario.presets``); every value
is marked ``"paper"`` (stated in the paper) or ``"ours"`` (our choice, with the reason):

* ``paper``: Γ = 1 for every gain the paper leaves open (the neutral SPD choice, not tuned), the
  friction coefficient read literally as the viscous µ_l = µ_r = 0.2 of
  ``eqn:target_dynamic_equation`` (``friction_model = "viscous"``), position feedback off.
* ``tuned``: the scenario file's own values (Γx = 1e5, Γr = 1e3, Γφ = 200, Γf = 50, friction
  proportional to the normal load, µ_l = c g m): chosen so the experiments' tests pass — see
  ``docs/evaluation.md`` for what the sensitivity sweep says about them.

Fields a preset does not list (Q, µ, the RBF grid, ...) stay as the scenario file has them.
``evaluation.path_feedback`` is not a scenario field: the CLI reads it with :func:`preset_value`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from da3c_opt.errors import InvalidInputError
from da3c_opt.team.scenario import PRESET_NAMES, PresetEntry

__all__ = ["PRESET_NAMES", "apply_preset", "preset_table", "preset_value", "scale_gains"]


def preset_table(sc: Any, name: str) -> dict[str, PresetEntry]:
    """The preset ``name`` of scenario ``sc``: ``"<section>.<field>"`` → :class:`PresetEntry`
    (value, ``"paper"`` | ``"ours"``, reason)."""
    if name not in PRESET_NAMES:
        raise InvalidInputError("preset", f"one of {PRESET_NAMES}", name)
    if name not in sc.presets:
        raise InvalidInputError(
            "preset", f"a preset the scenario file defines ([presets.{name}] in {sc.source})", name
        )
    return dict(sc.presets[name])


def apply_preset(sc: Any, name: str) -> Any:
    """A copy of scenario ``sc`` with the preset's ``controller.*`` and ``object.*`` fields."""
    table = preset_table(sc, name)
    ctrl = {k.split(".", 1)[1]: e.value for k, e in table.items() if k.startswith("controller.")}
    obj = {k.split(".", 1)[1]: e.value for k, e in table.items() if k.startswith("object.")}
    return dataclasses.replace(
        sc,
        controller=dataclasses.replace(sc.controller, **ctrl),
        object=dataclasses.replace(sc.object, **obj),
    )


def preset_value(sc: Any, name: str, field: str, default: Any = None) -> Any:
    """One value of a preset (e.g. ``preset_value(sc, "paper", "evaluation.path_feedback")``),
    ``default`` when the preset does not list the field."""
    table = preset_table(sc, name)
    return table[field].value if field in table else default


def scale_gains(sc: Any, scale: float) -> Any:
    """A copy of ``sc`` with Γx = Γr = Γφ = Γf = ``scale`` (Γn inert): the sweep's gain axis."""
    if not scale > 0.0:
        raise InvalidInputError("scale", "a positive gain scale", scale)
    c = dataclasses.replace(
        sc.controller, gamma_x=scale, gamma_r=scale, gamma_phi=scale, gamma_f=scale
    )
    return dataclasses.replace(sc, controller=c)
