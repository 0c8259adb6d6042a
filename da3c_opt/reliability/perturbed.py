"""Reliability of the DA3C team: the safety property over random teams, and faults survived.

Two things are measured here (issue 6, items 1 and 2):

1. **Safety property.** :func:`random_case` draws a random team — 2 to 5 robots, either planar
   4-DOF arms (``planar4_a|b|c`` with random torque limits, bases and grasp points; their force
   limit is their capability in the current configuration and motion, as in E3) or robots with a
   fixed force set (a random polygon {F : −τmax <= bias + Jᵀ F <= τmax} of a "virtual" 2×4
   Jacobian, whose per-axis box F_max is the largest box inside it); random grasp points, object
   mass, inertia and friction, initial estimates (``nominal_fraction``), reference amplitudes,
   µ, δ, bus loss and delay; box or polytope saturation. :func:`run_case` simulates it and
   :func:`check_safety` checks, at every step and for every robot that is on, that the applied
   force F_k + ΔF_k is inside the set the controller saturates against (the box
   |F_j| <= F_max_j, or the polytope A F <= b), that the joint torques of the arms
   τ = bias + Jᵀ F (``eqn:dynamics_constraint``) stay within ±τmax, and that every logged state
   and every controller gain is finite.
2. **Faults.** :func:`run_fault` runs one :class:`FaultSpec` (robot shutdown, capability drop,
   mass and friction jumps, deficiency messages dropped or delayed, velocity measurement noise,
   a grasp-point estimate off by 2 cm) on the E3 arm team and reports the tracking error before
   and after the fault, the largest force and torque ratios and whether the run stayed bounded
   (:class:`FaultResult`).

The loop (:func:`simulate_perturbed`) is the one of :func:`da3c_opt.team.loop.simulate` —
:func:`~da3c_opt.control.exchange.step_team` with the bus, the RK4 plant, the arms and the
scenario's events — with three hooks that simulator does not have: noise on the velocity the
controllers measure, controllers whose grasp-point estimate differs from the true grasp point,
and a change of the bus (loss, delay) at a given time. Without perturbation it reproduces
``simulate`` exactly (tested). It also accepts fixed polygonal force sets for robots without
arms (``simulate`` uses the box there) and other torque limits for the arms.

Error convention: e = ẋ_o − ẋ_o*, the true object velocity against the reference the team
tracks (mean of the active robots' copies of the modified reference), on x and y [m/s].
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_vector
from da3c_opt.errors import Da3cError, InvalidInputError, UnknownNameError
from da3c_opt.team.logs import TeamRun
from da3c_opt.team.loop import TeamHooks, torque_force_set
from da3c_opt.team.loop import run as run_team
from da3c_opt.team.scenario import EventSpec, Scenario
from da3c_opt.team.setup import TeamSetup, build_setup

#: relative tolerance of the limit checks (floating-point rounding of the projections)
REL_TOL = 1e-9
#: absolute tolerance of the limit checks [N] / [N m]
ABS_TOL = 1e-12
ARM_MODELS = ("planar4_a", "planar4_b", "planar4_c")
#: nominal torque limits of the built-in planar arms [N m] (E1)
ARM_TAU = {"planar4_a": 0.8, "planar4_b": 0.6, "planar4_c": 0.6}
#: E2/E3 RBF centres: a 3×3 grid in (v_x, v_y) [m/s]
_RBF = [[a, b, 0.0] for a in (-0.5, 0.0, 0.5) for b in (-0.5, 0.0, 0.5)]


# --------------------------------------------------------------------------- fixed force sets
@dataclass(frozen=True)
class FixedLimit:
    """A fixed force set of a robot without an arm: the polygon of a "virtual" arm.

    {F : −τmax <= bias + Jᵀ F <= τmax} (``eqn:dynamics_constraint`` with a constant J and bias),
    J: (2, n), tau_max: (n,) [N m], bias: (n,) [N m] with |bias| < τmax (so F = 0 is strictly
    inside); F_max: (2,) [N] the largest box inside it with the polygon's own per-axis aspect
    (what the box saturation uses).
    """

    J: FloatArray
    tau_max: FloatArray
    bias: FloatArray
    F_max: FloatArray

    @classmethod
    def from_jacobian(cls, J: Any, tau_max: Any, bias: Any) -> FixedLimit:
        """Validated set; F_max from :func:`da3c_opt.capability.max_box`."""
        from da3c_opt.capability import max_box
        from da3c_opt.capability.closed_form import max_force_along_batch

        Jm = as_array(J, "J", ndim=2, shape=(2, None))
        n = Jm.shape[1]
        tau = as_vector(tau_max, "tau_max", n)
        b = as_vector(bias, "bias", n)
        if np.any(tau <= 0) or np.any(np.abs(b) >= tau):
            raise InvalidInputError("bias", "|bias| < tau_max (zero force strictly inside)", b)
        dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        mags, _ = max_force_along_batch(np.broadcast_to(Jm, (4, *Jm.shape)), tau, dirs, b)
        w = np.array([min(mags[0], mags[1]), min(mags[2], mags[3])])
        F_max = max_box(Jm, tau, b, weights=np.maximum(w, 1e-9)).half_widths
        return cls(J=Jm, tau_max=tau, bias=b, F_max=np.asarray(F_max, dtype=float))

    def polytope(self, scale: float = 1.0) -> tuple[FloatArray, FloatArray]:
        """(A (2n, 2), b (2n,)) of the set shrunk about F = 0 by ``scale`` (a capability drop)."""
        return torque_force_set(self.J, self.tau_max, self.bias, scale)


# --------------------------------------------------------------------------- cases and hooks
@dataclass(frozen=True)
class TeamCase:
    """One team to simulate: a validated scenario plus what the scenario file cannot say.

    Attributes:
        scenario: the scenario (object, reference, team, gains, bus, arms, events).
        saturation: ``"box"`` or ``"polytope"``.
        limits: robots without arms — one :class:`FixedLimit` per robot (their force sets), or
            ``None`` to use the scenario's box ``team.F_max`` (as ``simulate`` does).
        arm_tau_max: arms — torque limits (K, n) [N m] replacing the models' (``None``: the
            models' own).
        seed: the seed the case was drawn from (``-1``: not random).
        params: the drawn parameters, flat (for tables).
    """

    scenario: Scenario
    saturation: str = "box"
    limits: tuple[FixedLimit, ...] | None = None
    arm_tau_max: tuple[FloatArray, ...] | None = None
    seed: int = -1
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.saturation not in ("box", "polytope"):
            raise InvalidInputError("saturation", "'box' or 'polytope'", self.saturation)
        K = self.scenario.n_robots
        if self.limits is not None and len(self.limits) != K:
            raise InvalidInputError("limits", f"one FixedLimit per robot ({K})", len(self.limits))
        if self.arm_tau_max is not None and len(self.arm_tau_max) != K:
            raise InvalidInputError("arm_tau_max", f"one row per robot ({K})", self.arm_tau_max)


@dataclass(frozen=True)
class Perturbation:
    """What :func:`simulate_perturbed` does to the team beyond the scenario's events.

    Attributes:
        noise_std: (3,) standard deviation of white Gaussian noise added to the object velocity
            the controllers measure [m/s, m/s, rad/s] (the plant and the logs stay true).
        noise_from: time the noise starts [s].
        grasp_error: (K, 2) [m] added to each controller's grasp-point estimate (object frame);
            the plant and the arms keep the true grasp points. ``None``: exact estimates.
        bus_from: time at which the bus changes to ``bus_drop`` / ``bus_delay`` [s] (``None``:
            no change).
        bus_drop: drop probability per (message, receiver) link after ``bus_from``.
        bus_delay: delivery delay after ``bus_from`` [s].
        seed: seed of the measurement noise.
    """

    noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_from: float = 0.0
    grasp_error: FloatArray | None = None
    bus_from: float | None = None
    bus_drop: float = 0.0
    bus_delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        std = as_vector(self.noise_std, "noise_std", 3)
        if np.any(std < 0):
            raise InvalidInputError("noise_std", "non-negative standard deviations", std)
        object.__setattr__(self, "noise_std", tuple(float(s) for s in std))
        if self.grasp_error is not None:
            g = as_array(self.grasp_error, "grasp_error", ndim=2, shape=(None, 2))
            object.__setattr__(self, "grasp_error", g)
        if not 0.0 <= float(self.bus_drop) < 1.0:
            raise InvalidInputError("bus_drop", "a probability in [0, 1)", self.bus_drop)
        as_positive_scalar(self.bus_delay, "bus_delay", allow_zero=True)


@dataclass(frozen=True)
class PerturbedRun:
    """A :class:`~da3c_opt.team.logs.TeamRun` plus what the safety check needs.

    Attributes:
        run: the logs (``xdot`` is the true object velocity).
        saturation: the saturation mode used.
        poly_ratio: (N, K) largest (A F_applied)_i / b_i of each robot's current force set
            (<= 1 inside; 0 for a robot that is off).
        virtual_tau_ratio: (N, K) for robots with a :class:`FixedLimit`: largest
            |bias + Jᵀ F| / τmax of the virtual arm (``None`` otherwise).
        gains_finite: every controller's gains are finite at the end.
        xdot_measured: (N, 3) the velocity the controllers measured.
        cpu_time: process time of the run [s].
        error: ``""``, or the error that stopped a ``truncate`` run (the logs end before it).
    """

    run: TeamRun
    saturation: str
    poly_ratio: FloatArray
    virtual_tau_ratio: FloatArray | None
    gains_finite: bool
    xdot_measured: FloatArray
    cpu_time: float
    error: str = ""


class BusChange(TeamHooks):
    """At ``bus_from`` the bus changes to ``bus_drop`` / ``bus_delay``."""

    def __init__(self, pert: Perturbation) -> None:
        self.pert = pert
        self.changed = pert.bus_from is None

    def before_step(self, k: int, t: float, setup: TeamSetup) -> None:
        p = self.pert
        if not self.changed and p.bus_from is not None and t >= p.bus_from - 1e-12:
            setup.bus.drop_probability = float(p.bus_drop)
            setup.bus.delay = float(p.bus_delay)
            self.changed = True


class MeasurementNoise(TeamHooks):
    """White Gaussian noise on the object velocity the controllers measure (from
    ``noise_from``); logs what they measured."""

    def __init__(self, pert: Perturbation, N: int) -> None:
        self.pert = pert
        self.rng = np.random.default_rng(pert.seed)
        self.std = np.asarray(pert.noise_std, dtype=float)
        self.noisy = bool(np.any(self.std > 0))
        self.measured = np.empty((N, 3))

    def measure(self, k: int, t: float, xdot: FloatArray) -> FloatArray:
        xm = xdot
        if self.noisy and t >= self.pert.noise_from - 1e-12:
            xm = xdot + self.std * self.rng.standard_normal(3)
        self.measured[k] = xm
        return xm


class SafetyProbes(TeamHooks):
    """What :func:`~da3c_opt.reliability.check_safety` needs: each active robot's largest
    (A F_applied)_i / b_i over its current force set and, for fixed sets, the virtual arm's
    largest |bias + Jᵀ F| / τmax; with ``truncate``, a controller error ends the run."""

    needs_force_sets = True

    def __init__(self, case: TeamCase, N: int, truncate: bool) -> None:
        K = case.scenario.n_robots
        self.limits = case.limits
        self.truncate = truncate
        self.poly_ratio = np.zeros((N, K))
        self.virtual_tau_ratio = np.zeros((N, K)) if case.limits is not None else None
        self.error = ""

    def after_robot(
        self, k: int, j: int, out: Any, force_set: tuple[FloatArray, FloatArray] | None
    ) -> None:
        assert force_set is not None
        A, b = force_set
        self.poly_ratio[k, j] = float(np.max((A @ out.F_applied) / b))
        if self.virtual_tau_ratio is not None and self.limits is not None:
            lim = self.limits[j]
            self.virtual_tau_ratio[k, j] = float(
                np.max(np.abs(lim.bias + lim.J.T @ out.F_applied) / lim.tau_max)
            )

    def stop_on_error(self, k: int, t: float, exc: Da3cError) -> bool:
        if self.truncate:
            self.error = f"t = {t:.3f} s: " + " ".join(str(exc).split())[:200]
        return self.truncate


def simulate_perturbed(
    case: TeamCase,
    perturbation: Perturbation | None = None,
    duration: float | None = None,
    optimise: bool = False,
    truncate: bool = False,
) -> PerturbedRun:
    """Simulate ``case``: the team loop :func:`da3c_opt.team.loop.run` with the hooks
    :class:`BusChange`, :class:`MeasurementNoise` and :class:`SafetyProbes` (module docstring).

    Args:
        case: the team.
        perturbation: measurement noise, grasp-point estimate errors, a bus change.
        duration: override of the scenario's duration [s].
        optimise: arms only — null-space manipulability optimisation.
        truncate: when a controller raises a :class:`~da3c_opt.errors.Da3cError` (e.g. its
            gains diverged) after the first step, return the logs of the steps done before it
            with ``error`` set, instead of raising.

    Raises:
        InvalidInputError: a perturbation that does not fit the team.
        Da3cError: from the controllers (e.g. diverged gains) or the capability of an arm.
    """
    t_cpu = time.process_time()
    pert = perturbation or Perturbation()
    setup = build_setup(
        case.scenario,
        case.saturation,
        aware=True,
        optimise=optimise,
        saturation=case.saturation,
        duration=duration,
        force_sets=case.limits,
        arm_tau_max=case.arm_tau_max,
        grasp_error=pert.grasp_error,
    )
    noise = MeasurementNoise(pert, setup.N)
    probes = SafetyProbes(case, setup.N, truncate)
    run = run_team(setup, [BusChange(pert), noise, probes])
    n = run.t.size
    vtau = probes.virtual_tau_ratio
    gains_finite = all(
        all(np.isfinite(g).all() for g in c.gains.as_tuple()) and np.isfinite(c.xdot_ref).all()
        for c in setup.controllers
    )
    return PerturbedRun(
        run=run,
        saturation=case.saturation,
        poly_ratio=probes.poly_ratio[:n],
        virtual_tau_ratio=None if vtau is None else vtau[:n],
        gains_finite=bool(gains_finite),
        xdot_measured=noise.measured[:n],
        cpu_time=time.process_time() - t_cpu,
        error=probes.error,
    )


# --------------------------------------------------------------------------- safety check
@dataclass(frozen=True)
class SafetyReport:
    """The safety property on one run (module docstring, item 1).

    Attributes:
        saturation: ``"box"`` or ``"polytope"``.
        max_force_ratio: largest |F_applied_j| / F_max_j (box) or (A F_applied)_i / b_i
            (polytope) over steps, robots that are on, axes / rows; <= 1 inside.
        max_box_ratio: largest |F_applied_j| / F_max_j (whatever the mode; in the polytope mode
            it may exceed 1, the box is then not the limit).
        max_torque_ratio: arms (and virtual arms of fixed polygons): largest
            |bias + Jᵀ F_applied| / τmax; ``None`` for box-limited robots without a polygon.
        finite: every logged state, force, reference and gain is finite.
        violations: number of (step, robot) samples outside the limits (force or torque).
        mean_abs_error: (x, y) mean |ẋ_o − ẋ_o*| over the run [m/s] (team reference).
        max_error: largest ‖ẋ_o − ẋ_o*‖ (x, y) over the run [m/s].
        messages: deficiency messages published.
    """

    saturation: str
    max_force_ratio: float
    max_box_ratio: float
    max_torque_ratio: float | None
    finite: bool
    violations: int
    mean_abs_error: tuple[float, float]
    max_error: float
    messages: int

    @property
    def ok(self) -> bool:
        """No violation and every state finite."""
        return self.finite and self.violations == 0


def _finite(run: TeamRun) -> bool:
    arrays = [run.pose, run.xdot, run.xdot_ref, run.F_nominal, run.F_bar, run.F_applied]
    arrays += [run.deficiency, run.F_max]
    if run.tau is not None and run.q is not None:
        arrays += [run.tau, run.q]
    return all(bool(np.isfinite(a).all()) for a in arrays)


def check_safety(pr: PerturbedRun) -> SafetyReport:
    """Check the safety property on a run (see :class:`SafetyReport`)."""
    run = pr.run
    act = np.asarray(run.active, dtype=bool)
    finite = _finite(run) and pr.gains_finite and bool(np.isfinite(pr.poly_ratio).all())
    with np.errstate(invalid="ignore", divide="ignore"):
        box = np.where(act[:, :, None], np.abs(run.F_applied) / run.F_max, 0.0)
    box_step = box.max(axis=2)  # (N, K)
    force_step = box_step if pr.saturation == "box" else np.where(act, pr.poly_ratio, 0.0)
    bad = force_step > 1.0 + REL_TOL
    torque = None
    if run.tau is not None and run.tau_max is not None:
        tr = np.abs(run.tau) / run.tau_max[None, :, :]  # (N, K, n)
        tr_step = tr.max(axis=2)
        bad |= tr_step > 1.0 + REL_TOL
        torque = float(tr_step.max())
    elif pr.virtual_tau_ratio is not None:
        vt = np.where(act, pr.virtual_tau_ratio, 0.0)
        bad |= vt > 1.0 + REL_TOL
        torque = float(vt.max())
    e = run.xdot[:, :2] - run.xdot_team_ref[:, :2]
    if finite:
        mean_e = np.abs(e).mean(axis=0)
        max_e = float(np.linalg.norm(e, axis=1).max())
    else:  # never NaN in a result: an infinite error marks the broken run
        mean_e = np.array([math.inf, math.inf])
        max_e = math.inf
    return SafetyReport(
        saturation=pr.saturation,
        max_force_ratio=float(np.nan_to_num(force_step, nan=math.inf).max()),
        max_box_ratio=float(np.nan_to_num(box_step, nan=math.inf).max()),
        max_torque_ratio=torque,
        finite=finite,
        violations=int(np.count_nonzero(bad | ~np.isfinite(force_step))),
        mean_abs_error=(float(mean_e[0]), float(mean_e[1])),
        max_error=max_e,
        messages=int(run.messages),
    )


# --------------------------------------------------------------------------- random teams
def _controller_table(rng: np.random.Generator) -> dict[str, Any]:
    return {
        "gamma_x": 100000.0,
        "gamma_r": 1000.0,
        "gamma_n": 1.0,
        "gamma_phi": 200.0,
        "gamma_f": 50.0,
        "Q": [1.0, 1.0, 1.0],
        "mu": float(rng.uniform(0.5, 2.0)),
        "saturation": "box",
        "rbf_centres": _RBF,
        "rbf_width": 0.5,
    }


def _grasp_angles(rng: np.random.Generator, K: int) -> FloatArray:
    """K angles around the object, at least 40° apart [rad]."""
    for _ in range(100):
        a = np.sort(rng.uniform(0.0, 2 * np.pi, K))
        gaps = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
        if gaps.min() > np.radians(40.0):
            return a
    return np.sort(rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(K) / K)


def _ik_seed(model: str, base: FloatArray, target: FloatArray, s: float) -> FloatArray | None:
    """A 4-DOF planar configuration reaching ``target`` from ``base`` (elbow-zigzag seed as E3,
    damped Gauss-Newton), or None."""
    from da3c_opt.robots import load

    robot = load(model)
    d = target - base
    psi = math.atan2(d[1], d[0])
    q = np.array([psi + s * 1.01, -s * 1.11, -s * 1.24, s * 1.11])
    for _ in range(300):
        err = target - (base + robot.ee_position(q)[:2])
        if np.linalg.norm(err) < 1e-13:
            break
        J = robot.task_jacobian(q)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(2), err)
    err = target - (base + robot.ee_position(q)[:2])
    if np.linalg.norm(err) > 1e-9:
        return None
    sv = np.linalg.svd(robot.task_jacobian(q), compute_uv=False)
    if sv[-1] < 0.05:  # too close to a singular posture [m]
        return None
    return np.asarray(q, dtype=float)


def random_case(
    seed: int,
    duration: float = 2.0,
    arms: bool | None = None,
    delays: Sequence[float] = (0.0, 0.05),
) -> TeamCase:
    """A random team (module docstring), reproducible from ``seed``.

    Ranges (ours): K ∈ {2, …, 5}; object mass U(5, 40) kg, inertia U(1, 30) kg m², sliding
    friction coefficient U(0.02, 0.4) (load model, as E2); initial estimates
    ``nominal_fraction`` U(0.5, 1.5); grasp points at radius U(0.1, 0.3) m, at least 40° apart;
    µ U(0.5, 2), δ = U(0.05, 0.3) · F_max; bus drop ∈ {0, 0.2, 0.5}, delay ∈ ``delays``;
    box or polytope saturation.
    Without arms: reference force F_t* = a sin(ω t + φ), a U(0.5, 8) N per axis (and up to 0.5 N m),
    ω U(0.1, 1.5) rad/s; each robot's force set a random polygon of a virtual 2×4 Jacobian
    (entries U(−0.5, 0.5) m), τmax U(0.3, 1) N m, bias U(−0.5, 0.5) τmax.
    With arms (``planar4_a|b|c``, torque limits U(0.5, 1.5) × the model's): the circle reference
    of radius U(0.02, 0.1) m at U(π/8, π/4) rad/s; bases radially outside the grasp points at
    U(0.4, 0.6) m; a 2-D task so the force limit comes from the arm's capability with its bias.

    Args:
        seed: the draw.
        duration: simulated time [s].
        arms: force arms (True) / fixed sets (False); None: arms with probability 1/3.
        delays: bus delays to draw from [s] (default 0 and 50 ms).
    """
    from da3c_opt.team.scenario import scenario_from_dict

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError("seed", "a non-negative integer", seed)
    dur = as_positive_scalar(duration, "duration")
    rng = np.random.default_rng([int(seed), 6])
    use_arms = bool(rng.random() < 1 / 3) if arms is None else bool(arms)
    K = int(rng.integers(2, 6))
    names = [chr(ord("A") + k) for k in range(K)]
    saturation = str(rng.choice(["box", "polytope"]))
    mass = float(rng.uniform(5.0, 40.0))
    inertia = float(rng.uniform(1.0, 30.0))
    friction = float(rng.uniform(0.02, 0.4))
    frac = float(rng.uniform(0.5, 1.5))
    delta_fraction = float(rng.uniform(0.05, 0.3))
    drop = float(rng.choice([0.0, 0.2, 0.5]))
    delay = float(rng.choice(np.asarray(delays, dtype=float)))
    params: dict[str, Any] = {
        "seed": int(seed),
        "n_robots": K,
        "arms": use_arms,
        "saturation": saturation,
        "mass": mass,
        "inertia": inertia,
        "friction": friction,
        "nominal_fraction": frac,
        "delta_fraction": delta_fraction,
        "drop": drop,
        "delay": delay,
    }
    data: dict[str, Any] = {
        "simulation": {"name": f"random{seed}", "dt": 0.002, "duration": dur},
        "object": {
            "mass": mass,
            "inertia": inertia,
            "friction": friction,
            "friction_model": "load",
        },
        "nominal": {"fraction": frac},
        "controller": _controller_table(rng),
        "bus": {"drop": drop, "delay": delay, "seed": int(seed) % (2**31)},
    }
    params["mu"] = data["controller"]["mu"]
    angles = _grasp_angles(rng, K)
    limits: tuple[FixedLimit, ...] | None = None
    arm_tau: tuple[FloatArray, ...] | None = None
    for _attempt in range(50):
        radii = rng.uniform(0.1, 0.3, K)
        grasp = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        if not use_arms:
            break
        models = [str(m) for m in rng.choice(ARM_MODELS, K)]
        dists = rng.uniform(0.4, 0.6, K)
        bases = grasp + dists[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        q0 = []
        for k in range(K):
            qk = _ik_seed(models[k], bases[k], grasp[k], float(rng.choice([-1.0, 1.0])))
            if qk is None:
                break
            q0.append(qk)
        if len(q0) == K:
            break
        angles = _grasp_angles(rng, K)
    else:
        raise Da3cError(f"random_case({seed}): no reachable arm layout in 50 draws")
    data["team"] = {
        "names": names,
        "grasp_points": grasp.tolist(),
        "delta_fraction": delta_fraction,
    }
    if use_arms:
        radius = float(rng.uniform(0.02, 0.1))
        rate = float(rng.uniform(np.pi / 8, np.pi / 4))
        data["reference"] = {"kind": "circle", "radius": radius, "rate": rate}
        data["arms"] = {
            "models": models,
            "bases": bases.tolist(),
            "q0": [q.tolist() for q in q0],
            "position_gain": 20.0,
            "manipulability_gain": 0.0,
            "damping": 0.001,
            "capability_aspect": "polytope",
        }
        arm_tau = tuple(ARM_TAU[m] * rng.uniform(0.5, 1.5) * np.ones(4) for m in models)
        params.update(reference="circle", radius=radius, rate=rate)
        params["tau_scale_min"] = float(
            min(t[0] / ARM_TAU[m] for t, m in zip(arm_tau, models, strict=True))
        )
    else:
        amp = [float(rng.uniform(0.5, 8.0)), float(rng.uniform(0.5, 8.0))]
        amp.append(float(rng.uniform(0.0, 0.5)))
        omega = [float(v) for v in rng.uniform(0.1, 1.5, 3)]
        phase = [float(v) for v in rng.uniform(0.0, 2 * np.pi, 3)]
        data["reference"] = {"kind": "force", "amplitude": amp, "omega": omega, "phase": phase}
        built = []
        for _k in range(K):
            J = rng.uniform(-0.5, 0.5, (2, 4))
            tau = rng.uniform(0.3, 1.0, 4)
            bias = rng.uniform(-0.5, 0.5, 4) * tau
            built.append(FixedLimit.from_jacobian(J, tau, bias))
        limits = tuple(built)
        data["team"]["F_max"] = [lim.F_max.tolist() for lim in limits]
        params.update(reference="force", amplitude_x=amp[0], amplitude_y=amp[1])
    sc = scenario_from_dict(data, source=f"random:{seed}")
    return TeamCase(
        scenario=sc,
        saturation=saturation,
        limits=limits,
        arm_tau_max=arm_tau,
        seed=int(seed),
        params=params,
    )


@dataclass(frozen=True)
class ScenarioOutcome:
    """One random scenario of the safety campaign: its parameters, report, status, CPU time.

    ``status`` is ``"ok"``, ``"violation"`` (limits or NaN, including in the steps before an
    error) or ``"error: <message>"`` (a :class:`~da3c_opt.errors.Da3cError` stopped the run —
    counted as a failure too; ``report`` then covers the steps done before it, and
    ``params["t_stop"]`` is the last logged time [s]).
    """

    params: dict[str, Any]
    report: SafetyReport | None
    status: str
    cpu_time: float

    def row(self) -> dict[str, Any]:
        """A flat row for a CSV table."""
        out = dict(self.params)
        r = self.report
        out["status"] = self.status
        out["max_force_ratio"] = None if r is None else r.max_force_ratio
        out["max_box_ratio"] = None if r is None else r.max_box_ratio
        out["max_torque_ratio"] = None if r is None else r.max_torque_ratio
        out["violations"] = None if r is None else r.violations
        out["finite"] = None if r is None else r.finite
        out["mean_abs_error_x"] = None if r is None else r.mean_abs_error[0]
        out["mean_abs_error_y"] = None if r is None else r.mean_abs_error[1]
        out["max_error"] = None if r is None else r.max_error
        out["messages"] = None if r is None else r.messages
        out["cpu_time"] = self.cpu_time
        return out


def run_random_scenario(
    seed: int, duration: float = 2.0, delays: Sequence[float] = (0.0, 0.05)
) -> ScenarioOutcome:
    """Draw :func:`random_case` (seed), simulate it and check the safety property."""
    t0 = time.process_time()
    case = random_case(seed, duration, delays=delays)
    try:
        pr = simulate_perturbed(case, truncate=True)
    except Da3cError as exc:
        msg = " ".join(str(exc).split())[:200]
        return ScenarioOutcome(case.params, None, f"error: {msg}", time.process_time() - t0)
    rep = check_safety(pr)
    if not rep.ok:
        status = "violation"
    elif pr.error:
        status = f"error: {pr.error}"
    else:
        status = "ok"
    params = dict(case.params)
    params["t_stop"] = float(pr.run.t[-1]) if pr.error else None
    return ScenarioOutcome(params, rep, status, time.process_time() - t0)


@dataclass(frozen=True)
class CampaignSummary:
    """Summary of a safety campaign over random scenarios.

    Attributes:
        n_scenarios: scenarios run; n_ok, n_violation, n_error: by status.
        violating_samples: total (step, robot) samples outside the limits.
        max_force_ratio, max_torque_ratio: over every scenario (<= 1 means inside).
        error_mean, error_p50, error_p90, error_p99, error_max: distribution over the scenarios
            that completed (status ``"ok"``) of (mean|e_x| + mean|e_y|)/2 [m/s] (``inf`` if none
            did). violating_samples and the ratios also cover the steps of runs stopped by an
            error, before it.
        cpu_time: total CPU time [s].
    """

    n_scenarios: int
    n_ok: int
    n_violation: int
    n_error: int
    violating_samples: int
    max_force_ratio: float
    max_torque_ratio: float
    error_mean: float
    error_p50: float
    error_p90: float
    error_p99: float
    error_max: float
    cpu_time: float


def summarise_campaign(outcomes: Sequence[ScenarioOutcome]) -> CampaignSummary:
    """:class:`CampaignSummary` of a list of outcomes."""
    if not outcomes:
        raise InvalidInputError("outcomes", "at least one scenario outcome", outcomes)
    reps = [o.report for o in outcomes if o.report is not None]
    done = [o.report for o in outcomes if o.report is not None and o.status == "ok"]
    errs = np.array([0.5 * (r.mean_abs_error[0] + r.mean_abs_error[1]) for r in done])
    if errs.size == 0:
        errs = np.array([math.inf])
    torques = [r.max_torque_ratio for r in reps if r.max_torque_ratio is not None]
    return CampaignSummary(
        n_scenarios=len(outcomes),
        n_ok=sum(o.status == "ok" for o in outcomes),
        n_violation=sum(o.status == "violation" for o in outcomes),
        n_error=sum(o.status.startswith("error") for o in outcomes),
        violating_samples=sum(r.violations for r in reps),
        max_force_ratio=max((r.max_force_ratio for r in reps), default=0.0),
        max_torque_ratio=max(torques, default=0.0),
        error_mean=float(errs.mean()),
        error_p50=float(np.percentile(errs, 50)),
        error_p90=float(np.percentile(errs, 90)),
        error_p99=float(np.percentile(errs, 99)),
        error_max=float(errs.max()),
        cpu_time=float(sum(o.cpu_time for o in outcomes)),
    )


# --------------------------------------------------------------------------- faults
#: the fault scenarios (name → short description) of :func:`fault_spec`
FAULTS: dict[str, str] = {
    "none": "no fault (reference run)",
    "robot_off": "robot C switched off",
    "capability_drop": "robot B's force limit to 1/3",
    "mass_jump": "true mass 20 -> 30 kg",
    "friction_drop": "friction coefficient 0.2 -> 0.1",
    "friction_rise": "friction coefficient 0.2 -> 0.3",
    "messages_dropped": "deficiency messages dropped, p = 0.5",
    "messages_delayed": "deficiency messages delayed 50 ms",
    "velocity_noise": "velocity measurement noise, sigma = 0.005 m/s, 0.005 rad/s",
    "grasp_offset": "robot B's grasp-point estimate off by 2 cm (from t = 0)",
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault on a team: events (scenario kinds) and a :class:`Perturbation`.

    Attributes:
        name: key of :data:`FAULTS`; description: what happens.
        t_fault: time of the fault [s] (the grasp-point error is there from t = 0; its
            "before" error comes from the fault-free run).
        events: added to the scenario's events.
        perturbation: noise, grasp error, bus change.
    """

    name: str
    description: str
    t_fault: float
    events: tuple[EventSpec, ...] = ()
    perturbation: Perturbation = field(default_factory=Perturbation)


def fault_spec(name: str, t_fault: float, n_robots: int = 3) -> FaultSpec:
    """The fault ``name`` (see :data:`FAULTS`) at ``t_fault`` [s] for a team of ``n_robots``
    named A, B, C, … (robot B is robot 1, robot C robot 2; needs K >= 3).

    Raises:
        UnknownNameError: not a key of :data:`FAULTS`.
    """
    if name not in FAULTS:
        raise UnknownNameError("fault", name, tuple(FAULTS))
    t = as_positive_scalar(t_fault, "t_fault")
    if n_robots < 3:
        raise InvalidInputError("n_robots", "at least 3 robots (faults act on B and C)", n_robots)
    desc = FAULTS[name]
    ev: tuple[EventSpec, ...] = ()
    pert = Perturbation()
    if name == "robot_off":
        ev = (EventSpec(t=t, kind="robot_off", robot="C"),)
    elif name == "capability_drop":
        ev = (EventSpec(t=t, kind="force_scale", value=1.0 / 3.0, robot="B"),)
    elif name == "mass_jump":
        ev = (EventSpec(t=t, kind="mass", value=30.0),)
    elif name == "friction_drop":
        ev = (EventSpec(t=t, kind="friction", value=0.1),)
    elif name == "friction_rise":
        ev = (EventSpec(t=t, kind="friction", value=0.3),)
    elif name == "messages_dropped":
        pert = Perturbation(bus_from=t, bus_drop=0.5)
    elif name == "messages_delayed":
        pert = Perturbation(bus_from=t, bus_delay=0.05)
    elif name == "velocity_noise":
        pert = Perturbation(noise_std=(0.005, 0.005, 0.005), noise_from=t, seed=1)
    elif name == "grasp_offset":
        ge = np.zeros((n_robots, 2))
        ge[1] = [0.02 / math.sqrt(2.0), 0.02 / math.sqrt(2.0)]  # 2 cm, diagonal
        pert = Perturbation(grasp_error=ge)
    return FaultSpec(name=name, description=desc, t_fault=t, events=ev, perturbation=pert)


@dataclass(frozen=True)
class FaultResult:
    """Outcome of one fault run.

    Attributes:
        name, description: the fault; saturation: ``"box"`` / ``"polytope"``.
        t_fault, duration: [s].
        error_before: mean ‖(e_x, e_y)‖ over [t_fault/2, t_fault) [m/s] (the grasp-point
            fault: the fault-free run over [t_fault, end]).
        error_after: mean ‖(e_x, e_y)‖ over [t_fault, end] [m/s].
        error_late: mean ‖(e_x, e_y)‖ over the last quarter of the run [m/s].
        peak_error: largest 1-s moving mean of ‖e‖ after the fault [m/s].
        deviation_after: mean ‖ẋ_o − ẋ_des‖ (x, y) after the fault, against the unmodified
            desired reference [m/s].
        max_force_ratio: largest applied force over its limit (box |F_j|/F_max_j or polytope
            (A F)_i / b_i); max_torque_ratio: largest |τ_i| / τmax_i of the arms.
        bounded: finite, limits respected, ‖ẋ_o‖ <= ``SPEED_BOUND`` × the largest desired
            speed and ‖e‖ <= ``ERROR_BOUND`` × it, over the whole run.
        messages: deficiency messages published; messages_after: those at or after t_fault
            (a bus fault only acts on these).
    """

    name: str
    description: str
    saturation: str
    t_fault: float
    duration: float
    error_before: float
    error_after: float
    error_late: float
    peak_error: float
    deviation_after: float
    max_force_ratio: float
    max_torque_ratio: float
    bounded: bool
    messages: int
    messages_after: int


#: bounded: ‖ẋ_o‖ never above this multiple of the largest desired speed
SPEED_BOUND = 3.0
#: bounded: ‖e‖ never above this multiple of the largest desired speed
ERROR_BOUND = 2.0


def fault_case(base: Scenario | str, spec: FaultSpec, saturation: str = "box") -> TeamCase:
    """The base scenario (default the E3 arm team) with the fault's events added."""
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario(base) if isinstance(base, str) else base
    events = tuple(sorted((*sc.events, *spec.events), key=lambda e: e.t))
    return TeamCase(scenario=dataclasses.replace(sc, events=events), saturation=saturation)


def _err_norm(run: TeamRun) -> FloatArray:
    return np.asarray(np.linalg.norm(run.xdot[:, :2] - run.xdot_team_ref[:, :2], axis=1))


def run_fault(
    name: str,
    t_fault: float = 10.0,
    duration: float = 30.0,
    saturation: str = "box",
    base: Scenario | str = "e3",
    reference_error: float | None = None,
) -> FaultResult:
    """Run one fault (:data:`FAULTS`) on ``base`` (default E3's arms; without the null-space
    optimisation) and measure it (:class:`FaultResult`).

    Args:
        name: the fault.
        t_fault: fault time [s]; duration: run length [s] (> t_fault).
        saturation: ``"box"`` or ``"polytope"``.
        base: the team (scenario or built-in name).
        reference_error: for ``"grasp_offset"``, the fault-free run's error after t_fault
            (its ``error_before``); computed when None.
    """
    from da3c_opt.team.metrics import moving_mean

    dur = as_positive_scalar(duration, "duration")
    if dur <= t_fault:
        raise InvalidInputError("duration", f"a duration > t_fault = {t_fault} s", duration)
    sc0 = base
    case0 = fault_case(sc0, fault_spec("none", t_fault), saturation)
    spec = fault_spec(name, t_fault, case0.scenario.n_robots)
    case = fault_case(sc0, spec, saturation)
    pr = simulate_perturbed(case, spec.perturbation, duration=dur)
    rep = check_safety(pr)
    run = pr.run
    en = _err_norm(run)
    t = run.t
    after = t >= t_fault - 1e-12
    before = (t >= 0.5 * t_fault - 1e-12) & ~after
    late = t >= t[-1] - 0.25 * (t[-1] - t[0]) - 1e-12
    if name == "grasp_offset":
        if reference_error is None:
            ref_res = run_fault("none", t_fault, dur, saturation, base)
            reference_error = ref_res.error_after
        e_before = float(reference_error)
    else:
        e_before = float(en[before].mean())
    dt = run.dt
    em = moving_mean(en, max(1, int(round(1.0 / dt))))
    vmax = float(np.linalg.norm(run.xdot_des[:, :2], axis=1).max())
    speed = np.linalg.norm(run.xdot[:, :2], axis=1)
    bounded = (
        rep.ok
        and bool(np.all(speed <= SPEED_BOUND * vmax))
        and bool(np.all(en <= ERROR_BOUND * vmax))
    )
    dev = np.linalg.norm(run.xdot[after, :2] - run.xdot_des[after, :2], axis=1).mean()
    finite = rep.finite
    return FaultResult(
        name=name,
        description=spec.description,
        saturation=saturation,
        t_fault=float(t_fault),
        duration=dur,
        error_before=e_before if finite else math.inf,
        error_after=float(en[after].mean()) if finite else math.inf,
        error_late=float(en[late].mean()) if finite else math.inf,
        peak_error=float(em[after].max()) if finite else math.inf,
        deviation_after=float(dev) if finite else math.inf,
        max_force_ratio=rep.max_force_ratio,
        max_torque_ratio=rep.max_torque_ratio if rep.max_torque_ratio is not None else 0.0,
        bounded=bounded,
        messages=rep.messages,
        messages_after=int(run.sent[after].sum()),
    )


def run_faults(
    names: Sequence[str] | None = None,
    t_fault: float = 10.0,
    duration: float = 30.0,
    saturations: Sequence[str] = ("box",),
    base: Scenario | str = "e3",
    on_result: Callable[[FaultResult], None] | None = None,
) -> tuple[FaultResult, ...]:
    """Every fault (default all of :data:`FAULTS`) with every saturation mode."""
    todo = list(FAULTS) if names is None else list(names)
    out = []
    for sat in saturations:
        ref_err = None
        for nm in todo:
            res = run_fault(nm, t_fault, duration, sat, base, reference_error=ref_err)
            if nm == "none":
                ref_err = res.error_after
            out.append(res)
            if on_result is not None:
                on_result(res)
    return tuple(out)


__all__ = [
    "FAULTS",
    "CampaignSummary",
    "FaultResult",
    "FaultSpec",
    "FixedLimit",
    "Perturbation",
    "PerturbedRun",
    "SafetyReport",
    "ScenarioOutcome",
    "TeamCase",
    "check_safety",
    "fault_case",
    "fault_spec",
    "random_case",
    "run_fault",
    "run_faults",
    "run_random_scenario",
    "simulate_perturbed",
    "summarise_campaign",
]
