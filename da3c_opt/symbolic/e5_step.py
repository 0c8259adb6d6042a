"""The motion laws of E5's robots in one CasADi SX function per team (compiled once, cached).

The symbolic twin of the motion half of :meth:`da3c_opt.bullet.stack.RobotStack.step`, for every
robot of the team in one call: given what the robot read and what its DA3C controller decided
this step, each robot's joint command.

*Arm (computed torque)*, the operations of ``RobotStack._torque_step`` and
``ComputedTorqueController._command`` (base frame, yaw R = [[c, −s], [s, c]], base b):

    J_d, x_d = J(q_d)[:3], x_ee(q_d)                                   (kinematics.build_chain)
    v = (ẋr₀ − ω_z r_y, ẋr₁ + ω_z r_x),  e = p_g − b                     (grasp point)
    ẋ = Rᵀ v + k (Rᵀ e − x_d)                                           (IK pull, ``ik_gain``)
    J⁺ = J_dᵀ (J_d J_dᵀ + λ² I)⁻¹,  λ = 1e-3                           (linalg.damped_pinv)
    q̇_N ← q̇_N + (q̇_N* − q̇_N) / P                                       (blend, P steps)
    q̇_new = J⁺ (ẋ − J_d q̇_N) + q̇_N,  q̈_d = (q̇_new − q̇_d) / dt
    a = q̈_d + K_p (q_d − q) + K_v (q̇_d − q̇)
    τ = RNEA(q, q̇, a) + J(q)[:3]ᵀ Rᵀ F         (``eqn:manipulator dynamics``, symbolic.dynamics)
    q_d ← q_d + dt q̇_new,  q̇_d ← q̇_new

*Admittance robot*, the operations of ``AdmittanceController._step`` (rows x, y, z; null-space
pull k_r (q_rest − q_cmd)):

    v_a ← v_a + dt ((Rᵀ F − Rᵀ F_meas) − D v_a) / M,  v_cmd = Rᵀ v_g + v_a
    x_cmd ← x_cmd + dt v_cmd,  J, x = J(q_cmd)[:3], x_ee(q_cmd)
    q̇ = J⁺ (v_cmd + k_ik (x_cmd − x) − J s) + s,  s = k_r (q_rest − q_cmd),  q_cmd ← q_cmd + dt q̇

and, for both, the torque ratio max_i |τ_i| / τmax_i (the admittance robot: of the torques
PyBullet applied) and the joint error max_j |q_target,j − q_j| (q_target = q_d or q_cmd before
the update), with NaN probes (sums) so that the caller reports NaN where NumPy would.

Layout (:class:`MotionLayout`): one input vector (per robot its block, in team order) and one
output vector; the state a robot carries from step to step is a contiguous run in both, so the
caller copies it back with one slice per robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from da3c_opt.errors import InvalidInputError

#: λ of the arms' damped pseudo-inverse (``RobotStack._torque_step``) [m]
ARM_IK_DAMPING = 1e-3


@dataclass(frozen=True)
class RobotMotion:
    """One robot's constants of the motion function (hashable: the compile-cache key).

    Attributes:
        robot: built-in robot name; control: ``"torque"`` or ``"admittance"``.
        yaw_c, yaw_s: cos, sin of the base yaw; base: (3,) base position [m].
        tau_max: (n,) torque limits [N m].
        gains: torque: (K_p (n), K_v (n), ik_gain, blend period P [steps]); admittance:
            (M, D, k_ik, λ, k_r) and q_rest (n).
        dt: control step [s].
    """

    robot: str
    control: str
    yaw_c: float
    yaw_s: float
    base: tuple[float, ...]
    tau_max: tuple[float, ...]
    gains: tuple[float, ...]
    dt: float


# per robot: (input blocks, output blocks), each (name, size); "state" blocks are carried over
def _blocks(control: str, n: int) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    if control == "torque":
        state = [("q_d", n), ("dq_d", n), ("ddq_d", n), ("dq_null", n)]
        ins = [("q", n), ("dq", n), *state, ("dq_null_target", n), ("F", 2), ("p_g", 3)]
        ins += [("xdot_ref", 3), ("r_g", 2)]
        outs = [*state, ("tau", n), ("ratio", 1), ("joint_error", 1), ("probe", 2)]
    else:
        state = [("v_a", 3), ("x_cmd", 3), ("q_cmd", n)]
        ins = [("q", n), ("tau_applied", n), *state, ("F", 2), ("F_meas", 3), ("v_g", 3)]
        outs = [*state, ("dq_cmd", n), ("ratio", 1), ("joint_error", 1), ("probe", 2)]
    return ins, outs


@dataclass(frozen=True)
class MotionLayout:
    """Offsets of every robot's blocks: ``inputs[k][name]`` and ``outputs[k][name]`` are
    slices of the input and output vectors; ``state_in[k]``, ``state_out[k]`` the slices of
    robot k's carried state; ``n_in``, ``n_out`` the vector sizes."""

    inputs: tuple[dict[str, slice], ...]
    outputs: tuple[dict[str, slice], ...]
    state_in: tuple[slice, ...]
    state_out: tuple[slice, ...]
    n_in: int
    n_out: int


def _offsets(blocks: list[tuple[str, int]], start: int) -> tuple[dict[str, slice], int]:
    out = {}
    for name, size in blocks:
        out[name] = slice(start, start + size)
        start += size
    return out, start


def layout(team: tuple[RobotMotion, ...]) -> MotionLayout:
    """The :class:`MotionLayout` of ``team``."""
    from da3c_opt.robots import load

    ins, outs, s_in, s_out = [], [], [], []
    a = b = 0
    for rm in team:
        n = load(rm.robot).n
        bi, bo = _blocks(rm.control, n)
        di, a = _offsets(bi, a)
        do, b = _offsets(bo, b)
        first = "q_d" if rm.control == "torque" else "v_a"
        last = "dq_null" if rm.control == "torque" else "q_cmd"
        s_in.append(slice(di[first].start, di[last].stop))
        s_out.append(slice(do[first].start, do[last].stop))
        ins.append(di)
        outs.append(do)
    return MotionLayout(tuple(ins), tuple(outs), tuple(s_in), tuple(s_out), a, b)


def _inv3_sym(G: Any, shift: float) -> Any:
    """(G + shift I)⁻¹ of a 3×3 SX matrix by the adjugate (the formula of ``linalg._inv3``)."""
    a0, a1, a2 = G[0, 0] + shift, G[0, 1], G[0, 2]
    b0, b1, b2 = G[1, 0], G[1, 1] + shift, G[1, 2]
    c0, c1, c2 = G[2, 0], G[2, 1], G[2, 2] + shift
    bc = (b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0)
    cr = (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0)
    ab = (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
    det = a0 * bc[0] + a1 * bc[1] + a2 * bc[2]
    return (
        ca.vertcat(
            ca.horzcat(bc[0], cr[0], ab[0]),
            ca.horzcat(bc[1], cr[1], ab[1]),
            ca.horzcat(bc[2], cr[2], ab[2]),
        )
        / det
    )


def _damped_pinv_sym(J: Any, lam: float) -> Any:
    """J (3, n) → Jᵀ (J Jᵀ + λ² I)⁻¹ (n, 3) (``linalg.damped_pinv``, λ > 0)."""
    return J.T @ _inv3_sym(J @ J.T, lam * lam)


def _fmax_all(xs: list[Any]) -> Any:
    out = xs[0]
    for x in xs[1:]:
        out = ca.fmax(out, x)
    return out


def _ratio_error(tau: Any, tau_max: tuple[float, ...], q_target: Any, q: Any) -> list[Any]:
    """[max |τ_i|/τmax_i, max |q_target − q|, Σ τ, Σ (q_target − q)] (the sums: NaN probes)."""
    n = len(tau_max)
    diff = q_target - q
    return [
        _fmax_all([ca.fabs(tau[j]) / tau_max[j] for j in range(n)]),
        _fmax_all([ca.fabs(diff[j]) for j in range(n)]),
        ca.sum1(tau),
        ca.sum1(diff),
    ]


def _rot_t(c: float, s: float, x: Any, y: Any) -> tuple[Any, Any]:
    """Rᵀ (x, y) for the yaw R = [[c, −s], [s, c]]."""
    return c * x + s * y, c * y - s * x


def _arm(rm: RobotMotion, u: dict[str, Any], chain: Any, rnea: Any) -> list[Any]:
    from da3c_opt.robots import load

    n = load(rm.robot).n
    kp, kv = ca.DM(rm.gains[:n]), ca.DM(rm.gains[n : 2 * n])
    k, period = rm.gains[2 * n], rm.gains[2 * n + 1]
    c, s, dt = rm.yaw_c, rm.yaw_s, rm.dt
    fk = ca.Function("fk", [chain.q], [chain.position, chain.jacobian[:3, :]])
    x_d, J_d = fk(u["q_d"])
    _, J_q = fk(u["q"])
    xr = u["xdot_ref"]
    rx, ry = u["r_g"][0], u["r_g"][1]
    vx, vy = xr[0] - xr[2] * ry, xr[1] + xr[2] * rx
    e = u["p_g"] - ca.DM(rm.base)
    ex, ey = _rot_t(c, s, e[0], e[1])
    wx, wy = _rot_t(c, s, vx, vy)
    xdot = ca.vertcat(wx + k * (ex - x_d[0]), wy + k * (ey - x_d[1]), 0.0 + k * (e[2] - x_d[2]))
    Jp = _damped_pinv_sym(J_d, ARM_IK_DAMPING)
    dq_null = u["dq_null"] + (u["dq_null_target"] - u["dq_null"]) / period
    dq_new = Jp @ (xdot - J_d @ dq_null) + dq_null
    ddq_d = (dq_new - u["dq_d"]) / dt
    a = ddq_d + kp * (u["q_d"] - u["q"]) + kv * (u["dq_d"] - u["dq"])
    Fx, Fy = u["F"][0], u["F"][1]
    F_b = ca.vertcat(c * Fx + s * Fy, c * Fy - s * Fx, 0.0)
    tau = rnea(u["q"], u["dq"], a) + J_q.T @ F_b
    q_d = u["q_d"] + dt * dq_new
    return [q_d, dq_new, ddq_d, dq_null, tau, *_ratio_error(tau, rm.tau_max, u["q_d"], u["q"])]


def _admittance(rm: RobotMotion, u: dict[str, Any], chain: Any) -> list[Any]:
    from da3c_opt.robots import load

    n = load(rm.robot).n
    M, D, k, lam, kr = rm.gains[:5]
    q_rest = ca.DM(rm.gains[5 : 5 + n])
    c, s, dt = rm.yaw_c, rm.yaw_s, rm.dt
    Fx, Fy = u["F"][0], u["F"][1]
    F_b = ca.vertcat(c * Fx + s * Fy, c * Fy - s * Fx, 0.0)
    Fm, vg = u["F_meas"], u["v_g"]
    F_m = ca.vertcat(*_rot_t(c, s, Fm[0], Fm[1]), Fm[2])
    v_ff = ca.vertcat(*_rot_t(c, s, vg[0], vg[1]), vg[2])
    va = u["v_a"] + dt * ((F_b - F_m) - D * u["v_a"]) / M
    v_cmd = v_ff + va
    x_cmd = u["x_cmd"] + dt * v_cmd
    q_cmd = u["q_cmd"]
    fk = ca.Function("fk", [chain.q], [chain.position, chain.jacobian[:3, :]])
    x_now, J = fk(q_cmd)
    Jp = _damped_pinv_sym(J, lam)
    xdot = v_cmd + k * (x_cmd - x_now)
    sec = kr * (q_rest - q_cmd)
    dq = Jp @ (xdot - J @ sec) + sec
    q_new = q_cmd + dt * dq
    tau_a = u["tau_applied"]
    return [va, x_cmd, q_new, dq, *_ratio_error(tau_a, rm.tau_max, q_cmd, u["q"])]


@cache
def robot_symbols(robot: str) -> tuple[Any, Any]:
    """(symbolic chain, bias function ``(q, q̇, q̈) -> H q̈ + C q̇ + G``) of built-in robot
    ``robot`` (:func:`~da3c_opt.symbolic.kinematics.build_chain`,
    :func:`~da3c_opt.symbolic.dynamics.bias_function`), built once per process (the symbolic
    RNEA takes about 0.3 s) and shared by the motion and capability functions."""
    from da3c_opt.robots import load
    from da3c_opt.symbolic.dynamics import bias_function
    from da3c_opt.symbolic.kinematics import build_chain

    model = load(robot)
    return build_chain(model.urdf_text, model.ee_frame), bias_function(model)


@cache
def motion_function(team: tuple[RobotMotion, ...]) -> tuple[Any, MotionLayout]:
    """(CasADi function ``u (n_in) -> y (n_out)``, its :class:`MotionLayout`) of the team's
    motion laws (module docstring), interpreted; :func:`compiled_motion_function` compiles it.

    Raises:
        InvalidInputError: an unknown control mode.
    """
    lay = layout(team)
    u = ca.SX.sym("u", lay.n_in)
    outs: list[Any] = []
    for k, rm in enumerate(team):
        chain, bias = robot_symbols(rm.robot)
        blocks = {nm: u[sl] for nm, sl in lay.inputs[k].items()}
        if rm.control == "torque":
            outs += _arm(rm, blocks, chain, bias)
        elif rm.control == "admittance":
            outs += _admittance(rm, blocks, chain)
        else:
            raise InvalidInputError("control", "'torque' or 'admittance'", rm.control)
    y = ca.densify(ca.vertcat(*outs))
    if y.shape[0] != lay.n_out:  # pragma: no cover - the layout and the laws list the same blocks
        raise InvalidInputError("team", f"{lay.n_out} outputs", y.shape[0])
    return ca.Function("da3c_e5_motion", [u], [y], ["u"], ["y"]), lay


def compiled_motion_function(team: tuple[RobotMotion, ...]) -> tuple[Any, MotionLayout]:
    """:func:`motion_function` compiled to C (:func:`~da3c_opt.symbolic.codegen.compile_function`:
    cached by the source's hash; the interpreted function, with a warning, without a compiler)."""
    from da3c_opt.symbolic.codegen import compile_function

    f, lay = motion_function(team)
    return compile_function(f), lay


def as_floats(values: Any) -> tuple[float, ...]:
    """A tuple of Python floats (a hashable key of :class:`RobotMotion`)."""
    return tuple(float(x) for x in np.asarray(values, dtype=float).ravel())


__all__ = [
    "ARM_IK_DAMPING",
    "MotionLayout",
    "RobotMotion",
    "as_floats",
    "compiled_motion_function",
    "layout",
    "motion_function",
    "robot_symbols",
]
