"""Experiment E1's geometry and kinematic simulation: three planar arms holding an object.

Paper Sec. V-A-1 (``sec:sim_mo``): three 4-DOF planar arms (``planar4_a/b/c``, τ_max 0.8 / 0.6 /
0.6 N·m) hold an object that translates from [0, 0] to [−0.1, −0.2] m. Each end effector is fixed
to a grasp point p_k = p_o + r_k (the object does not rotate, so ẋ_k = v_o,
``eqn:pre vel constraint between target and arms``). The simulation is kinematic at 500 Hz:

    ẋ_k = v_o(t) + K_p (p_k(t) − x_ee)                   (grasp velocity + drift feedback)
    q̇   = J⁺ ẋ_k                                           (without optimisation)
    q̇   = J⁺ ẋ_k + (I − J⁺J) 𝒥^† K_M vec(Log_{M^f}(M_t))   (with; null_space_geometry_tracking)
    q   ← q + q̇ dt                                          (explicit Euler)

or, with ``method = "qp"``, q̇ from the tracking QP with joint position and velocity limits
(for the run without optimisation: the same QP without the tracking cost, i.e. the
minimum-norm q̇ within the limits).

The drift feedback K_p removes the O(dt²) drift of explicit Euler along curved self-motions.

The paper gives no base positions, grasp points, duration or gains: they are ours and live in the
scenario file ``da3c_opt/scenarios/e1.toml`` (copy in ``sims/e1.toml``), read by
:func:`load_e1_scenario`; ``docs/e1.md`` lists them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._toml import strict_table, tomllib
from da3c_opt._validate import FloatArray
from da3c_opt.capability import max_force_along
from da3c_opt.errors import InvalidInputError, ScenarioError
from da3c_opt.geometry.ellipsoids import wfme_matrix
from da3c_opt.geometry.spd import distance
from da3c_opt.geometry.task_ellipsoid import nominal_task_ellipsoid
from da3c_opt.linalg import damped_pinv
from da3c_opt.manipulability.qp import nullspace_tracking_qp
from da3c_opt.manipulability.tracking import scale_target, tracking_velocity_step
from da3c_opt.robots import RobotModel, load
from da3c_opt.robots.ik import position_ik

METHODS = ("law", "qp")
SCENARIO_PATH = Path(__file__).resolve().parent.parent / "scenarios" / "e1.toml"


@dataclass(frozen=True)
class ArmSetup:
    """One arm of E1: name (``"A"``), robot model name, base (2,) [m] world, grasp offset r_k (2,)
    [m] from the object centre, IK seed (4,) [rad]."""

    name: str
    model: str
    base: FloatArray
    grasp: FloatArray
    seed: FloatArray


@dataclass(frozen=True)
class E1Scenario:
    """E1's numbers (see ``da3c_opt/scenarios/e1.toml``).

    Attributes:
        start, goal: (2,) object centre start / end [m].
        duration: motion time [s] (quintic profile, rest to rest).
        dt: control period [s] (1/500).
        F_t: (2,) task force direction (only its direction matters) [N].
        c_f: short/long axis ratio of the nominal task ellipsoid.
        gain: K_M [1/s] (affine-invariant metric, see :mod:`da3c_opt.manipulability.tracking`).
        feedback: K_p [1/s] of the end-effector drift feedback.
        damping: λ [m] of the damped J⁺.
        arms: the three arms.
        method: ``"law"`` — the velocity law (no joint limits), or ``"qp"`` — the QP with joint
            position and velocity limits (:mod:`da3c_opt.manipulability.qp`; its "without" run is
            the same QP without the tracking cost: minimum-norm q̇ within the limits).
    """

    start: FloatArray
    goal: FloatArray
    duration: float
    dt: float
    F_t: FloatArray
    c_f: float
    gain: float
    feedback: float
    damping: float
    arms: tuple[ArmSetup, ...]
    method: str = "law"

    @property
    def steps(self) -> int:
        """Number of control steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))

    def with_duration(self, duration: float) -> E1Scenario:
        """The same scenario with another motion time [s] (> 0)."""
        if not (np.isfinite(duration) and duration > 0):
            raise InvalidInputError("duration", "a positive number of seconds", duration)
        return replace(self, duration=float(duration))

    def with_method(self, method: str) -> E1Scenario:
        """The same scenario with another tracking method (``"law"`` or ``"qp"``)."""
        if method not in METHODS:
            raise InvalidInputError("method", f"one of {list(METHODS)}", method)
        return replace(self, method=method)


def _vec(table: Mapping[str, Any], key: str, path: str, size: int) -> FloatArray:
    if key not in table:
        raise ScenarioError(f"{path}.{key}", "a value (missing)")
    try:
        v = np.asarray(table[key], dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{path}.{key}", f"a list of {size} numbers", table[key]) from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ScenarioError(f"{path}.{key}", f"a list of {size} finite numbers", table[key])
    return v


def _pos(table: Mapping[str, Any], key: str, path: str, allow_zero: bool = False) -> float:
    if key not in table:
        raise ScenarioError(f"{path}.{key}", "a value (missing)")
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ScenarioError(f"{path}.{key}", "a finite number", v)
    if v < 0 or (v == 0 and not allow_zero):
        raise ScenarioError(f"{path}.{key}", "a positive number", v)
    return float(v)


def _keys(table: Any, allowed: set[str], path: str) -> Mapping[str, Any]:
    return strict_table(table, allowed, path, ScenarioError)


def e1_scenario_from_dict(data: Mapping[str, Any]) -> E1Scenario:
    """Build an :class:`E1Scenario` from the parsed TOML (strict: unknown keys are errors).

    Raises:
        ScenarioError: a missing, unknown or malformed entry (names it).
    """
    top = _keys(data, {"simulation", "object", "task", "tracking", "arms"}, "e1")
    sim = _keys(top.get("simulation", {}), {"name", "dt", "duration"}, "simulation")
    obj = _keys(top.get("object", {}), {"start", "goal"}, "object")
    task = _keys(top.get("task", {}), {"F_t", "c_f"}, "task")
    trk = _keys(top.get("tracking", {}), {"gain", "feedback", "damping", "method"}, "tracking")
    method = trk.get("method", "law")
    if method not in METHODS:
        raise ScenarioError("tracking.method", f"one of {list(METHODS)}", method)
    raw_arms = top.get("arms")
    if not isinstance(raw_arms, list) or not raw_arms:
        raise ScenarioError("arms", "an array of tables [[arms]]", raw_arms)
    arms = []
    for i, a in enumerate(raw_arms):
        p = f"arms[{i}]"
        a = _keys(a, {"name", "model", "base", "grasp", "seed"}, p)
        for key in ("name", "model"):
            if not isinstance(a.get(key), str):
                raise ScenarioError(f"{p}.{key}", "a string", a.get(key))
        arms.append(
            ArmSetup(
                name=a["name"],
                model=a["model"],
                base=_vec(a, "base", p, 2),
                grasp=_vec(a, "grasp", p, 2),
                seed=_vec(a, "seed", p, 4),
            )
        )
    c_f = _pos(task, "c_f", "task")
    if c_f > 1.0:
        raise ScenarioError("task.c_f", "a number in (0, 1]", c_f)
    F_t = _vec(task, "F_t", "task", 2)
    if np.linalg.norm(F_t) == 0:
        raise ScenarioError("task.F_t", "a non-zero direction", task["F_t"])
    dt = _pos(sim, "dt", "simulation")
    check_e1_step(dt, _pos(trk, "feedback", "tracking", allow_zero=True), trk.get("gain", 0.0))
    return E1Scenario(
        start=_vec(obj, "start", "object", 2),
        goal=_vec(obj, "goal", "object", 2),
        duration=_pos(sim, "duration", "simulation"),
        dt=dt,
        F_t=F_t,
        c_f=c_f,
        gain=_pos(trk, "gain", "tracking", allow_zero=True),
        feedback=_pos(trk, "feedback", "tracking", allow_zero=True),
        damping=_pos(trk, "damping", "tracking", allow_zero=True),
        arms=tuple(arms),
        method=method,
    )


def check_e1_step(dt: float, feedback: float, gain: Any) -> None:
    """Forward Euler of the drift feedback (K_p [1/s]) and of the tracking law (K_M [1/s]) is
    stable for dt < 2/K_p and dt < 2/K_M (:mod:`da3c_opt.control.guards`)."""
    from da3c_opt.control.guards import EULER_LIMIT, check_step

    rates = (("feedback K_p", feedback), ("gain K_M", gain))
    bounds = [
        (f"1/{what} (the tracking time constant)", 1.0 / float(k), EULER_LIMIT)
        for what, k in rates
        if isinstance(k, (int, float)) and not isinstance(k, bool) and k > 0
    ]
    check_step(dt, bounds, "simulation.dt")


def load_e1_scenario(path: str | Path | None = None) -> E1Scenario:
    """Read E1's scenario TOML (default: the packaged ``scenarios/e1.toml``)."""
    p = Path(path) if path is not None else SCENARIO_PATH
    if not p.is_file():
        raise InvalidInputError("scenario", f"an existing TOML file, got {str(p)!r}", str(p))
    try:
        data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ScenarioError("scenario", f"valid TOML ({exc})", str(p)) from None
    return e1_scenario_from_dict(data)


def quintic(t: float, duration: float) -> tuple[float, float]:
    """Rest-to-rest quintic s(t) in [0, 1] and its rate ṡ [1/s]."""
    s = min(max(t / duration, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration


def object_motion(sc: E1Scenario, t: float) -> tuple[FloatArray, FloatArray]:
    """Object centre (2,) [m] and velocity (2,) [m/s] at time t [s]."""
    s, sd = quintic(t, sc.duration)
    d = sc.goal - sc.start
    return sc.start + s * d, sd * d


def ee_world(robot: RobotModel, base: FloatArray, q: FloatArray) -> FloatArray:
    """End-effector position (2,) [m] in the world (base offset added)."""
    return base + robot.ee_position(q)[:2]


def solve_ik(
    robot: RobotModel, base: FloatArray, target: FloatArray, seed: FloatArray
) -> FloatArray:
    """Configuration (n,) [rad] putting the end effector on ``target`` (2,) [m], by damped Newton
    steps from ``seed`` (keeps the seed's elbow pattern).

    Raises:
        InvalidInputError: the target is out of reach from this seed (error > 1e-10 m).
    """
    q, residual = position_ik(
        robot, target, seed, rows=(0, 1), offset=base, damping=1e-4, max_iter=500
    )
    if residual > 1e-10:
        raise InvalidInputError("arms.base", f"a base from which {robot.name} reaches its grasp")
    return q


@dataclass(frozen=True)
class ArmRun:
    """One arm's time series (T = steps + 1 samples, sample i at t_i = i dt).

    Attributes:
        name: arm name; optimised: with the null-space optimisation.
        t: (T,) [s]; q: (T, n) [rad].
        capability: (T,) max force along F_t (``eq:maximum_force``, zero bias: statics) [N].
        distance: (T,) affine-invariant distance of the WFME to the volume-scaled nominal
            ellipsoid (unitless).
        task_error: (T,) ‖p_k(t) − x_ee‖ [m].
        task_error_max: largest ‖p_k(t) − x_ee‖ over *every* step (not only recorded ones) [m].
    """

    name: str
    optimised: bool
    t: FloatArray
    q: FloatArray
    capability: FloatArray
    distance: FloatArray
    task_error: FloatArray
    task_error_max: float


def capability_along(robot: RobotModel, q: FloatArray, direction: FloatArray) -> float:
    """Max force [N] along ``direction`` at q (closed form, zero bias)."""
    return float(max_force_along(robot.task_jacobian(q), robot.tau_max, direction).magnitude)


def shape_distance(robot: RobotModel, q: FloatArray, M_target: FloatArray) -> float:
    """δ(M^f, M_t scaled to det M^f) (unitless)."""
    M = wfme_matrix(robot.task_jacobian(q), robot.tau_max)
    return float(distance(M, scale_target(M_target, M, "volume")))


def simulate_arm(sc: E1Scenario, arm: ArmSetup, optimise: bool, record_every: int = 1) -> ArmRun:
    """Kinematic simulation of one arm over the object motion (module docstring)."""
    robot = load(arm.model)
    Mt = nominal_task_ellipsoid(sc.F_t, sc.c_f, 2)
    p0, _ = object_motion(sc, 0.0)
    q = solve_ik(robot, arm.base, p0 + arm.grasp, arm.seed)
    gain = sc.gain if optimise else 0.0
    ts, qs, caps, dists, errs = [], [], [], [], []
    n = sc.steps
    emax = 0.0
    for i in range(n + 1):
        t = i * sc.dt
        p, v = object_motion(sc, t)
        e = p + arm.grasp - ee_world(robot, arm.base, q)
        emax = max(emax, float(np.linalg.norm(e)))
        if i % record_every == 0 or i == n:
            ts.append(t)
            qs.append(q.copy())
            caps.append(capability_along(robot, q, sc.F_t))
            dists.append(shape_distance(robot, q, Mt))
            errs.append(float(np.linalg.norm(e)))
        if i == n:
            break
        xdot = v + sc.feedback * e
        if sc.method == "qp":
            dq = nullspace_tracking_qp(
                robot, q, xdot, Mt, gain, dt=sc.dt, tracking_weight=1.0 if optimise else 0.0
            ).dq
        elif optimise:
            dq = tracking_velocity_step(robot, q, xdot, Mt, gain, sc.damping).dq
        else:
            dq = damped_pinv(robot.task_jacobian(q), sc.damping) @ xdot
        q = q + sc.dt * dq
    return ArmRun(
        name=arm.name,
        optimised=optimise,
        t=np.asarray(ts),
        q=np.asarray(qs),
        capability=np.asarray(caps),
        distance=np.asarray(dists),
        task_error=np.asarray(errs),
        task_error_max=emax,
    )


@dataclass(frozen=True)
class E1Result:
    """Both runs of every arm: ``without[k]`` and ``with_[k]`` follow ``scenario.arms``."""

    scenario: E1Scenario
    without: tuple[ArmRun, ...]
    with_: tuple[ArmRun, ...]

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """``{"arms": {name: {capability_with, capability_without, distance_start,
        distance_end, task_error_max}}}`` — capabilities at the end [N], distances of the
        optimised run (unitless), largest task error over both runs [m]."""
        arms: dict[str, dict[str, float]] = {}
        for wo, wi in zip(self.without, self.with_, strict=True):
            arms[wi.name] = {
                "capability_with": float(wi.capability[-1]),
                "capability_without": float(wo.capability[-1]),
                "distance_start": float(wi.distance[0]),
                "distance_end": float(wi.distance[-1]),
                "task_error_max": max(wi.task_error_max, wo.task_error_max),
            }
        return {"arms": arms}


def run_e1(sc: E1Scenario, record_every: int = 1) -> E1Result:
    """Simulate every arm with and without the null-space optimisation."""
    without = tuple(simulate_arm(sc, a, False, record_every) for a in sc.arms)
    with_ = tuple(simulate_arm(sc, a, True, record_every) for a in sc.arms)
    return E1Result(scenario=sc, without=without, with_=with_)


__all__ = [
    "SCENARIO_PATH",
    "METHODS",
    "ArmRun",
    "ArmSetup",
    "E1Result",
    "E1Scenario",
    "capability_along",
    "e1_scenario_from_dict",
    "ee_world",
    "load_e1_scenario",
    "object_motion",
    "quintic",
    "run_e1",
    "shape_distance",
    "simulate_arm",
    "solve_ik",
]
