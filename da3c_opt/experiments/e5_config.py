"""Experiment E5's scenario: the team (:class:`RobotSpec`), every number (:class:`E5Config`) and
the TOML scenario file (:func:`config_from_dict`, :func:`load_config`).

The paper (Sec. V-C) gives 500 Hz, F_max = 10 N, δ = 1, 2, 3 N, the arms' K_p, K_v, the coupling
5000 N/m / 500 N·s/m and a circular task; every other number is our choice, written in
:class:`E5Config` and in ``scenarios/e5.toml`` (a test checks that the two agree).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._toml import check_keys, strict_table
from da3c_opt._validate import as_positive_scalar, as_vector
from da3c_opt.errors import InvalidInputError, ScenarioError, UnknownNameError

#: control modes of the E5 robots
CONTROL_MODES = ("torque", "admittance")


@dataclass(frozen=True)
class RobotSpec:
    """One team member.

    Attributes:
        label: short name (``"A"``) used on the bus and in logs.
        robot: built-in robot name (:func:`da3c_opt.robots.load`).
        control: ``"torque"`` (computed torque) or ``"admittance"``.
        base_position: (3,) world position of the robot's base [m].
        base_yaw: base rotation about z [rad].
        grasp: (3,) grasp point in the object's frame [m] (inside or on the box).
        delta: safety margin δ [N] (both axes).
        f_max: force limit F_max [N] per axis.
    """

    label: str
    robot: str
    control: str
    base_position: tuple[float, float, float]
    base_yaw: float
    grasp: tuple[float, float, float]
    delta: float
    f_max: float = 10.0

    def __post_init__(self) -> None:
        from da3c_opt.robots import builtin_names

        if not isinstance(self.label, str) or not self.label:
            raise InvalidInputError("label", "a non-empty robot label", self.label)
        if self.robot not in builtin_names():
            raise UnknownNameError("robot", str(self.robot), builtin_names())
        if self.control not in CONTROL_MODES:
            raise UnknownNameError("control", str(self.control), CONTROL_MODES)
        as_vector(self.base_position, "base_position", 3)
        as_vector(self.grasp, "grasp", 3)
        f_max = as_positive_scalar(self.f_max, "f_max")
        d = as_positive_scalar(self.delta, "delta")
        if d >= f_max:
            raise InvalidInputError("delta", f"0 < delta < f_max = {f_max} N", self.delta)


def default_robots() -> tuple[RobotSpec, ...]:
    """The paper's team: iiwa (A, δ = 1 N), Panda (B, δ = 2 N), mobile manipulator (C, δ = 3 N)."""
    return (
        RobotSpec("A", "iiwa14", "torque", (-0.8, 0.0, 0.0), 0.0, (-0.2, 0.0, 0.0), 1.0),
        RobotSpec("B", "panda", "torque", (-0.1, 0.75, 0.0), -np.pi / 2, (0.0, 0.2, 0.0), 2.0),
        RobotSpec(
            "C", "mobile_manipulator", "admittance", (0.85, 0.0, 0.0), np.pi, (0.2, 0.0, 0.0), 3.0
        ),
    )


@dataclass(frozen=True)
class E5Config:
    """Every number of E5 (SI). Defaults are the built-in scenario (``scenarios/e5.toml``).

    The paper gives: 500 Hz, F_max = 10 N, δ = 1, 2, 3 N, K_p, K_v of the arms, the coupling
    5000 N/m / 500 N·s/m, a circular task. Everything else is our choice, written here.

    Attributes:
        duration: simulated time [s].
        world: :class:`~da3c_opt.bullet.world.WorldConfig` (true object: 8 kg, Coulomb
            0.02 + viscous 400 N·s/m, 6 N·m·s/rad).
        robots: the team.
        circle_radius, circle_period: desired circle [m], [s]
            (v_x = −r ω sin ωt, v_y = r ω cos ωt, ω_z = 0; ω = 2π / period).
        nominal_mass, nominal_inertia, nominal_mu_l, nominal_mu_r: the controllers' (wrong)
            estimates [kg], [kg·m²], [N·s/m], [N·m·s/rad].
        gamma_x, gamma_r, gamma_n, gamma_phi, gamma_f, Q, mu: adaptive controller parameters.
        aware: ability-aware DA3C (default) or, ``False``, the ability-agnostic baseline (the
            same controller without the deficiency exchange and the modified reference).
        adaptation: every robot's adaptation law, a name of
            :data:`~da3c_opt.control.adaptation.ADAPTATIONS` or an
            :class:`~da3c_opt.control.adaptation.AdaptationLaw` (stored as the law; default
            ``"paper"``: ``eqn:adaptive_law``). The study of the laws under command lag is in
            ``docs/decentralized.md`` (E5 section).
        kp, kv: computed-torque gains of the arms [1/s²], [1/s] (7 each).
        ik_gain: gain pulling the arms' desired joint trajectory onto the grasp point [1/s].
        manipulability_gain: null-space ellipsoid-tracking gain [1/s] (0: plain damped IK).
        manipulability_every: the null-space tracking velocity is recomputed every this many
            steps (default 50: 10 Hz) and held in between (re-projected on the current null
            space every step); it is slow (0.5 /s) and costs ~0.7 ms per evaluation.
        capability_every: F_kmax is recomputed every this many steps (default 10: 50 Hz).
        admittance_mass, admittance_damping: M_a [kg], D_a [N·s/m] of robot C.
        stiffness, damping: coupling [N/m], [N·s/m].
        shutdown: (label, time [s]) of a robot switched off mid-run, or None.
        bus_drop, bus_delay: communication loss probability and delay [s].
        seed: seed of the bus.
    """

    duration: float = 20.0
    world: Any = None
    robots: tuple[RobotSpec, ...] = field(default_factory=default_robots)
    circle_radius: float = 0.1
    circle_period: float = 12.0
    nominal_mass: float = 5.0
    nominal_inertia: float = 0.15
    nominal_mu_l: float = 200.0
    nominal_mu_r: float = 4.0
    gamma_x: float = 6000.0
    gamma_r: float = 15.0
    gamma_n: float = 1.0
    gamma_phi: float = 1.0
    gamma_f: float = 1.0
    Q: float = 100.0
    mu: float = 1.0
    aware: bool = True
    adaptation: Any = "paper"
    kp: tuple[float, ...] = (16.0, 16.0, 16.0, 12.0, 12.0, 12.0, 12.0)
    kv: tuple[float, ...] = (0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.1)
    ik_gain: float = 10.0
    manipulability_gain: float = 0.5
    manipulability_every: int = 50
    capability_every: int = 10
    admittance_mass: float = 2.0
    admittance_damping: float = 120.0
    stiffness: float = 5000.0
    damping: float = 500.0
    shutdown: tuple[str, float] | None = None
    bus_drop: float = 0.0
    bus_delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        from da3c_opt.bullet.world import WorldConfig

        if self.world is None:
            object.__setattr__(self, "world", default_world())
        elif not isinstance(self.world, WorldConfig):
            raise InvalidInputError("world", "a WorldConfig", self.world)
        as_positive_scalar(self.duration, "duration")
        if not self.robots:
            raise InvalidInputError("robots", "at least one robot", self.robots)
        labels = [r.label for r in self.robots]
        if len(set(labels)) != len(labels):
            raise InvalidInputError("robots", "distinct labels", labels)
        for nm in (
            "circle_radius",
            "circle_period",
            "nominal_mass",
            "nominal_inertia",
            "nominal_mu_l",
            "nominal_mu_r",
            "stiffness",
            "admittance_mass",
            "admittance_damping",
        ):
            as_positive_scalar(getattr(self, nm), nm)
        for nm in ("manipulability_every", "capability_every"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInputError(nm, "a positive integer (steps)", v)
        for nm in ("ik_gain", "manipulability_gain", "damping", "bus_delay"):
            as_positive_scalar(getattr(self, nm), nm, allow_zero=True)
        p_drop = as_positive_scalar(self.bus_drop, "bus_drop", allow_zero=True)
        if p_drop >= 1.0:
            raise InvalidInputError("bus_drop", "a probability in [0, 1)", self.bus_drop)
        if not isinstance(self.aware, bool):
            raise InvalidInputError("aware", "true or false", self.aware)
        from da3c_opt.control.adaptation import ADAPTATIONS, AdaptationLaw, as_adaptation

        if not isinstance(self.adaptation, AdaptationLaw) and self.adaptation not in ADAPTATIONS:
            raise UnknownNameError("adaptation", str(self.adaptation), ADAPTATIONS)
        object.__setattr__(self, "adaptation", as_adaptation(self.adaptation))
        if self.shutdown is not None:
            lab, ts = self.shutdown
            if lab not in labels:
                raise UnknownNameError("shutdown", str(lab), labels)
            as_positive_scalar(ts, "shutdown time")


def default_world() -> Any:
    """The built-in world of E5 (true object parameters, unknown to the controllers)."""
    from da3c_opt.bullet.world import WorldConfig

    return WorldConfig(
        object_mass=8.0, lateral_friction=0.02, viscous_linear=400.0, viscous_angular=6.0
    )


# ---------------------------------------------------------------------------------- scenario file
#: TOML section -> {key: E5Config field}
_SECTIONS: dict[str, dict[str, str]] = {
    "simulation": {"duration": "duration"},
    "task": {"circle_radius": "circle_radius", "circle_period": "circle_period"},
    "nominal": {
        "mass": "nominal_mass",
        "inertia": "nominal_inertia",
        "mu_l": "nominal_mu_l",
        "mu_r": "nominal_mu_r",
    },
    "controller": {
        "gamma_x": "gamma_x",
        "gamma_r": "gamma_r",
        "gamma_n": "gamma_n",
        "gamma_phi": "gamma_phi",
        "gamma_f": "gamma_f",
        "Q": "Q",
        "mu": "mu",
        "aware": "aware",
        "adaptation": "adaptation",
    },
    "arms": {
        "kp": "kp",
        "kv": "kv",
        "ik_gain": "ik_gain",
        "manipulability_gain": "manipulability_gain",
        "manipulability_every": "manipulability_every",
        "capability_every": "capability_every",
    },
    "admittance": {"mass": "admittance_mass", "damping": "admittance_damping"},
    "coupling": {"stiffness": "stiffness", "damping": "damping"},
    "bus": {"drop": "bus_drop", "delay": "bus_delay", "seed": "seed"},
}
_WORLD_KEYS = (
    "dt",
    "gravity",
    "surface_size",
    "surface_height",
    "object_size",
    "object_mass",
    "object_start",
    "lateral_friction",
    "viscous_linear",
    "viscous_angular",
)
_ROBOT_KEYS = ("label", "robot", "control", "base_position", "base_yaw", "grasp", "delta", "f_max")


def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def config_from_dict(data: Mapping[str, Any]) -> E5Config:
    """An :class:`E5Config` from the parsed TOML tables (strict: unknown keys are errors).

    Raises:
        ScenarioError: unknown section or key (names it).
        InvalidInputError: a bad value (names the field).
    """
    from da3c_opt.bullet.world import WorldConfig

    check_keys(data, set(_SECTIONS) | {"world", "robots", "shutdown"}, "", ScenarioError)
    kw: dict[str, Any] = {}
    for sec, keys in _SECTIONS.items():
        table = strict_table(data.get(sec, {}), set(keys), sec, ScenarioError)
        for k, v in table.items():
            kw[keys[k]] = _tuple(v)
    if "world" in data:
        wt = strict_table(data["world"], set(_WORLD_KEYS), "world", ScenarioError)
        kw["world"] = WorldConfig(**{k: _tuple(v) for k, v in wt.items()})
    if "robots" in data:
        specs = []
        for i, rt in enumerate(data["robots"]):
            check_keys(rt, set(_ROBOT_KEYS), f"robots[{i}]", ScenarioError)
            missing = [k for k in _ROBOT_KEYS if k not in rt and k != "f_max"]
            if missing:
                raise ScenarioError(f"robots[{i}].{missing[0]}", "a value (missing)")
            specs.append(RobotSpec(**{k: _tuple(v) for k, v in rt.items()}))
        kw["robots"] = tuple(specs)
    if "shutdown" in data:
        sd = data["shutdown"]
        if set(sd) != {"robot", "time"}:
            raise ScenarioError("shutdown", "a table with exactly 'robot' and 'time'", sd)
        kw["shutdown"] = (str(sd["robot"]), float(sd["time"]))
    return E5Config(**kw)


def load_config(path: str | Path | None = None) -> E5Config:
    """The E5 scenario from a TOML file (default: the built-in ``scenarios/e5.toml``)."""
    from da3c_opt._toml import tomllib

    if path is None:
        # located from this file, not importlib.resources: with an editable install
        # resources.files("da3c_opt") fails outside the repo ("MultiplexedPath ...")
        text = (Path(__file__).resolve().parents[1] / "scenarios" / "e5.toml").read_text()
    else:
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError("scenario", f"an existing TOML file, got {str(p)!r}", str(p))
        text = p.read_text()
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ScenarioError("scenario", f"valid TOML ({exc})") from None
    return config_from_dict(data)
