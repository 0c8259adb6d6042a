"""Scenario files (TOML) for the numeric team experiments E2, E3, E4 → frozen dataclasses.

A scenario file holds every number of an experiment: the ones the paper gives and the ones it
leaves out (gains, grasp points, RBF centres, base placements), so a run is reproducible from the
file alone. Loading is strict: an unknown key, a missing value, a wrong type or a robot count that
does not match the grasp points raises :class:`~da3c_opt.errors.ScenarioError` whose ``argument``
is the dotted name of the field (e.g. ``"team.grasp_points"``).

Layout (see ``da3c_opt/scenarios/e2.toml`` for a commented example)::

    [simulation]  name, dt [s], duration [s]
    [object]      mass [kg], inertia [kg m^2], friction (coefficient), friction_model, xdot0
    [nominal]     fraction (controllers' nominal parameters = fraction × true)
    [reference]   kind = "force" (F_t* = amplitude · sin(omega t + phase)) or
                  kind = "circle" (desired velocity on a circle of radius [m], rate [rad/s])
    [team]        names, grasp_points (K, 2) [m], F_max (K, 2) [N] (omit when [arms] gives the
                  capability), delta_fraction (δ = fraction · F_max)
    [controller]  gains Γx, Γr, Γn, Γφ, Γf, Q (3,), mu, saturation, rbf_centres, rbf_width ...
    [bus]         drop, delay [s], seed
    [arms]        models, bases (K, 2) [m], q0 (K, n) [rad], gains of the arm tracking (E3/E4)
    [[events]]    t [s], kind, value, robot
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._toml import tomllib
from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError, ScenarioError, UnknownNameError
from da3c_opt.team.scenario_fields import FRICTION_MODELS, SATURATIONS
from da3c_opt.team.scenario_fields import arr as _arr
from da3c_opt.team.scenario_fields import check_keys as _check_keys
from da3c_opt.team.scenario_fields import err as _err
from da3c_opt.team.scenario_fields import num as _num
from da3c_opt.team.scenario_fields import string as _str
from da3c_opt.team.scenario_fields import take as _take
from da3c_opt.team.scenario_presets import PRESET_FIELDS, PRESET_NAMES, PresetEntry, read_presets

#: directory of the built-in scenario files (package data)
SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"

#: built-in scenario names (package data ``da3c_opt/scenarios/<name>.toml``)
BUILTIN_SCENARIOS = ("e2", "e3", "e4")

EVENT_KINDS = ("mass", "inertia", "friction", "force_scale", "robot_off")
GRAVITY = 9.81  # [m/s^2] normal load of the "load" friction model
REFERENCE_KINDS = ("force", "circle")


# --------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class PhysicalParams:
    """Parameters of ``eqn:target_dynamic_equation`` (planar): mass [kg], inertia [kg m^2],
    viscous friction µ_l [N s/m] and µ_r [N m s/rad]."""

    mass: float
    inertia: float
    mu_l: float
    mu_r: float

    def scaled(self, factor: float) -> PhysicalParams:
        """Every parameter multiplied by ``factor``."""
        return PhysicalParams(
            self.mass * factor, self.inertia * factor, self.mu_l * factor, self.mu_r * factor
        )


def friction_coefficients(
    friction: float, model: str, mass: float, inertia: float
) -> tuple[float, float]:
    """(µ_l [N s/m], µ_r [N m s/rad]) of the paper's viscous friction F_f = [−µ_l v, −µ_r ω].

    ``model = "load"``: the sliding-friction coefficient c scales with the normal load,
    F_f = −c m_o g v / v₀ with v₀ = 1 m/s, so µ_l = c g m_o and µ_r = c g I_o (A = −c g E);
    ``"viscous"``: µ_l = µ_r = c literally.
    """
    if model == "load":
        return friction * GRAVITY * mass, friction * GRAVITY * inertia
    return friction, friction


@dataclass(frozen=True)
class ObjectSpec:
    """True planar object (x, y, θ): mass [kg], inertia [kg m^2] about z, friction coefficient c
    and its model (:func:`friction_coefficients`), initial velocity xdot0 (3,)."""

    mass: float
    inertia: float
    friction: float
    friction_model: str
    xdot0: FloatArray

    @property
    def params(self) -> PhysicalParams:
        """µ_l, µ_r resolved (``eqn:target_dynamic_equation``)."""
        mu_l, mu_r = friction_coefficients(
            self.friction, self.friction_model, self.mass, self.inertia
        )
        return PhysicalParams(self.mass, self.inertia, mu_l, mu_r)


@dataclass(frozen=True)
class ReferenceSpec:
    """Desired reference.

    ``kind == "force"``: F_t*(t) = amplitude · sin(omega t + phase), (3,) [N, N, N m]; the desired
    velocity is the nominal reference model (``eqn:reference_model``) driven by it.
    ``kind == "circle"``: desired velocity v = radius·rate·(−sin(rate t), cos(rate t)), ω = 0;
    F_t* is computed from the nominal reference model.
    """

    kind: str
    amplitude: FloatArray = field(default_factory=lambda: np.zeros(3))
    omega: FloatArray = field(default_factory=lambda: np.zeros(3))
    phase: FloatArray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0  # [m]
    rate: float = 0.0  # [rad/s]


@dataclass(frozen=True)
class TeamSpec:
    """Robots: names, grasp points r_k (K, 2) [m] in the object frame, fixed per-axis force
    limits F_max (K, 2) [N] (``None`` when each arm's capability gives them) and
    δ = delta_fraction · F_max."""

    names: tuple[str, ...]
    grasp_points: FloatArray
    F_max: FloatArray | None
    delta_fraction: float


@dataclass(frozen=True)
class ControllerSpec:
    """Gains of every robot's adaptive controller (the paper gives none of them)."""

    gamma_x: float
    gamma_r: float
    gamma_n: float
    gamma_phi: float
    gamma_f: float
    Q: FloatArray  # (3,) diagonal of Q
    mu: float
    saturation: str
    rbf_centres: FloatArray | None  # (c, 3) [m/s] centres in velocity space, or None: no RBF
    rbf_width: float  # [m/s]
    #: adaptation law (``control.adaptation.ADAPTATIONS``) and overrides of its parameters:
    #: sigma [1/s], nu [-], kappa [-], leak_window [s], projection_bounds {block: bound}
    adaptation: str = "paper"
    adaptation_params: tuple[tuple[str, Any], ...] = ()
    #: use of the deficiency messages' age (``control.message_age.EXCHANGES``), max age [s]
    exchange: str = "paper"
    max_message_age: float = float("inf")
    #: ``hold`` exchange: prediction window after the last arrival [s], decay time [s]
    message_hold: float = 0.02
    message_hold_decay: float = float("inf")
    #: ``predict`` exchange: rate window [s], rate clip [-] (``control.message_age``)
    message_rate_window: float = 0.01
    message_rate_clip: float = 1.0


@dataclass(frozen=True)
class BusSpec:
    """Communication bus: drop probability, delay [s], random seed."""

    drop: float = 0.0
    delay: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class ArmsSpec:
    """Planar arms holding the object (E3/E4): built-in model names, base positions (K, 2) [m],
    initial configurations (K, n) [rad] (refined by IK onto the grasp points), gains of the arm
    motion: position feedback [1/s], null-space manipulability gain K_M, damping of the
    pseudo-inverses; capability_aspect = "polytope" (box with the polytope's per-axis aspect) or
    "cube"; null_space_period: steps between evaluations of the null-space term."""

    models: tuple[str, ...]
    bases: FloatArray
    q0: tuple[FloatArray, ...]
    position_gain: float
    manipulability_gain: float
    damping: float
    capability_aspect: str
    null_space_period: int = 1


@dataclass(frozen=True)
class EventSpec:
    """A change during the run at time t [s]: ``mass``/``inertia``/``friction`` set the true
    object's parameter to ``value`` (with the "load" friction model µ_l follows the mass);
    ``force_scale`` multiplies robot ``robot``'s force limit by ``value``; ``robot_off``
    switches robot ``robot`` off (it applies no force)."""

    t: float
    kind: str
    value: float = 0.0
    robot: str | None = None


@dataclass(frozen=True)
class Scenario:
    """A complete experiment description (see the module docstring). ``presets``: preset name
    → ``"<section>.<field>"`` → :class:`PresetEntry` (:mod:`da3c_opt.evaluation.presets`)."""

    name: str
    dt: float  # [s]
    duration: float  # [s]
    object: ObjectSpec
    nominal_fraction: float
    reference: ReferenceSpec
    team: TeamSpec
    controller: ControllerSpec
    bus: BusSpec
    arms: ArmsSpec | None
    events: tuple[EventSpec, ...]
    source: str = ""
    presets: Mapping[str, Mapping[str, PresetEntry]] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return len(self.team.names)

    @property
    def nominal_object(self) -> PhysicalParams:
        """The controllers' nominal object: m*, I*, µ_l*, µ_r* = ``nominal_fraction`` × true."""
        return self.object.params.scaled(self.nominal_fraction)


# --------------------------------------------------------------------------- sections
def _simulation(t: Any) -> tuple[str, float, float]:
    t = _check_keys(t, {"name", "dt", "duration"}, "simulation")
    name = _str(_take(t, "name", "simulation"), "simulation.name")
    dt = _num(_take(t, "dt", "simulation"), "simulation.dt", 0.0)
    duration = _num(_take(t, "duration", "simulation"), "simulation.duration", 0.0)
    if duration < dt:
        raise _err("simulation.duration", f"at least one step (>= dt = {dt})", duration)
    return name, dt, duration


def _object(t: Any) -> ObjectSpec:
    p = "object"
    t = _check_keys(t, {"mass", "inertia", "friction", "friction_model", "xdot0"}, p)
    return ObjectSpec(
        mass=_num(_take(t, "mass", p), f"{p}.mass", 0.0),
        inertia=_num(_take(t, "inertia", p), f"{p}.inertia", 0.0),
        friction=_num(_take(t, "friction", p), f"{p}.friction", 0.0),
        friction_model=_str(_take(t, "friction_model", p), f"{p}.friction_model", FRICTION_MODELS),
        xdot0=_arr(_take(t, "xdot0", p, [0.0, 0.0, 0.0]), f"{p}.xdot0", (3,)),
    )


def _nominal(t: Any) -> float:
    t = _check_keys(t, {"fraction"}, "nominal")
    return _num(_take(t, "fraction", "nominal"), "nominal.fraction", 0.0)


def _reference(t: Any) -> ReferenceSpec:
    p = "reference"
    t = _check_keys(t, {"kind", "amplitude", "omega", "phase", "radius", "rate"}, p)
    kind = _str(_take(t, "kind", p), f"{p}.kind", REFERENCE_KINDS)
    if kind == "force":
        for bad in ("radius", "rate"):
            if bad in t:
                raise _err(f"{p}.{bad}", "no such key for kind = 'force'", t[bad])
        return ReferenceSpec(
            kind=kind,
            amplitude=_arr(_take(t, "amplitude", p), f"{p}.amplitude", (3,)),
            omega=_arr(_take(t, "omega", p), f"{p}.omega", (3,)),
            phase=_arr(_take(t, "phase", p, [0.0, 0.0, 0.0]), f"{p}.phase", (3,)),
        )
    for bad in ("amplitude", "omega", "phase"):
        if bad in t:
            raise _err(f"{p}.{bad}", "no such key for kind = 'circle'", t[bad])
    return ReferenceSpec(
        kind=kind,
        radius=_num(_take(t, "radius", p), f"{p}.radius", 0.0),
        rate=_num(_take(t, "rate", p), f"{p}.rate", 0.0),
    )


def _team(t: Any, has_arms: bool) -> TeamSpec:
    p = "team"
    t = _check_keys(t, {"names", "grasp_points", "F_max", "delta_fraction"}, p)
    names_raw = _take(t, "names", p)
    if not isinstance(names_raw, list) or not names_raw:
        raise _err(f"{p}.names", "a non-empty list of robot names", names_raw)
    names = tuple(_str(n, f"{p}.names[{i}]") for i, n in enumerate(names_raw))
    if len(set(names)) != len(names):
        raise _err(f"{p}.names", "distinct names", names_raw)
    K = len(names)
    grasp = _arr(_take(t, "grasp_points", p), f"{p}.grasp_points", (None, 2))
    if grasp.shape[0] != K:
        raise _err(
            f"{p}.grasp_points",
            f"one grasp point per robot ({K} robots in team.names, got {grasp.shape[0]})",
            grasp.tolist(),
        )
    F_max: FloatArray | None = None
    if "F_max" in t:
        F_max = _arr(t["F_max"], f"{p}.F_max", (None, 2), positive=True)
        if F_max.shape[0] != K:
            raise _err(f"{p}.F_max", f"one limit row per robot ({K} robots, got {F_max.shape[0]})")
    elif not has_arms:
        raise _err(f"{p}.F_max", "a value (missing; required when there is no [arms] table)")
    frac = _num(_take(t, "delta_fraction", p), f"{p}.delta_fraction", 0.0)
    if frac >= 1.0:
        raise _err(f"{p}.delta_fraction", "a fraction in (0, 1) (δ < F_max)", frac)
    return TeamSpec(names=names, grasp_points=grasp, F_max=F_max, delta_fraction=frac)


def _controller(t: Any) -> ControllerSpec:
    p = "controller"
    keys = {"gamma_x", "gamma_r", "gamma_n", "gamma_phi", "gamma_f", "Q", "mu", "saturation"}
    keys |= {"rbf_centres", "rbf_width", "adaptation", "exchange", "max_message_age"}
    keys |= {"message_hold", "message_hold_decay", "message_rate_window", "message_rate_clip"}
    keys |= {"sigma", "nu", "kappa", "leak_window", "projection_bounds"}
    t = _check_keys(t, keys, p)
    centres = None
    if "rbf_centres" in t:
        centres = _arr(t["rbf_centres"], f"{p}.rbf_centres", (None, 3))
    return ControllerSpec(
        gamma_x=_num(_take(t, "gamma_x", p), f"{p}.gamma_x", 0.0),
        gamma_r=_num(_take(t, "gamma_r", p), f"{p}.gamma_r", 0.0),
        gamma_n=_num(_take(t, "gamma_n", p), f"{p}.gamma_n", 0.0),
        gamma_phi=_num(_take(t, "gamma_phi", p), f"{p}.gamma_phi", 0.0),
        gamma_f=_num(_take(t, "gamma_f", p), f"{p}.gamma_f", 0.0),
        Q=_arr(_take(t, "Q", p), f"{p}.Q", (3,), positive=True),
        mu=_num(_take(t, "mu", p), f"{p}.mu", 0.0),
        saturation=_str(_take(t, "saturation", p, "box"), f"{p}.saturation", SATURATIONS),
        rbf_centres=centres,
        rbf_width=_num(_take(t, "rbf_width", p, 1.0), f"{p}.rbf_width", 0.0),
        **_adaptation(t),
    )


def _adaptation(t: Mapping[str, Any]) -> dict[str, Any]:
    """The robust-adaptation keys of ``[controller]`` (``docs/robust-adaptation.md``)."""
    from da3c_opt.control.adaptation import ADAPTATIONS, BLOCKS
    from da3c_opt.control.message_age import EXCHANGES

    p = "controller"
    params: list[tuple[str, Any]] = [
        (k, _num(t[k], f"{p}.{k}", 0.0, strict=k == "leak_window"))
        for k in ("sigma", "nu", "kappa", "leak_window")
        if k in t
    ]
    if "projection_bounds" in t:
        raw = _check_keys(t["projection_bounds"], set(BLOCKS), f"{p}.projection_bounds")
        params.append(
            (
                "bounds",
                tuple(
                    (k, _num(v, f"{p}.projection_bounds.{k}", 0.0)) for k, v in sorted(raw.items())
                ),
            )
        )
    name = _str(_take(t, "adaptation", p, "paper"), f"{p}.adaptation", ADAPTATIONS)
    if params and name == "paper":
        key = "projection_bounds" if params[0][0] == "bounds" else params[0][0]
        raise _err(f"{p}.{key}", "nothing with adaptation = 'paper' (it has no parameters)")
    age = _take(t, "max_message_age", p, float("inf"))
    if isinstance(age, bool) or not isinstance(age, (int, float)) or not age > 0:
        raise _err(f"{p}.max_message_age", "a positive age [s] (inf: no limit)", age)
    exchange = _str(_take(t, "exchange", p, "paper"), f"{p}.exchange", EXCHANGES)
    hold = {}
    for key, default in (("message_hold", 0.02), ("message_hold_decay", float("inf"))):
        v = _take(t, key, p, default)
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and v > 0
        if not ok or (key == "message_hold" and v == float("inf")):
            raise _err(f"{p}.{key}", "a positive time [s]", v)
        hold[key] = float(v)
    for key, default in (("message_rate_window", 0.01), ("message_rate_clip", 1.0)):
        v = _take(t, key, p, default)
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and v > 0
        if not ok or (key == "message_rate_window" and v == float("inf")):
            raise _err(
                f"{p}.{key}",
                "a positive finite time [s]"
                if "window" in key
                else "a positive factor (inf: no clip)",
                v,
            )
        hold[key] = float(v)
    return {
        "adaptation": name,
        "adaptation_params": tuple(params),
        "exchange": exchange,
        "max_message_age": float(age),
        **hold,
    }


def _bus(t: Any) -> BusSpec:
    p = "bus"
    t = _check_keys(t, {"drop", "delay", "seed"}, p)
    drop = _num(_take(t, "drop", p, 0.0), f"{p}.drop", 0.0, strict=False)
    if drop >= 1.0:
        raise _err(f"{p}.drop", "a probability in [0, 1)", drop)
    seed = _take(t, "seed", p, 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(f"{p}.seed", "a non-negative integer", seed)
    return BusSpec(
        drop=drop, delay=_num(_take(t, "delay", p, 0.0), f"{p}.delay", 0.0, strict=False), seed=seed
    )


def _arms(t: Any, K: int) -> ArmsSpec:
    p = "arms"
    keys = {"models", "bases", "q0", "position_gain", "manipulability_gain", "damping"}
    keys |= {"capability_aspect", "null_space_period"}
    t = _check_keys(t, keys, p)
    models_raw = _take(t, "models", p)
    if not isinstance(models_raw, list):
        raise _err(f"{p}.models", "a list of built-in robot names", models_raw)
    models = tuple(_str(m, f"{p}.models[{i}]") for i, m in enumerate(models_raw))
    if len(models) != K:
        raise _err(
            f"{p}.models", f"one model per robot ({K} robots, got {len(models)})", models_raw
        )
    bases = _arr(_take(t, "bases", p), f"{p}.bases", (None, 2))
    if bases.shape[0] != K:
        raise _err(f"{p}.bases", f"one base per robot ({K} robots, got {bases.shape[0]})")
    q0_raw = _take(t, "q0", p)
    if not isinstance(q0_raw, list) or len(q0_raw) != K:
        raise _err(f"{p}.q0", f"a list of {K} initial configurations", q0_raw)
    q0 = tuple(_arr(q, f"{p}.q0[{i}]", (None,)) for i, q in enumerate(q0_raw))
    return ArmsSpec(
        models=models,
        bases=bases,
        q0=q0,
        position_gain=_num(_take(t, "position_gain", p), f"{p}.position_gain", 0.0, strict=False),
        manipulability_gain=_num(
            _take(t, "manipulability_gain", p), f"{p}.manipulability_gain", 0.0, strict=False
        ),
        damping=_num(_take(t, "damping", p), f"{p}.damping", 0.0),
        capability_aspect=_str(
            _take(t, "capability_aspect", p, "polytope"),
            f"{p}.capability_aspect",
            ("polytope", "cube"),
        ),
        null_space_period=_int(_take(t, "null_space_period", p, 1), f"{p}.null_space_period"),
    )


def _int(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _err(path, "a positive integer", value)
    return int(value)


def _events(raw: Any, names: tuple[str, ...]) -> tuple[EventSpec, ...]:
    if not isinstance(raw, list):
        raise _err("events", "an array of tables ([[events]])", raw)
    out = []
    for i, ev in enumerate(raw):
        p = f"events[{i}]"
        ev = _check_keys(ev, {"t", "kind", "value", "robot"}, p)
        kind = _str(_take(ev, "kind", p), f"{p}.kind", EVENT_KINDS)
        t = _num(_take(ev, "t", p), f"{p}.t", 0.0, strict=False)
        robot = None
        if kind in ("force_scale", "robot_off"):
            robot = _str(_take(ev, "robot", p), f"{p}.robot", names)
        elif "robot" in ev:
            raise _err(f"{p}.robot", f"no robot for kind = {kind!r}", ev["robot"])
        value = 0.0
        if kind != "robot_off":
            value = _num(_take(ev, "value", p), f"{p}.value", 0.0)
        elif "value" in ev:
            raise _err(f"{p}.value", "no value for kind = 'robot_off'", ev["value"])
        out.append(EventSpec(t=t, kind=kind, value=value, robot=robot))
    return tuple(sorted(out, key=lambda e: e.t))


_TOP = {"simulation", "object", "nominal", "reference", "team", "controller", "bus", "arms"}
_TOP |= {"events", "presets"}


def scenario_from_dict(data: Mapping[str, Any], source: str = "") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML mapping (strict; see the module docstring)."""
    data = _check_keys(data, _TOP, "")
    for key in ("simulation", "object", "nominal", "reference", "team", "controller"):
        _take(data, key, "")
    name, dt, duration = _simulation(data["simulation"])
    has_arms = "arms" in data
    team = _team(data["team"], has_arms)
    arms = _arms(data["arms"], len(team.names)) if has_arms else None
    sc = Scenario(
        name=name,
        dt=dt,
        duration=duration,
        object=_object(data["object"]),
        nominal_fraction=_nominal(data["nominal"]),
        reference=_reference(data["reference"]),
        team=team,
        controller=_controller(data["controller"]),
        bus=_bus(data.get("bus", {})),
        arms=arms,
        events=_events(data.get("events", []), team.names),
        source=source,
        presets=read_presets(data.get("presets", {})),
    )
    check_scenario_step(sc)
    return sc


def check_scenario_step(sc: Scenario) -> None:
    """Refuse a ``simulation.dt`` the integrators cannot handle stably: RK4 of the true object,
    forward Euler of the reference model (nominal object), and the reference's frequencies
    (bounds and their derivation in :mod:`da3c_opt.control.guards`)."""
    from da3c_opt.control.guards import (
        EULER_LIMIT,
        RK4_LIMIT,
        check_step,
        decay_bounds,
        nyquist_bounds,
    )

    o, n, r = sc.object.params, sc.nominal_object, sc.reference
    omegas = list(r.omega) if r.kind == "force" else [r.rate]
    bounds = decay_bounds("object", o.mass, o.inertia, o.mu_l, o.mu_r, RK4_LIMIT)
    bounds += decay_bounds("reference model", n.mass, n.inertia, n.mu_l, n.mu_r, EULER_LIMIT)
    check_step(sc.dt, bounds + nyquist_bounds("reference", omegas), "simulation.dt")


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario from a TOML file path, or a built-in by name (``"e2"``, ``"e3"``, ``"e4"``).

    Raises:
        ScenarioError: malformed file (unknown key, missing value, wrong type or shape, robot count
            not matching the grasp points ...), with ``argument`` = the dotted field name.
        UnknownNameError: neither an existing file nor a built-in name.
    """
    text, source = _read(path_or_name)
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ScenarioError(source, f"valid TOML ({exc})") from None
    return scenario_from_dict(data, source=source)


def _read(path_or_name: str | Path) -> tuple[str, str]:
    if not isinstance(path_or_name, (str, Path)):
        raise InvalidInputError(
            "scenario", "a scenario name or a TOML file path", repr(path_or_name)
        )
    p = Path(path_or_name)
    name = str(path_or_name)
    if p.suffix == ".toml" or (p.is_file() and name not in BUILTIN_SCENARIOS):
        if not p.is_file():
            raise ScenarioError("path", "an existing scenario file", str(p))
        return p.read_text(encoding="utf-8"), str(p)
    if name not in BUILTIN_SCENARIOS:
        raise UnknownNameError("scenario", name, BUILTIN_SCENARIOS)
    return builtin_scenario_text(name), f"builtin:{name}"


def builtin_scenario_text(name: str) -> str:
    """Text of the built-in scenario file ``da3c_opt/scenarios/<name>.toml``."""
    if name not in BUILTIN_SCENARIOS:
        raise UnknownNameError("scenario", name, BUILTIN_SCENARIOS)
    return (SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8")


__all__ = [
    "BUILTIN_SCENARIOS",
    "ArmsSpec",
    "BusSpec",
    "ControllerSpec",
    "EventSpec",
    "ObjectSpec",
    "PRESET_FIELDS",
    "PRESET_NAMES",
    "PresetEntry",
    "PhysicalParams",
    "ReferenceSpec",
    "Scenario",
    "TeamSpec",
    "builtin_scenario_text",
    "load_scenario",
    "scenario_from_dict",
]
