"""E5's per-axis capability F_kmax of every robot of the team in one CasADi SX function.

The symbolic twin of :meth:`da3c_opt.bullet.stack.RobotStack.capability` (Appendix A, F_kmax
with the dynamics bias, ``eqn:dynamics_constraint``), per robot k with base yaw
R = [[c, −s, 0], [s, c, 0], [0, 0, 1]] and torque limits lo < hi (``torque_bounds``):

    J_w = (R J(q)[:3])[:2]                 (kinematics.build_chain, world-aligned x, y rows)
    b = H(q) q̈_d + C(q, q̇) q̇ + G(q)       (dynamics.bias_function, symbolic RNEA)
    a_i = |J_w,0i| + |J_w,1i|,  s_i = min(hi_i − b_i, b_i − lo_i)     (``_max_box``, cube aspect)
    t = min_i s_i / a_i over the joints with a_i > 1e-300 s_i
    F_kmax = max(min(t, f_max), (1 + 1e-6) δ) on both axes, with t = 0 when some s_i < 0 (the
    bias beyond the limits) or no a_i counts (J = 0): where ``max_box`` raises and the stack
    has no capability left; the floor at the controller's smallest limit is the stack's.

Layout: one input vector, per robot (q (n), q̇ (n), q̈_d (n)) in team order; one output vector,
per robot F_kmax (2) [N].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca

#: the capability a robot has when ``max_box`` fails (before the stack's floor) [N]
NO_CAPABILITY = 0.0
#: the floor's factor on δ: the controller needs F_max > δ (``RobotStack.capability``)
FLOOR_FACTOR = 1.0 + 1e-6


@dataclass(frozen=True)
class RobotCapability:
    """One robot's constants of the capability function (hashable: the compile-cache key).

    Attributes:
        robot: built-in robot name.
        yaw_c, yaw_s: cos, sin of the base yaw.
        tau_lo, tau_hi: (n,) torque limits [N m].
        f_max: the force cap [N].
        delta: the controller's deficiency margin δ [N] (the floor is (1 + 1e-6) δ).
    """

    robot: str
    yaw_c: float
    yaw_s: float
    tau_lo: tuple[float, ...]
    tau_hi: tuple[float, ...]
    f_max: float
    delta: float


def _robot_capability(rc: RobotCapability, q: Any, dq: Any, ddq: Any) -> list[Any]:
    """[F_kmax,x, F_kmax,y] of one robot (module docstring)."""
    from da3c_opt.symbolic.e5_step import robot_symbols

    chain, bias = robot_symbols(rc.robot)
    J = ca.Function("jacobian_xyz", [chain.q], [chain.jacobian[:3, :]])(q)
    b = bias(q, dq, ddq)
    c, s = rc.yaw_c, rc.yaw_s
    t: Any = ca.inf
    infeasible: Any = ca.SX(0.0)
    for i in range(len(rc.tau_lo)):
        a_i = ca.fabs(c * J[0, i] + (-s) * J[1, i] + 0.0 * J[2, i])
        a_i = a_i + ca.fabs(s * J[0, i] + c * J[1, i] + 0.0 * J[2, i])
        slack = ca.fmin(rc.tau_hi[i] - b[i], b[i] - rc.tau_lo[i])
        infeasible = ca.logic_or(infeasible, slack < 0.0)
        t = ca.fmin(t, ca.if_else(a_i > 1e-300 * slack, slack / a_i, ca.inf))
    failed = ca.logic_or(infeasible, t == ca.inf)
    hw = ca.if_else(failed, NO_CAPABILITY, t)
    f = ca.fmax(ca.fmin(hw, rc.f_max), FLOOR_FACTOR * rc.delta)
    return [f, f]


@cache
def capability_function(team: tuple[RobotCapability, ...]) -> tuple[Any, tuple[int, ...]]:
    """(CasADi function ``u -> F`` of the team's capabilities (module docstring), the joint
    counts n_k), interpreted; :func:`compiled_capability_function` compiles it."""
    from da3c_opt.robots import load

    ns = tuple(load(rc.robot).n for rc in team)
    u = ca.SX.sym("u", 3 * sum(ns))
    outs: list[Any] = []
    o = 0
    for rc, n in zip(team, ns, strict=True):
        outs += _robot_capability(rc, u[o : o + n], u[o + n : o + 2 * n], u[o + 2 * n : o + 3 * n])
        o += 3 * n
    f = ca.Function("da3c_e5_capability", [u], [ca.densify(ca.vertcat(*outs))], ["u"], ["F"])
    return f, ns


def compiled_capability_function(team: tuple[RobotCapability, ...]) -> tuple[Any, tuple[int, ...]]:
    """:func:`capability_function` compiled to C (:func:`~da3c_opt.symbolic.codegen.
    compile_function`, cached by the source's hash)."""
    from da3c_opt.symbolic.codegen import compile_function

    f, ns = capability_function(team)
    return compile_function(f), ns


__all__ = [
    "NO_CAPABILITY",
    "RobotCapability",
    "capability_function",
    "compiled_capability_function",
]
