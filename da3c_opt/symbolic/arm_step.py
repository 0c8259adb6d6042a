"""The planar arms of E3 in the generated team step: CasADi SX twin of
:meth:`da3c_opt.team.arms.PlanarArmTeam.sample` / :meth:`~da3c_opt.team.arms.PlanarArmTeam.advance`
and of the arm parts of :func:`da3c_opt.team.loop.run` (limits, torque logs).

At step k, from the object state (pose, ẋ_o) at t_k and each arm's q, every arm k computes, in
arms.py's order (each line below names the arms.py statement it mirrors):

    p_k, v_k = grasp point and its velocity                       (_targets)
    ẋ_k = v_k + K_p (p_k − x_ee(q))                               (sample: xt)
    q̇ = J⁺ ẋ_k, J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹                           (damped_pinv, adjugate)
    with optimisation: z = ramp (z_from + (i+1)/P (z_to − z_from)), i = s mod P,
        ramp = min(1, s dt / RAMP);  q̇ += z − J⁺ (J z)            (sample: null-space term)
    q̈ = 0 at s = 0, else (q̇ − q̇_prev)/dt                           (sample: ddq)
    bias = H q̈ + C q̇ + G                                            (RNEA, symbolic.dynamics)
    F_kmax = max_box(J, τmax, bias, weights)                        (_capability, arm_capability)
    F_lim = F_kmax · scale,  F_lim − δ = F_lim − fraction · F_lim   (loop.run, controller δ)

the controllers then use F_lim in place of the fixed limits, and after the plant step

    τ = bias + Jᵀ F_applied (0 for a robot that is off)           (loop.run: tau_l)
    q ← q + q̇ dt,  q̇_prev ← q̇,  s ← s + 1                         (advance)

The null-space term z_to (``eqn:null_space_geometry_tracking``, :mod:`.arm_nullspace`) is
recomputed only at steps with s mod P = 0: :func:`refresh_function` is a CasADi ``Switch`` the
chunk calls before each step, which runs the null-space function on those steps only
(z_from ← z_to, z_to ← q̇_N(q)) and passes the state through on the others.

Layouts (appended after the team step's own blocks, present only with arms, n joints per arm):

* state: per arm q (n) [rad], q̇_prev (n) [rad/s], with optimisation z_from, z_to (n each)
  [rad/s]; then the step count s (1);
* parameters: K_p [1/s], λ [m], δ fraction, K_M [1/s], RAMP [s]; then per arm base (2) [m],
  τmax (n) [N m], force-limit scale (1);
* per-step outputs: per arm q (n), bias (n), τ (n) [N m], F_lim (2) [N], ok (1: 0 where the
  Python path raises: the bias beyond τmax, an unbounded box, a non-finite null-space term).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca

from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.arm_capability import ASPECTS, box_limits

ARM_GLOBALS = ("K_p", "damping", "delta_fraction", "gain", "ramp")


@cache
def arm_functions(model: str) -> tuple[int, Any, Any, Any]:
    """(n, kinematics ``q -> (x_ee (2), J (2, n))``, RNEA ``(q, q̇, q̈) -> bias``, null-space
    ``(q, τmax, λ, K_M) -> (q̇_N, ok)``) of a built-in planar arm model."""
    from da3c_opt.robots import load
    from da3c_opt.symbolic.arm_nullspace import null_space_function
    from da3c_opt.symbolic.dynamics import bias_function
    from da3c_opt.symbolic.kinematics import build_chain
    from da3c_opt.team.arms import PlanarArmTeam

    robot = load(model)
    chain = build_chain(robot.urdf_text, robot.ee_frame)
    kin = ca.Function(
        f"da3c_arm_kin_{model}",
        [chain.q],
        [ca.densify(chain.position[0:2]), ca.densify(chain.jacobian[0:2, :])],
    )
    nullspace = null_space_function(robot, PlanarArmTeam.MANIP_DAMPING)
    return chain.n, kin, bias_function(robot), nullspace


@cache
def model_joints(model: str) -> int:
    """n, the joints of a built-in planar arm model: the robot model's (``nv``, as the chain
    of :func:`arm_functions`), with no expression built."""
    from da3c_opt.robots import load

    return load(model).n


def check_arm_layout(layout: Any) -> None:
    """Validate the arm fields of a :class:`~da3c_opt.symbolic.team_step.TeamStepLayout`."""
    if not layout.arm_models:
        return
    if len(layout.arm_models) != layout.n_robots:
        raise InvalidInputError("arm_models", f"{layout.n_robots} model names", layout.arm_models)
    if len({model_joints(m) for m in layout.arm_models}) != 1:
        raise InvalidInputError("arm_models", "arms with the same number of joints")
    if layout.arm_aspect not in ASPECTS:
        raise InvalidInputError("arm_aspect", f"one of {ASPECTS}", layout.arm_aspect)
    if isinstance(layout.arm_period, bool) or layout.arm_period < 1:
        raise InvalidInputError("arm_period", "a positive number of steps", layout.arm_period)


def arm_joints(layout: Any) -> int:
    """n, the joints of every arm (0 without arms)."""
    return model_joints(layout.arm_models[0]) if layout.arm_models else 0


def arm_sizes(layout: Any) -> tuple[int, int, int]:
    """(state, parameter, per-step output) entries of the arm blocks (0, 0, 0 without arms)."""
    if not layout.arm_models:
        return 0, 0, 0
    n, K = arm_joints(layout), layout.n_robots
    per_state = n * (4 if layout.arm_optimise else 2)
    return K * per_state + 1, len(ARM_GLOBALS) + K * (n + 3), K * (3 * n + 3)


def arm_state_slices(layout: Any, k: int) -> dict[str, slice]:
    """Slices of arm k's q, q̇_prev (and z_from, z_to) in x, and of the step count ``s``."""
    n = arm_joints(layout)
    o0 = 6 + layout.n_robots * layout.robot_state
    per = n * (4 if layout.arm_optimise else 2)
    o = o0 + k * per
    out = {"q": slice(o, o + n), "dq_prev": slice(o + n, o + 2 * n)}
    if layout.arm_optimise:
        out["z_from"] = slice(o + 2 * n, o + 3 * n)
        out["z_to"] = slice(o + 3 * n, o + 4 * n)
    s = o0 + layout.n_robots * per
    out["s"] = slice(s, s + 1)
    return out


def arm_param_slices(layout: Any, k: int) -> dict[str, slice]:
    """Slices of the arm globals (:data:`ARM_GLOBALS`) and of arm k's base, τmax, scale in p."""
    n = arm_joints(layout)
    o0 = 5 + layout.n_robots * layout.robot_params
    out = {g: slice(o0 + i, o0 + i + 1) for i, g in enumerate(ARM_GLOBALS)}
    o = o0 + len(ARM_GLOBALS) + k * (n + 3)
    out.update(base=slice(o, o + 2), tau_max=slice(o + 2, o + 2 + n))
    out["scale"] = slice(o + 2 + n, o + 3 + n)
    return out


def arm_out_slices(layout: Any, k: int, robot_out: int) -> dict[str, slice]:
    """Slices of arm k's q, bias, τ, F_lim, ok in the per-step output y (``robot_out``: the
    team step's per-robot outputs, :data:`~da3c_opt.symbolic.team_step.ROBOT_OUT`)."""
    n = arm_joints(layout)
    o = 6 + layout.n_robots * robot_out + k * (3 * n + 3)
    return {
        "q": slice(o, o + n),
        "bias": slice(o + n, o + 2 * n),
        "tau": slice(o + 2 * n, o + 3 * n),
        "F_lim": slice(o + 3 * n, o + 3 * n + 2),
        "ok": slice(o + 3 * n + 2, o + 3 * n + 3),
    }


def arm_motion(
    model: str,
    q: Any,
    dq_prev: Any,
    obj: list[Any],
    grasp: Any,
    base: Any,
    gains: tuple[Any, Any],
    z: Any,
    first: Any,
    since: Any,
) -> dict[str, Any]:
    """The motion part of :meth:`~da3c_opt.team.arms.PlanarArmTeam.sample` for one arm of
    built-in ``model`` (CasADi SX): from q, q̇_prev (n), the object state ``obj`` (pose (3),
    ẋ_o (3)), the grasp point (object frame) and the base (2) [m], ``gains`` (K_p [1/s],
    λ [m]), the null-space term ``z`` (n) or None, ``first`` (q̈ = 0 where true) and
    ``since`` [s] (q̈ = (q̇ − q̇_prev) / since): ``J``, ``ee_err``, ``dq``, ``ddq``, ``bias``."""
    n, kin, rnea, _ = arm_functions(model)
    pos, J = kin(q)
    # _targets: r = R(θ) g, p = pose + r, v = ẋ + ω × r  (g the grasp point, object frame)
    g = grasp
    c, sn = ca.cos(obj[2]), ca.sin(obj[2])
    r = [c * g[0] - sn * g[1], sn * g[0] + c * g[1]]
    pt = [obj[0] + r[0], obj[1] + r[1]]
    vt = [obj[3] + obj[5] * (-r[1]), obj[4] + obj[5] * r[0]]
    Kp, lam = gains
    # sample: ee_err = p − (base + x_ee(q)),  xt = v + K_p ee_err
    ee_err = [pt[i] - (base[i] + pos[i]) for i in range(2)]
    xt = ca.vertcat(*[vt[i] + Kp * ee_err[i] for i in range(2)])
    # damped_pinv: J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (2×2 inverse by the adjugate)
    G = J @ J.T
    lam2 = lam * lam
    g00, g01, g11 = G[0, 0] + lam2, G[0, 1], G[1, 1] + lam2
    det = g00 * g11 - g01 * g01
    Gi = ca.vertcat(ca.horzcat(g11 / det, -g01 / det), ca.horzcat(-g01 / det, g00 / det))
    Jp = J.T @ Gi
    dq = Jp @ xt
    if z is not None:
        dq = dq + z - Jp @ (J @ z)  # re-projected on the current null space
    # ddq = 0 at the first sample (no previous q̇), else (q̇ − q̇_prev) / since
    ddq = ca.if_else(first, ca.SX.zeros(n), (dq - dq_prev) / since)
    bias = rnea(q, dq, ddq)
    return {"J": J, "ee_err": ee_err, "dq": dq, "ddq": ddq, "bias": bias}


def _arm(layout: Any, k: int, x: Any, p: Any) -> dict[str, Any]:
    """Arm k's sample at step s (module docstring)."""
    n = arm_joints(layout)
    ss, ps = arm_state_slices(layout, k), arm_param_slices(layout, k)
    dt = p[0]
    s = x[ss["s"]][0]
    q = x[ss["q"]]
    z = None
    if layout.arm_optimise:
        P = float(layout.arm_period)
        zf, zt = x[ss["z_from"]], x[ss["z_to"]]
        i = ca.fmod(s, P)
        # ramp = min(1, steps dt / RAMP); z = ramp (z_from + (i + 1)/P (z_to − z_from))
        ramp = ca.fmin(1.0, s * dt / p[ps["ramp"]][0])
        z = ramp * (zf + (i + 1.0) / P * (zt - zf))
    gains = (p[ps["K_p"]][0], p[ps["damping"]][0])
    obj = [x[i] for i in range(6)]
    m = arm_motion(
        layout.arm_models[k],
        q,
        x[ss["dq_prev"]],
        obj,
        p[_grasp_slice(layout, k)],
        p[ps["base"]],
        gains,
        z,
        s == 0,
        dt,
    )
    J, dq, bias = m["J"], m["dq"], m["bias"]
    tau = p[ps["tau_max"]]
    F_kmax, ok = box_limits(
        J, [tau[i] for i in range(n)], [bias[i] for i in range(n)], layout.arm_aspect
    )
    if layout.arm_optimise:  # tracking.py raises on a non-finite ellipsoid error
        ok = ca.logic_and(ok, ca.dot(zt, zt) < float("inf"))
    scale = p[ps["scale"]][0]
    F_lim = [F_kmax[0] * scale, F_kmax[1] * scale]  # loop.run: F_kmax × scale
    frac = p[ps["delta_fraction"]][0]
    F_delta = [F_lim[j] - frac * F_lim[j] for j in range(2)]  # F_max − δ, δ = fraction F_max
    return {"q": q, "dq": dq, "J": J, "bias": bias, "F_lim": F_lim, "F_delta": F_delta, "ok": ok}


def _grasp_slice(layout: Any, k: int) -> slice:
    """The robot's (true) grasp point r_k in p: the plant's, which arms.py follows too."""
    gs: slice = layout.param_slices(k)["grasp"]
    return gs


def arm_terms(layout: Any, x: Any, p: Any) -> list[dict[str, Any]]:
    """Every arm's sample at the step of state x (module docstring); ``"F_lim"`` and
    ``"F_delta"`` are the limits the controllers use."""
    return [_arm(layout, k, x, p) for k in range(layout.n_robots)]


def arm_outputs(arms: list[dict[str, Any]], robots: list[dict[str, Any]]) -> list[Any]:
    """Per-step outputs of the arm block: q, bias, τ = bias + Jᵀ F_applied, F_lim, ok."""
    out: list[Any] = []
    for a, r in zip(arms, robots, strict=True):
        n = a["q"].shape[0]
        F = [ca.if_else(r["on"], r["app"][j], 0.0) for j in range(2)]  # loop.run: F_app = 0
        J, b = a["J"], a["bias"]
        tau = [b[i] + (J[0, i] * F[0] + J[1, i] * F[1]) for i in range(n)]
        out += [*ca.vertsplit(a["q"]), *ca.vertsplit(b), *tau, *a["F_lim"], a["ok"]]
    return out


def arm_next_state(layout: Any, arms: list[dict[str, Any]], x: Any, p: Any) -> list[Any]:
    """advance: q ← q + q̇ dt, q̇_prev ← q̇ (z_from, z_to kept), then s ← s + 1."""
    dt = p[0]
    out: list[Any] = []
    for k, a in enumerate(arms):
        ss = arm_state_slices(layout, k)
        out += ca.vertsplit(a["q"] + a["dq"] * dt)
        out += ca.vertsplit(a["dq"])
        if layout.arm_optimise:
            out += [*ca.vertsplit(x[ss["z_from"]]), *ca.vertsplit(x[ss["z_to"]])]
    out.append(x[arm_state_slices(layout, 0)["s"]][0] + 1.0)
    return out


def refresh_function(layout: Any) -> Any:
    """``(i, x, p) -> x'``: at i = 0 every arm's z_from ← z_to, z_to ← q̇_N(q)
    (``eqn:null_space_geometry_tracking``, :mod:`.arm_nullspace`), otherwise x' = x; the chunk
    calls it with i = s mod P before each step (a ``Switch``: the null-space term is evaluated
    only on those steps); x is the step function's state (one slot of the bus's delay line:
    ``TeamStepLayout.step_state``)."""
    x = ca.SX.sym("x", layout.step_state)
    p = ca.SX.sym("p", layout.n_param)
    xs = ca.vertsplit(x)
    for k, model in enumerate(layout.arm_models):
        ns = arm_functions(model)[3]
        ss, ps = arm_state_slices(layout, k), arm_param_slices(layout, k)
        zn, _ = ns(x[ss["q"]], p[ps["tau_max"]], p[ps["damping"]], p[ps["gain"]])
        zf, zt = ss["z_from"], ss["z_to"]
        xs[zf.start : zf.stop] = ca.vertsplit(x[zt])
        xs[zt.start : zt.stop] = ca.vertsplit(zn)
    update = ca.Function("da3c_arm_refresh", [x, p], [ca.vertcat(*xs)])
    keep = ca.Function("da3c_arm_keep", [x, p], [x])
    return ca.Function.conditional("da3c_arm_null_space", [update], keep)


__all__ = [
    "ARM_GLOBALS",
    "arm_functions",
    "arm_motion",
    "arm_joints",
    "arm_next_state",
    "arm_out_slices",
    "arm_outputs",
    "arm_param_slices",
    "arm_sizes",
    "arm_state_slices",
    "arm_terms",
    "check_arm_layout",
    "model_joints",
    "refresh_function",
]
