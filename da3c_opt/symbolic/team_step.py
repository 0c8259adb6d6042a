"""CasADi expression of one step of the planar team simulator, and of a chunk of steps.

One step at t_k (the same operations, in the same order, as the Python path of
:func:`da3c_opt.team.loop.simulate` with box saturation and a lossless, zero-delay bus; a lossy
or delayed bus and the message-age policies replace step 2's exchange by
:func:`da3c_opt.symbolic.bus_step.exchange_step`):

1. every robot k computes (:meth:`~da3c_opt.control.AdaptiveController.compute`):
   z = [ẋ_o, F_t*, N_cg = 0, Φ(ẋ_o)], e = ẋ_o − ẋ_o*_k, the semi-implicit gains
   Θ⁺ = Θ − dt Γ z (eᵀ P B̂_k) (``eqn:adaptive_law``), F_k = zᵀ Θ⁺ (``eqn:actual_model``), the
   µ-modification and deficiency of Appendix A per axis (``sec:mu_modification``; the
   ability-agnostic baseline clips to ±F_max instead; with ``n_facets`` > 0 both against the
   robot's polygon instead, :mod:`da3c_opt.symbolic.polytope_step`), K_f⁺ = K_f + dt Γ_f ΔF_k
   (eᵀ P B*) when saturated, and its broadcast K_f⁺ᵀ ΔF_k;
2. every robot advances its copy of the modified reference (``eqn:modified reference model``,
   forward Euler) with F_t* + its own term + the other active robots' terms, in robot order
   (the order in which the bus delivers them);
3. the true object (``eqn:target_dynamic_equation``) takes one RK4 step under the applied
   forces (zero-order hold), exactly as :meth:`da3c_opt.team.plant.PlanarObjectPlant.step`.

The branches of the Python path collapse to arithmetic: inside the δ-box the per-axis formula
gives ΔF = 0 exactly, so a robot is "saturated" (publishes) iff some ΔF_j ≠ 0; a robot that is
off keeps its state (``if_else``) and applies no force.

The gain update of step 1 is :mod:`da3c_opt.symbolic.adaptation_step` (every adaptation law,
explicit or semi-implicit Euler, frozen gains; ``TeamStepLayout.adaptation``); the paper's
semi-implicit law is its default.

Everything numeric (gains, grasp points, controller constants, limits, object parameters) is an
input, so one compiled function serves every scenario with the same structure (K robots, p RBF
features, aware or not). The chunk function advances ``n`` steps in one call (a ``mapaccum`` of
the step function; the generated C holds the step once and calls it once per step), with a
run-time count ``n_used <= n`` for chunks cut short by an event.

Layouts (all flat float vectors; matrices row-major):

* state x: pose (3) [m, m, rad], ẋ_o (3) [m/s, m/s, rad/s], then per robot ẋ_o*_k (3),
  Θ_k (nz, 2), K_f,k (2, 3), then t_late [s] with a windowed leak; then the bus's delay line
  (:mod:`da3c_opt.symbolic.bus_step`);
* per-step input u: F_t* (3) [N, N, N m], then the bus's keep flags (lossy bus), then x_des,
  ẋ_des (4) with path feedback, then t [s] with a windowed leak;
* parameters p (:class:`TeamStepLayout.param_slices`): dt [s], 1/m, 1/I, µ_l, µ_r of the true
  object, then per robot: on (0/1), F_max (2) [N], F_max − δ (2) [N], µ, 1/(1+µ), grasp r_k (2)
  [m] (object frame), A* (3, 3), B* (3, 3), P B̂_k (3, 2), P B* (3, 3), Γ diagonal (nz), Γ_f
  (2, 2), RBF centres (c, q), 1/(2σ²) (c), then the adaptation law's entries and the polytope's;
  then the bus's propagators (``compensate``), then the path feedback's constants
  (:mod:`da3c_opt.symbolic.path_feedback_step`: F_t* replaced by the shaped F_r);
* per-step output y: pose (3), ẋ_o (3) at t_k, then per robot ẋ_o*_k at t_k (3), F_k (2), F̄_k
  (2), F_applied (2), ΔF_k (2), published (1), F_k·F_k (1) [N²].

With arms (``TeamStepLayout.arm_models``) each robot's limits F_max, F_max − δ come from its arm's
sample in the same step instead of the parameters, and the arm blocks of
:mod:`da3c_opt.symbolic.arm_step` follow each of the layouts above; with ``arm_polytope`` each
robot saturates against its arm's polygon of the step (:mod:`da3c_opt.symbolic.arm_polytope`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from da3c_opt.control.object_model import planar_rk4_step
from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.adaptation_step import AdaptationLayout, K_f_step, leak_state, theta_step
from da3c_opt.symbolic.arm_polytope import saturate_arm_polytope
from da3c_opt.symbolic.arm_step import (
    arm_next_state,
    arm_outputs,
    arm_sizes,
    arm_state_slices,
    arm_terms,
    check_arm_layout,
    refresh_function,
)
from da3c_opt.symbolic.bus_step import (
    bus_active,
    delivered_ages,
    exchange_step,
    line_advance,
    line_view,
)
from da3c_opt.symbolic.path_feedback_step import shaped_reference
from da3c_opt.symbolic.polytope_step import polytope_param_sizes, saturate_polytope

D = 3  # planar state dimension (v_x, v_y, ω)
F = 2  # planar force dimension
ROBOT_OUT = 3 + 4 * F + 2  # per-robot entries of the per-step output


@dataclass(frozen=True)
class TeamStepLayout:
    """Structure of the team step: K robots, c RBF centres of input dimension q (with or without
    the bias feature), RBF input indices into ẋ_o, aware (DA3C) or agnostic (clipped), the
    structure of the gain update (:mod:`da3c_opt.symbolic.adaptation_step`)."""

    n_robots: int
    n_centres: int
    rbf_input: tuple[int, ...]
    rbf_bias: bool
    aware: bool
    adaptation: AdaptationLayout = AdaptationLayout()
    #: p > 0: polytope saturation on p facets (:mod:`da3c_opt.symbolic.polytope_step`); 0: box
    n_facets: int = 0
    #: the bus (:mod:`da3c_opt.symbolic.bus_step`): delay in steps, lossy, use of the messages
    bus_lag: int = 0
    bus_lossy: bool = False
    bus_use: str = "paper"
    #: planar arms (:mod:`da3c_opt.symbolic.arm_step`): one built-in model per robot (empty: the
    #: fixed limits of the parameters), the capability aspect, the null-space optimisation on,
    #: its period P [steps]
    arm_models: tuple[str, ...] = ()
    arm_aspect: str = "polytope"
    arm_optimise: bool = False
    arm_period: int = 1
    #: the arms' polytope saturation: each robot against its arm's force polygon of the step
    #: (:mod:`da3c_opt.symbolic.arm_polytope`; ``n_facets`` stays 0)
    arm_polytope: bool = False
    #: position feedback into the reference input (:mod:`da3c_opt.symbolic.path_feedback_step`)
    path_feedback: bool = False
    #: step 3, the planar plant; False: x_next keeps x's pose and ẋ_o (a caller that measures
    #: the object and writes ẋ_o before each step, E5's compiled controllers)
    plant: bool = True
    #: the other robots' deficiency terms come from outside the step (a runtime node, whose
    #: team is on the network): per robot, the sum Σ K_fjᵀ ΔF_j (3) of the messages delivered
    #: in the step and their largest age [s] (1) are per-step inputs, the sum added to its
    #: reference input as the ``paper`` use adds each message; the step's robots exchange
    #: nothing among themselves, and y ends with each robot's own term K_f⁺ᵀ ΔF (3)
    received: bool = False

    def __post_init__(self) -> None:
        from da3c_opt.symbolic.bus_step import USES

        lag = self.bus_lag
        if isinstance(lag, bool) or not isinstance(lag, int) or lag < 0:
            raise InvalidInputError("bus_lag", "a delay of >= 0 steps", lag)
        if self.bus_use not in USES:
            raise InvalidInputError("bus_use", f"one of {USES}", self.bus_use)
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, int):
            raise InvalidInputError("n_robots", "a positive integer", self.n_robots)
        if self.n_robots < 1:
            raise InvalidInputError("n_robots", "a positive integer", self.n_robots)
        if self.n_centres < 0 or any(i not in range(D) for i in self.rbf_input):
            raise InvalidInputError(
                "rbf_input", f"indices into the ({D},) velocity", self.rbf_input
            )
        if isinstance(self.n_facets, bool) or not isinstance(self.n_facets, int):
            raise InvalidInputError("n_facets", "a number of facets >= 0", self.n_facets)
        if self.n_facets < 0:
            raise InvalidInputError("n_facets", "a number of facets >= 0", self.n_facets)
        check_arm_layout(self)
        if self.arm_polytope and not self.arm_models:
            raise InvalidInputError("arm_polytope", "arms (arm_models) with their polytopes")
        if self.received and (self.bus_lag or self.bus_lossy or self.bus_use != "paper"):
            raise InvalidInputError(
                "received", "a step without its own bus (bus_lag 0, lossless, paper use)", True
            )

    @property
    def n_features(self) -> int:
        """p, the length of Φ (0 without RBF)."""
        if self.n_centres == 0:
            return 0
        return self.n_centres + (1 if self.rbf_bias else 0)

    @property
    def nz(self) -> int:
        """Length of z = [ẋ_o, F_t*, N_cg, Φ]."""
        return 3 * D + self.n_features

    @property
    def gain_blocks(self) -> tuple[int, ...]:
        """Rows of the gain blocks K_x, K_r, K_n, W_φ of Θ."""
        return (D, D, D, self.n_features)

    @property
    def robot_state(self) -> int:
        return D + self.nz * F + F * D + self.adaptation.state_size

    @property
    def n_state(self) -> int:
        from da3c_opt.symbolic.bus_step import bus_state_size

        return 6 + self.n_robots * self.robot_state + arm_sizes(self)[0] + bus_state_size(self)

    @property
    def line_offset(self) -> int:
        """Where the bus's delay line starts in x (after the robots' and the arms' states)."""
        return 6 + self.n_robots * self.robot_state + arm_sizes(self)[0]

    @property
    def step_state(self) -> int:
        """Entries of the step function's state: x with the delay line seen as the one slot
        delivered in the step (:func:`da3c_opt.symbolic.bus_step.line_view`)."""
        from da3c_opt.symbolic.bus_step import bus_state_size, bus_view_size

        return self.n_state - bus_state_size(self) + bus_view_size(self)

    @property
    def n_input(self) -> int:
        """Per-step input entries: F_t* (3), then the bus's keep flags (lossy bus), then t [s]
        with a windowed leak (the last entry)."""
        from da3c_opt.symbolic.bus_step import bus_input_size
        from da3c_opt.symbolic.path_feedback_step import path_feedback_input_size

        n_pf = path_feedback_input_size(self)  # after the keep flags, before t
        n_rx = self.n_robots * (D + 1) if self.received else 0  # after those, before t
        return D + bus_input_size(self) + n_pf + n_rx + (1 if self.adaptation.timed else 0)

    @property
    def received_offset(self) -> int:
        """Where the received terms start in u (``received``): robot k's sum at
        ``received_offset + 4 k``, its age after it."""
        from da3c_opt.symbolic.bus_step import bus_input_size
        from da3c_opt.symbolic.path_feedback_step import path_feedback_input_size

        return D + bus_input_size(self) + path_feedback_input_size(self)

    @property
    def n_out(self) -> int:
        own = self.n_robots * D if self.received else 0
        return 6 + self.n_robots * ROBOT_OUT + arm_sizes(self)[2] + own

    def robot_param_sizes(self) -> dict[str, int]:
        q = len(self.rbf_input)
        sizes = {
            "on": 1,
            "F_max": F,
            "F_delta": F,
            "mu": 1,
            "mu_k": 1,
            "grasp": 2,
            "A": D * D,
            "B": D * D,
            "PB": D * F,
            "PBs": D * D,
            "gamma": self.nz,
            "gamma_f": F * F,
            "centres": self.n_centres * q,
            "inv2s2": self.n_centres,
            **self.adaptation.param_sizes(self.gain_blocks, F, D),
        }
        if self.n_facets:
            sizes.update(polytope_param_sizes(self.n_facets))
        return sizes

    @property
    def robot_params(self) -> int:
        return sum(self.robot_param_sizes().values())

    @property
    def n_param(self) -> int:
        from da3c_opt.symbolic.bus_step import bus_param_size
        from da3c_opt.symbolic.path_feedback_step import path_feedback_param_size

        n = 5 + self.n_robots * self.robot_params + arm_sizes(self)[1] + bus_param_size(self)
        return n + path_feedback_param_size(self)

    def param_slices(self, k: int) -> dict[str, slice]:
        """Slices of robot k's parameters in p (the first 5 entries: dt, 1/m, 1/I, µ_l, µ_r)."""
        o = 5 + k * self.robot_params
        out = {}
        for key, size in self.robot_param_sizes().items():
            out[key] = slice(o, o + size)
            o += size
        return out

    def state_slices(self, k: int) -> dict[str, slice]:
        """Slices of robot k's ẋ_o* (3), Θ (nz·2, row-major), K_f (2·3, row-major) and t_late
        (windowed leak) in x."""
        o = 6 + k * self.robot_state
        nth = self.nz * F
        out = {
            "xref": slice(o, o + D),
            "theta": slice(o + D, o + D + nth),
            "K_f": slice(o + D + nth, o + D + nth + F * D),
        }
        if self.adaptation.state_size:
            out["late"] = slice(o + D + nth + F * D, o + self.robot_state)
        return out


def _mat(v: Any, rows: int, cols: int) -> Any:
    """(rows, cols) matrix from a row-major flat vector."""
    return ca.reshape(v, cols, rows).T


def _row_vec_times(v: list[Any], M: Any, rows: int, cols: int) -> list[Any]:
    """vᵀ M for a list v (rows,) and M (rows, cols): summed in index order, as numpy does."""
    out = []
    for j in range(cols):
        acc = v[0] * M[0, j]
        for i in range(1, rows):
            acc = acc + v[i] * M[i, j]
        out.append(acc)
    return out


def _mat_vec(M: Any, v: list[Any], rows: int, cols: int) -> list[Any]:
    """M v for M (rows, cols) and a list v (cols,)."""
    out = []
    for i in range(rows):
        acc = M[i, 0] * v[0]
        for j in range(1, cols):
            acc = acc + M[i, j] * v[j]
        out.append(acc)
    return out


def _robot_step(
    layout: TeamStepLayout,
    k: int,
    x: Any,
    p: Any,
    xo: list[Any],
    F_ref: list[Any],
    t: Any = None,
    age: Any = None,
    arm: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Robot k's terms of one step: features z, semi-implicit gains, control law, saturation
    (µ-modification, clipping), deficiency and its broadcast term K_f⁺ᵀ ΔF (module docstring).
    ``t`` [s]: the step's time (a windowed leak); ``age`` [s]: the largest age of the messages
    the bus delivers to robot k in this step (:func:`~da3c_opt.symbolic.bus_step.
    delivered_ages`; None: the zero-delay bus, age 0); ``arm``: its arm's terms
    (:func:`~da3c_opt.symbolic.arm_step.arm_terms`), whose limits replace the fixed ones."""
    nz = layout.nz
    dt = p[0]
    zero = ca.SX(0.0)
    ps = layout.param_slices(k)
    ss = layout.state_slices(k)
    xref = [x[ss["xref"]][i] for i in range(D)]
    theta = _mat(x[ss["theta"]], nz, F)
    K_f = _mat(x[ss["K_f"]], F, D)
    # z = [ẋ_o, F_t*, N_cg = 0 (planar), Φ]
    z: list[Any] = [*xo, *F_ref, zero, zero, zero]
    if layout.n_centres:
        q = len(layout.rbf_input)
        C = _mat(p[ps["centres"]], layout.n_centres, q)
        inv2s2 = p[ps["inv2s2"]]
        zin = [xo[i] for i in layout.rbf_input]
        for c in range(layout.n_centres):
            s = (C[c, 0] - zin[0]) * (C[c, 0] - zin[0])
            for j in range(1, q):
                s = s + (C[c, j] - zin[j]) * (C[c, j] - zin[j])
            z.append(ca.exp(-s * inv2s2[c]))
        if layout.rbf_bias:
            z.append(ca.SX(1.0))
    e = [xo[i] - xref[i] for i in range(D)]
    w = _row_vec_times(e, _mat(p[ps["PB"]], D, F), D, F)  # eᵀ P B̂_k (2,)
    # the adaptation law (symbolic.adaptation_step)
    ad, P = layout.adaptation, {key: p[sl] for key, sl in ps.items()}
    late = x[ss["late"]][0] if "late" in ss else None
    leaking, late_next = leak_state(ad, P, dt, t, late, zero if age is None else age, layout.aware)
    th_use, th_new = theta_step(ad, layout.gain_blocks, theta, z, w, dt, P, leaking)
    Fk = _row_vec_times(z, th_use, nz, F)
    Fmax = p[ps["F_max"]] if arm is None else arm["F_lim"]
    if layout.aware:
        Fd = p[ps["F_delta"]] if arm is None else arm["F_delta"]
        mu, mu_k = p[ps["mu"]], p[ps["mu_k"]]
        bar = []
        for j in range(F):
            v = Fk[j]
            up = (v + mu * Fd[j]) * mu_k
            lo = (v - mu * Fd[j]) * mu_k
            bar.append(ca.if_else(v > Fd[j], up, ca.if_else(v < -Fd[j], lo, v)))
    else:
        bar = list(Fk)
    app = [ca.fmin(ca.fmax(bar[j], -Fmax[j]), Fmax[j]) for j in range(F)]
    if layout.n_facets:  # polytope saturation instead of the box (the box terms go unused)
        bar, app = saturate_polytope(p, ps, Fk, layout.n_facets, layout.aware)
    if layout.arm_polytope:  # against the arm's polygon of the step (symbolic.arm_polytope)
        assert arm is not None
        bar, app = saturate_arm_polytope(layout, k, arm, p, Fk, p[ps["mu"]], p[ps["on"]][0])
    dF = [app[j] - Fk[j] for j in range(F)]
    sat = ca.logic_or(dF[0] != 0.0, dF[1] != 0.0) if layout.aware else ca.SX(0.0)
    if layout.aware:
        ws = _row_vec_times(e, _mat(p[ps["PBs"]], D, D), D, D)  # eᵀ P B* (3,)
        Kf_use, Kf_new = K_f_step(ad, K_f, dF, ws, sat, dt, P, leaking)
        own = _row_vec_times(dF, Kf_use, F, D)  # K_f⁺ᵀ ΔF (3,) (K_fᵀ ΔF explicit / frozen)
    else:
        Kf_new = K_f
        own = [zero, zero, zero]
    return {
        "ps": ps,
        "xref": xref,
        "theta": theta,
        "K_f": K_f,
        "th_new": th_new,
        "Kf_new": Kf_new,
        "late": late,
        "late_next": late_next,
        "F": Fk,
        "bar": bar,
        "app": app,
        "dF": dF,
        "sat": sat,
        "own": own,
        "on": p[ps["on"]][0],
    }


def build_step(layout: TeamStepLayout) -> ca.Function:
    """The one-step function ``team_step(x, u, p) -> (x_next, y)`` (module docstring; x and
    x_next hold one slot of the bus's delay line: :attr:`TeamStepLayout.step_state`)."""
    K = layout.n_robots
    x = ca.SX.sym("x", layout.step_state)
    u = ca.SX.sym("u", layout.n_input)
    p = ca.SX.sym("p", layout.n_param)
    dt, inv_m, inv_i, mu_l, mu_r = (p[i] for i in range(5))
    xo = [x[3 + i] for i in range(D)]
    F_ref = [u[i] for i in range(D)]
    if layout.path_feedback:  # F_t* with position feedback (symbolic.path_feedback_step)
        F_ref = shaped_reference(layout, F_ref, x, u, p)

    bus = None
    ages: list[Any] = [None] * K
    if bus_active(layout):  # lossy / delayed bus, message ages (symbolic.bus_step)
        n_arm_p = arm_sizes(layout)[1]  # the delay line and propagators follow the arms'
        n_x = layout.line_offset
        offsets = (n_x, D, 5 + K * layout.robot_params + n_arm_p)
        ages = delivered_ages(layout, x, p, n_x)  # known before the gain update (line state)
    rx: list[list[Any]] = []
    if layout.received:  # per robot: Σ of the delivered terms (3), their largest age [s]
        ro = layout.received_offset
        rx = [[u[ro + (D + 1) * k + i] for i in range(D)] for k in range(K)]
        ages = [u[ro + (D + 1) * k + D] for k in range(K)]
    t = u[layout.n_input - 1] if layout.adaptation.timed else None
    arms = arm_terms(layout, x, p) if layout.arm_models else None
    robots = [
        _robot_step(layout, k, x, p, xo, F_ref, t, ages[k], None if arms is None else arms[k])
        for k in range(K)
    ]
    if bus_active(layout):
        bus = exchange_step(layout, robots, F_ref, x, u, p, offsets)

    x_next = []
    y: list[Any] = [x[i] for i in range(6)]
    for k, r in enumerate(robots):
        ps = r["ps"]
        on = r["on"]
        uk = list(F_ref)  # F_t* − N_cg with N_cg = 0
        if bus is not None:
            uk = bus.u[k]
        elif layout.aware and layout.received:
            uk = [uk[i] + r["own"][i] + rx[k][i] for i in range(D)]
        elif layout.aware:
            uk = [uk[i] + r["own"][i] for i in range(D)]
            for j, other in enumerate(robots):  # the bus delivers in publication (robot) order
                if j == k:
                    continue
                uk = [
                    uk[i] + ca.if_else(ca.logic_and(other["on"], other["sat"]), other["own"][i], 0)
                    for i in range(D)
                ]
        A = _mat(p[ps["A"]], D, D)
        B = _mat(p[ps["B"]], D, D)
        Ax = _mat_vec(A, r["xref"], D, D)
        Bu = _mat_vec(B, uk, D, D)
        xr_new = [r["xref"][i] + dt * (Ax[i] + Bu[i]) for i in range(D)]
        if bus is not None and (inc := bus.increment[k]) is not None:
            xr_new = [xr_new[i] + inc[i] for i in range(D)]
        x_next.append(r)
        r["xr_new"] = xr_new
        y += [*r["xref"], *r["F"], *r["bar"], *r["app"], *r["dF"]]
        y += [ca.logic_and(on, r["sat"]), r["F"][0] * r["F"][0] + r["F"][1] * r["F"][1]]

    # plant: RK4 of PlanarObjectPlant.step with forces held over the step (off robots: 0)
    fx = [ca.if_else(r["on"], r["app"][0], 0) for r in robots]
    fy = [ca.if_else(r["on"], r["app"][1], 0) for r in robots]
    gx = [p[r["ps"]["grasp"]][0] for r in robots]
    gy = [p[r["ps"]["grasp"]][1] for r in robots]
    fsx, fsy = _sum(fx), _sum(fy)
    a1 = _sum([gx[k] * fy[k] for k in range(K)]) - _sum([gy[k] * fx[k] for k in range(K)])
    a2 = _sum([gx[k] * fx[k] for k in range(K)]) + _sum([gy[k] * fy[k] for k in range(K)])
    xn: list[Any] = [x[i] for i in range(6)]
    if layout.plant:
        xn = planar_rk4_step(xn, (fsx, fsy, a1, a2), (inv_m, inv_i, mu_l, mu_r), dt, ca.cos, ca.sin)
    for r in robots:
        on = r["on"]
        new = [
            *r["xr_new"],
            *ca.vertsplit(ca.vec(r["th_new"].T)),
            *ca.vertsplit(ca.vec(r["Kf_new"].T)),
        ]
        old = [*r["xref"], *ca.vertsplit(ca.vec(r["theta"].T)), *ca.vertsplit(ca.vec(r["K_f"].T))]
        if r["late"] is not None:
            new.append(r["late_next"])
            old.append(r["late"])
        xn += [ca.if_else(on, a, b) for a, b in zip(new, old, strict=True)]
    if arms is not None:
        y += arm_outputs(arms, robots)
        xn += arm_next_state(layout, arms, x, p)
    if bus is not None:
        xn += bus.line_next
    if layout.received:
        y += [v for r in robots for v in r["own"]]
    return ca.Function(
        "da3c_team_step",
        [x, u, p],
        [ca.vertcat(*xn), ca.vertcat(*y)],
        ["x", "u", "p"],
        ["x_next", "y"],
    )


def _sum(values: list[Any]) -> Any:
    """Σ values in index order (as numpy's sum over 2–6 entries)."""
    acc = values[0]
    for v in values[1:]:
        acc = acc + v
    return acc


def chunk_name(layout: TeamStepLayout, n: int) -> str:
    """The name of the chunk function of ``layout`` with ``n`` steps (a C identifier)."""
    name = f"da3c_team_chunk_{layout.n_robots}_{layout.n_features}_{int(layout.aware)}_{n}"
    if layout.n_facets:
        name += f"_p{layout.n_facets}"
    if bus_active(layout):
        name += f"_bus{layout.bus_lag}{'l' if layout.bus_lossy else ''}_{layout.bus_use}"
    if layout.arm_models:
        name += "_arms" + ("_poly" if layout.arm_polytope else "")
    if layout.path_feedback:
        name += "_pf"
    return name + layout.adaptation.tag


def build_inner(layout: TeamStepLayout, name: str = "da3c_team_inner") -> ca.Function:
    """``name(xs, u, p) -> (xs_next, y)``: one step of the chunk on the step function's state
    (:attr:`TeamStepLayout.step_state`: the bus's delay line seen as the one slot delivered in
    the step, which ``xs_next`` holds the step's fresh messages in): with the arms' null-space
    optimisation, its refresh on steps with s mod P = 0 (a ``Switch``), then
    :func:`build_step`."""
    step = build_step(layout)
    xs = ca.MX.sym("xs", layout.step_state)
    u = ca.MX.sym("u", layout.n_input)
    p = ca.MX.sym("p", layout.n_param)
    xr = xs
    if layout.arm_optimise:  # the arms' null-space term, on steps with s mod P = 0 only
        s_at = arm_state_slices(layout, 0)["s"].start  # before the delay line: same index
        xr = refresh_function(layout)(ca.fmod(xs[s_at], layout.arm_period), xs, p)
    x_next, y = step(xr, u, p)
    f = ca.Function(name, [xs, u, p], [x_next, y], ["xs", "u", "p"], ["xs_next", "y"])
    # without the Switch, one SX function: the same operations, no copies between the two
    return f if layout.arm_optimise else f.expand()


def build_chunk(layout: TeamStepLayout, n: int) -> ca.Function:
    """``team_chunk(x0, U, p, n_used) -> (x_n, Y)``: ``n`` steps of :func:`build_inner` in one
    call, U (n_input, n) the per-step inputs, Y (ny, n) the per-step outputs; steps i >= n_used
    leave the state unchanged (their outputs are to be ignored).

    This is the interpreted form (and the specification) of the chunk: a CasADi ``mapaccum``
    of the inner step gated by a per-step flag (i < n_used), the delay line moved as a block
    around it (:func:`~da3c_opt.symbolic.bus_step.line_view`, ``line_advance``). The compiled
    form (:mod:`da3c_opt.symbolic.chunk_driver`) runs the same inner step in a C loop of
    n_used iterations with the line as a ring buffer, with the same outputs.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError("n", "a positive number of steps per chunk", n)
    inner = build_inner(layout)
    x = ca.MX.sym("x", layout.n_state)
    u = ca.MX.sym("u", layout.n_input + 1)
    p1 = ca.MX.sym("p", layout.n_param)
    xs = line_view(layout, x, layout.line_offset)  # the step sees one slot of the bus line
    x_next, y1 = inner(xs, u[: layout.n_input], p1)
    x_next = line_advance(layout, x, x_next, layout.line_offset)  # the line moves as a block
    gated = ca.Function(
        "da3c_team_gated_step",
        [x, u, p1],
        [ca.if_else(u[layout.n_input] > 0.0, x_next, x), y1],
    )
    steps = gated.mapaccum("da3c_team_steps", n)
    x0 = ca.MX.sym("x0", layout.n_state)
    U = ca.MX.sym("U", layout.n_input, n)
    p = ca.MX.sym("p", layout.n_param)
    n_used = ca.MX.sym("n_used")
    active = ca.DM(list(range(n))).T < n_used  # (1, n): step i runs iff i < n_used
    X, Y = steps(x0, ca.vertcat(U, active), ca.repmat(p, 1, n))
    return ca.Function(
        chunk_name(layout, n),
        [x0, U, p, n_used],
        [X[:, n - 1], Y],
        ["x0", "U", "p", "n_used"],
        ["x_n", "Y"],
    )


__all__ = ["ROBOT_OUT", "TeamStepLayout", "build_chunk", "build_inner", "build_step", "chunk_name"]
