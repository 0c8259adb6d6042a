"""Random teams for the safety property (:func:`random_case`) and campaigns over them."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.reliability.perturbed import (
    FixedLimit,
    TeamCase,
    simulate_perturbed,
)
from da3c_opt.reliability.safety import SafetyReport, check_safety
from da3c_opt.robots.ik import position_ik

ARM_MODELS = ("planar4_a", "planar4_b", "planar4_c")
#: nominal torque limits of the built-in planar arms [N m] (E1)
ARM_TAU = {"planar4_a": 0.8, "planar4_b": 0.6, "planar4_c": 0.6}
#: E2/E3 RBF centres: a 3×3 grid in (v_x, v_y) [m/s]
_RBF = [[a, b, 0.0] for a in (-0.5, 0.0, 0.5) for b in (-0.5, 0.0, 0.5)]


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
    seed = np.array([psi + s * 1.01, -s * 1.11, -s * 1.24, s * 1.11])
    q, residual = position_ik(robot, target, seed, rows=(0, 1), offset=base, tol=1e-13)
    if residual > 1e-9:
        return None
    sv = np.linalg.svd(robot.task_jacobian(q), compute_uv=False)
    if sv[-1] < 0.05:  # too close to a singular posture [m]
        return None
    return np.asarray(q, dtype=float)


def _layout(
    rng: np.random.Generator, K: int, angles: FloatArray, use_arms: bool, seed: int
) -> tuple[FloatArray, list[str], FloatArray, list[FloatArray]]:
    """Grasp points (K, 2) [m] and, with arms, models, bases (K, 2) [m] and initial
    configurations from which every arm reaches its grasp point (up to 50 draws)."""
    models: list[str] = []
    bases = np.zeros((K, 2))
    q0: list[FloatArray] = []
    for _attempt in range(50):
        radii = rng.uniform(0.1, 0.3, K)
        grasp = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        if not use_arms:
            return grasp, models, bases, q0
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
            return grasp, models, bases, q0
        angles = _grasp_angles(rng, K)
    raise Da3cError(f"random_case({seed}): no reachable arm layout in 50 draws")


def _bus_values(values: Sequence[float], name: str, upper: float | None = None) -> FloatArray:
    """A non-empty list of finite values >= 0 (and < ``upper``)."""
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidInputError(name, "a list of numbers", values) from None
    ok = arr.size > 0 and bool(np.all(np.isfinite(arr))) and bool(np.all(arr >= 0.0))
    if ok and upper is not None:
        ok = bool(np.all(arr < upper))
    if not ok:
        rng_txt = f"in [0, {upper})" if upper is not None else "finite and >= 0"
        raise InvalidInputError(name, f"a non-empty list of values {rng_txt}", values)
    return arr


def random_case(
    seed: int,
    duration: float = 2.0,
    arms: bool | None = None,
    delays: Sequence[float] = (0.0, 0.05),
    drops: Sequence[float] = (0.0, 0.2, 0.5),
    adaptation: str = "paper",
    exchange: str = "paper",
) -> TeamCase:
    """A random team (module docstring), reproducible from ``seed``.

    Ranges (ours): K ∈ {2, …, 5}; object mass U(5, 40) kg, inertia U(1, 30) kg m², sliding
    friction coefficient U(0.02, 0.4) (load model, as E2); initial estimates
    ``nominal_fraction`` U(0.5, 1.5); grasp points at radius U(0.1, 0.3) m, at least 40° apart;
    µ U(0.5, 2), δ = U(0.05, 0.3) · F_max; bus drop ∈ ``drops``, delay ∈ ``delays``;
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
        drops: bus drop probabilities to draw from (default 0, 0.2, 0.5).
        adaptation, exchange: every controller's adaptation law and use of message ages
            (``[controller]`` keys; the draw does not depend on them, so the same seed gives
            the same team for every law).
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
    drop = float(rng.choice(_bus_values(drops, "drops", upper=1.0)))
    delay = float(rng.choice(_bus_values(delays, "delays")))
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
        "controller": {**_controller_table(rng), "adaptation": adaptation, "exchange": exchange},
        "bus": {"drop": drop, "delay": delay, "seed": int(seed) % (2**31)},
    }
    params["mu"] = data["controller"]["mu"]
    angles = _grasp_angles(rng, K)
    limits: tuple[FixedLimit, ...] | None = None
    arm_tau: tuple[FloatArray, ...] | None = None
    grasp, models, bases, q0 = _layout(rng, K, angles, use_arms, seed)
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

    def metrics(self, duration: float) -> dict[str, float]:
        """The campaign's per-team values (``campaigns.TEAM_FIELDS``) of a run of ``duration``
        [s]: ``diverged`` 1 when an error stopped it (or no report), ``violating`` 1 on a
        violation, ``error`` (mean |e_x| + mean |e_y|)/2 [m/s] (0 when not finite), the bus
        drawn, ``arms``, the force / torque ratios, ``messages`` and ``t_stop`` [s] (the
        duration when it ran to the end)."""
        rep = self.report
        stopped = self.params.get("t_stop") is not None or rep is None
        finite = rep is not None and rep.finite
        error = 0.5 * (rep.mean_abs_error[0] + rep.mean_abs_error[1]) if finite and rep else 0.0
        return {
            "diverged": float(self.status.startswith("error") or stopped),
            "violating": float(self.status == "violation"),
            "error": float(error),
            "delay": float(self.params["delay"]),
            "drop": float(self.params["drop"]),
            "arms": float(bool(self.params["arms"])),
            "max_force_ratio": float(rep.max_force_ratio) if finite and rep else 0.0,
            "max_torque_ratio": float(rep.max_torque_ratio or 0.0) if finite and rep else 0.0,
            "messages": float(rep.messages) if rep else 0.0,
            "t_stop": float(self.params.get("t_stop") or duration),
        }


def run_random_scenario(
    seed: int,
    duration: float = 2.0,
    delays: Sequence[float] = (0.0, 0.05),
    drops: Sequence[float] = (0.0, 0.2, 0.5),
    adaptation: str = "paper",
    exchange: str = "paper",
    engine: str = "auto",
) -> ScenarioOutcome:
    """Draw :func:`random_case` (seed, same arguments), simulate it (``engine``: as
    :func:`~da3c_opt.reliability.simulate_perturbed`) and check the safety property."""
    t0 = time.process_time()
    case = random_case(
        seed, duration, delays=delays, drops=drops, adaptation=adaptation, exchange=exchange
    )
    try:
        pr = simulate_perturbed(case, truncate=True, engine=engine)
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
    """:class:`CampaignSummary` of a list of outcomes: the counts and the error distribution
    are :func:`da3c_opt.reliability.campaigns.block` of the outcomes' per-team values
    (:meth:`ScenarioOutcome.metrics`), so in-process outcomes and joined result tables are
    summarised by one implementation. ``n_error`` counts the stopped runs that are not
    violations (a violation is counted once, in ``n_violation``)."""
    from da3c_opt.reliability.campaigns import Team, block

    if not outcomes:
        raise InvalidInputError("outcomes", "at least one scenario outcome", outcomes)
    teams = [Team(i, o.metrics(math.nan)) for i, o in enumerate(outcomes)]
    b = block(teams, detail=True)
    err = {k: (math.inf if v is None else v) for k, v in b["error"].items()}
    reps = [o.report for o in outcomes if o.report is not None]
    torques = [r.max_torque_ratio for r in reps if r.max_torque_ratio is not None]
    n_violation = int(b["violating_runs"])
    return CampaignSummary(
        n_scenarios=int(b["scenarios"]),
        n_ok=int(b["completed"]),
        n_violation=n_violation,
        n_error=int(b["scenarios"]) - int(b["completed"]) - n_violation,
        violating_samples=sum(r.violations for r in reps),
        max_force_ratio=max((r.max_force_ratio for r in reps), default=0.0),
        max_torque_ratio=max(torques, default=0.0),
        error_mean=float(err["mean"]),
        error_p50=float(err["p50"]),
        error_p90=float(err["p90"]),
        error_p99=float(err["p99"]),
        error_max=float(err["max"]),
        cpu_time=float(sum(o.cpu_time for o in outcomes)),
    )
