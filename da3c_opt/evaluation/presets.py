"""Presets of the team experiments: ``paper`` (the paper's stated values only) and ``tuned``.

The paper (Yan, Stouraitis, Vijayakumar, RA-L 2021, Sec. V) gives the object (20 kg,
20 kg m², friction coefficient 0.2), the 80 % nominal values, F_t*, F_max = 1 N, δ = 10 % of
F_max and 500 Hz, but none of the adaptation gains Γ (``eqn:adaptive_law``), Q, µ or the RBF
layout. Each preset is a table of scenario fields; every value is marked ``"paper"`` (stated in
the paper) or ``"ours"`` (our choice, with the reason):

* ``paper``: Γ = 1 for every gain the paper leaves open (the neutral SPD choice, not tuned), the
  friction coefficient read literally as the viscous µ_l = µ_r = 0.2 of
  ``eqn:target_dynamic_equation`` (``friction_model = "viscous"``), position feedback off.
* ``tuned``: today's defaults of the scenario files (Γx = 1e5, Γr = 1e3, Γφ = 200, Γf = 50,
  friction proportional to the normal load, µ_l = c g m): chosen so the experiments' tests pass
  — see ``docs/evaluation.md`` for what the sensitivity sweep says about them.

Q = I, µ = 1 and the RBF grid are the same in both (ours: the paper gives none).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from da3c_opt.errors import InvalidInputError

PRESET_NAMES = ("paper", "tuned")

#: preset → field → (value, source, why). Fields: ``controller.<name>`` or ``object.<name>``.
PRESETS: dict[str, dict[str, tuple[Any, str, str]]] = {
    "paper": {
        "controller.gamma_x": (1.0, "ours", "the paper gives no Γ; 1 is the neutral choice"),
        "controller.gamma_r": (1.0, "ours", "as Γx"),
        "controller.gamma_n": (1.0, "ours", "as Γx (inert on the plane, N_cg = 0)"),
        "controller.gamma_phi": (1.0, "ours", "as Γx"),
        "controller.gamma_f": (1.0, "ours", "as Γx"),
        "object.friction_model": (
            "viscous",
            "paper",
            "F_f = −[µ_l v, µ_r ω] with the stated coefficient 0.2 read literally",
        ),
        "path_feedback": (0.0, "paper", "the paper tracks velocity only"),
    },
    "tuned": {
        "controller.gamma_x": (1e5, "ours", "its regressor ẋ_o ≈ 0.05 m/s is small"),
        "controller.gamma_r": (1e3, "ours", "raised until E4 recovered within 10 s"),
        "controller.gamma_n": (1.0, "ours", "inert on the plane (N_cg = 0)"),
        "controller.gamma_phi": (200.0, "ours", "raised with Γr"),
        "controller.gamma_f": (50.0, "ours", "raised with Γr"),
        "object.friction_model": (
            "load",
            "ours",
            "coefficient × normal load: µ_l = c g m = 39.2 N s/m for 20 kg",
        ),
        "path_feedback": (0.0, "ours", "off by default (beyond the paper)"),
    },
}

#: fields the same in both presets (documentation only: they stay as the scenario file has them)
SHARED: dict[str, tuple[Any, str, str]] = {
    "object.mass": (20.0, "paper", "E2–E4"),
    "object.inertia": (20.0, "paper", "about z"),
    "object.friction": (0.2, "paper", "'sliding friction coefficient'"),
    "nominal.fraction": (0.8, "paper", "controllers start with 80 % of the values"),
    "team.delta_fraction": (0.1, "paper", "δ = 10 % of F_max"),
    "simulation.dt": (0.002, "paper", "500 Hz"),
    "controller.Q": ([1.0, 1.0, 1.0], "ours", "any SPD Q is allowed; I"),
    "controller.mu": (1.0, "ours", "µ of the µ-modification; the paper gives none"),
    "controller.rbf_centres": ("3×3 grid, ±0.5 m/s", "ours", "the paper gives no RBF layout"),
}


def preset_table(name: str) -> dict[str, tuple[Any, str, str]]:
    """The preset's fields → (value, "paper" | "ours", reason)."""
    if name not in PRESETS:
        raise InvalidInputError("preset", f"one of {PRESET_NAMES}", name)
    return dict(PRESETS[name])


def apply_preset(sc: Any, name: str) -> Any:
    """A copy of scenario ``sc`` with the preset's controller gains and friction model.

    ``path_feedback`` is not a scenario field: read it with :func:`preset_value`.
    """
    table = preset_table(name)
    ctrl = {k.split(".", 1)[1]: v[0] for k, v in table.items() if k.startswith("controller.")}
    obj = {k.split(".", 1)[1]: v[0] for k, v in table.items() if k.startswith("object.")}
    return dataclasses.replace(
        sc,
        controller=dataclasses.replace(sc.controller, **ctrl),
        object=dataclasses.replace(sc.object, **obj),
    )


def preset_value(name: str, field: str) -> Any:
    """One value of a preset (e.g. ``preset_value("paper", "path_feedback")``)."""
    table = preset_table(name)
    if field not in table:
        raise InvalidInputError("field", f"one of {sorted(table)}", field)
    return table[field][0]


def scale_gains(sc: Any, scale: float) -> Any:
    """A copy of ``sc`` with Γx = Γr = Γφ = Γf = ``scale`` (Γn inert): the sweep's gain axis."""
    if not scale > 0.0:
        raise InvalidInputError("scale", "a positive gain scale", scale)
    c = dataclasses.replace(
        sc.controller, gamma_x=scale, gamma_r=scale, gamma_phi=scale, gamma_f=scale
    )
    return dataclasses.replace(sc, controller=c)
