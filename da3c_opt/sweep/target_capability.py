"""Sweep target ``capability``: directional maximum force of a built-in robot at a random state.

One run draws, from its seed, a configuration q (a convex combination of the home configuration
and a point uniform within the joint limits: q = q_home + q_spread · (q_rand − q_home)), joint
velocities q̇ ~ U(−1, 1) · velocity_scale [rad/s] and accelerations q̈ ~ U(−1, 1) ·
accel_scale [rad/s²] (all three always drawn, in this order, so the stream does not depend on
the parameter values). The bias is the robot's H q̈ + C q̇ + G plus the static weight of a
payload held at the end effector, J_vᵀ (0, 0, payload · g), and the torque limits are
tau_scale · τmax. It then solves

- the directional maximum force along d (paper ``eq:maximum_force``, with
  ``eqn:dynamics_constraint`` and ``eqn:direction_constraint``) with the chosen backend, and
- the largest centred cube inside the force polytope (the per-axis F_kmax of Appendix A,
  :func:`da3c_opt.capability.max_box`).

Direction: d = (cos el cos az, cos el sin az, sin el) restricted to the robot's task rows; for
the planar arms (rows x, y) the elevation is not used and d = (cos az, sin az).

A state whose bias already exceeds the limits (e.g. a large accel_scale) fails the run with the
:class:`~da3c_opt.errors.InfeasibleError` message; the sweep records it and goes on.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError
from da3c_opt.robots.builtin import builtin_names
from da3c_opt.sweep.targets import Param, SweepTarget, register_target

GRAVITY = 9.81  # [m/s²]


def run_capability(config: dict[str, Any], seed: int) -> dict[str, float]:
    """One capability run (see the module docstring); metrics in N and joint indices."""
    from da3c_opt.capability import max_box, max_force_along
    from da3c_opt.robots import load

    robot = load(config["robot"])
    n = robot.n
    rng = np.random.default_rng(seed)
    q_rand = robot.random_configuration(rng)
    dq_unit = rng.uniform(-1.0, 1.0, n)
    ddq_unit = rng.uniform(-1.0, 1.0, n)
    q = robot.q_home + config["q_spread"] * (q_rand - robot.q_home)
    dq = config["velocity_scale"] * dq_unit
    ddq = config["accel_scale"] * ddq_unit
    tau_max = config["tau_scale"] * robot.tau_max
    rows = robot.task_rows
    J = robot.task_jacobian(q, rows)
    bias = robot.bias_torque(q, dq, ddq)
    if config["payload"] > 0.0:
        Jv = robot.jacobian(q)[:3]
        bias = bias + Jv.T @ np.array([0.0, 0.0, config["payload"] * GRAVITY])
    az, el = config["direction_azimuth"], config["direction_elevation"]
    if tuple(rows) == (0, 1):
        direction = np.array([math.cos(az), math.sin(az)])
    else:
        d3 = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        d6 = np.concatenate([d3, np.zeros(3)])
        direction = d6[list(rows)]
        if float(np.linalg.norm(direction)) < 1e-9:
            raise InvalidInputError(
                "direction_azimuth/direction_elevation",
                f"a direction with a component in the task rows {rows}",
                (az, el),
            )
    res = max_force_along(
        J,
        tau_max,
        direction,
        bias,
        backend=config["backend"],
        two_sided=config["two_sided"],
    )
    box = max_box(J, tau_max, bias)
    return {
        "magnitude": float(res.magnitude),
        "limiting_joint": float(-1 if res.limiting_joint is None else res.limiting_joint),
        "box_half_width": float(box.scale),
        "box_limiting_joint": float(box.limiting_joint),
        "bias_ratio": float(np.max(np.abs(bias) / tau_max)),
    }


CAPABILITY = register_target(
    SweepTarget(
        name="capability",
        description="directional maximum force and F_kmax box of a built-in robot at a random "
        "configuration and motion (eq:maximum_force, Appendix A)",
        defaults={
            "robot": "planar4_a",
            "tau_scale": 1.0,
            "payload": 0.0,
            "q_spread": 1.0,
            "velocity_scale": 0.0,
            "accel_scale": 0.0,
            "direction_azimuth": 0.0,
            "direction_elevation": 0.0,
            "two_sided": False,
            "backend": "closed_form",
        },
        parameters={
            "robot": Param(str, choices=tuple(builtin_names()), doc="built-in robot"),
            "tau_scale": Param(float, low=0.0, low_open=True, doc="torque limits × this"),
            "payload": Param(float, low=0.0, unit="kg", doc="static payload at the end effector"),
            "q_spread": Param(float, low=0.0, high=1.0, doc="0 = home, 1 = uniform in limits"),
            "velocity_scale": Param(float, low=0.0, unit="rad/s", doc="|q̇_i| <= this"),
            "accel_scale": Param(float, low=0.0, unit="rad/s²", doc="|q̈_i| <= this"),
            "direction_azimuth": Param(float, unit="rad", doc="task direction, about z"),
            "direction_elevation": Param(
                float, low=-math.pi / 2, high=math.pi / 2, unit="rad", doc="above the x-y plane"
            ),
            "two_sided": Param(bool, doc="allow the force against the direction"),
            "backend": Param(
                str, choices=("closed_form", "cvxpy", "casadi"), doc="capability backend"
            ),
        },
        metrics=(
            "magnitude",
            "limiting_joint",
            "box_half_width",
            "box_limiting_joint",
            "bias_ratio",
        ),
        run=run_capability,
        metric_units={"magnitude": "N", "box_half_width": "N"},
    )
)
