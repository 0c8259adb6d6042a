"""Build each robot's controller from a scenario (``[controller]`` and ``[team]`` tables).

The controller sees the *nominal* object only (``nominal_fraction`` × the true parameters), its
own grasp point and the team size (:class:`~da3c_opt.control.AdaptiveController`).
"""

from __future__ import annotations

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control import AdaptiveConfig, AdaptiveController, ObjectParams, RBFConfig
from da3c_opt.team.scenario import Scenario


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
    )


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
