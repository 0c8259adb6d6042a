"""Build each robot's controller from a scenario (``[controller]`` and ``[team]`` tables).

The controller sees the *nominal* object only (``nominal_fraction`` × the true parameters), its
own grasp point and the team size (:class:`~da3c_opt.control.AdaptiveController`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control import AdaptiveConfig, AdaptiveController, ObjectParams, RBFConfig
from da3c_opt.control.adaptation import ADAPTATIONS, AdaptationLaw, GainBounds
from da3c_opt.control.message_age import EXCHANGES, MessagePolicy
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.scenario import ControllerSpec, Scenario


def nominal_params(sc: Scenario) -> ObjectParams:
    """The controllers' nominal object as :class:`~da3c_opt.control.ObjectParams`."""
    p = sc.nominal_object
    return ObjectParams(mass=p.mass, inertia=p.inertia, mu_l=p.mu_l, mu_r=p.mu_r)


def adaptive_config(
    sc: Scenario,
    aware: bool,
    saturation: str | None = None,
    delta: FloatArray | None = None,
) -> AdaptiveConfig:
    """The :class:`AdaptiveConfig` of the scenario's ``[controller]`` table.

    ``delta`` (f,) [N]: a constant safety margin δ (Appendix A); ``None``: δ follows the current
    limit, δ = ``team.delta_fraction`` · F_kmax (used with arm capabilities that change).
    """
    c = sc.controller
    rbf = None
    if c.rbf_centres is not None:
        rbf = RBFConfig(centres=c.rbf_centres, widths=c.rbf_width)
    return AdaptiveConfig(
        gamma_x=c.gamma_x,
        gamma_r=c.gamma_r,
        gamma_n=c.gamma_n,
        gamma_phi=c.gamma_phi,
        gamma_f=c.gamma_f,
        Q=np.diag(c.Q),
        mu=c.mu,
        delta=delta,
        delta_fraction=sc.team.delta_fraction,
        saturation=saturation or c.saturation,
        aware=aware,
        rbf=rbf,
        adaptation=adaptation_law(c),
        exchange=MessagePolicy(
            mode=c.exchange,
            max_age=c.max_message_age,
            hold=c.message_hold,
            hold_decay=c.message_hold_decay,
            rate_window=c.message_rate_window,
            rate_clip=c.message_rate_clip,
        ),
    )


def adaptation_law(c: ControllerSpec) -> AdaptationLaw:
    """The :class:`AdaptationLaw` of a ``[controller]`` table (name and overrides)."""
    changes = dict(c.adaptation_params)
    if "bounds" in changes:
        base = AdaptationLaw.named(c.adaptation).bounds or GainBounds()
        changes["bounds"] = dataclasses.replace(base, **dict(changes["bounds"]))
    return AdaptationLaw.named(c.adaptation, **changes)


def with_adaptation(sc: Scenario, adaptation: str | None, exchange: str | None) -> Scenario:
    """``sc`` with every controller's adaptation law (its named defaults) and message exchange
    replaced (None: kept).

    Raises:
        InvalidInputError: an unknown name (argument ``adaptation`` / ``exchange``).
    """
    c = sc.controller
    if adaptation is not None:
        if adaptation not in ADAPTATIONS:
            raise InvalidInputError("adaptation", f"one of {list(ADAPTATIONS)}", adaptation)
        c = dataclasses.replace(c, adaptation=adaptation, adaptation_params=())
    if exchange is not None:
        if exchange not in EXCHANGES:
            raise InvalidInputError("exchange", f"one of {list(EXCHANGES)}", exchange)
        c = dataclasses.replace(c, exchange=exchange)
    return sc if c is sc.controller else dataclasses.replace(sc, controller=c)


def make_controller(
    sc: Scenario,
    k: int,
    aware: bool,
    saturation: str | None,
    xdot0: FloatArray,
    delta: FloatArray | None,
) -> AdaptiveController:
    """Robot k's controller (its name, own grasp point, nominal object, team size)."""
    return AdaptiveController(
        name=sc.team.names[k],
        grasp=sc.team.grasp_points[k],
        nominal=nominal_params(sc),
        config=adaptive_config(sc, aware, saturation, delta),
        n_robots=sc.n_robots,
        xdot0=xdot0,
    )
