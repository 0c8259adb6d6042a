"""Faults survived on the E3 arm team: :data:`FAULTS`, :func:`fault_spec`, :func:`run_fault`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.reliability.perturbed import (
    Perturbation,
    TeamCase,
    simulate_perturbed,
)
from da3c_opt.reliability.safety import check_safety
from da3c_opt.team.logs import TeamRun
from da3c_opt.team.scenario import EventSpec, Scenario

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
    engine: str = "auto",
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
        engine: ``"auto"`` (default): the generated-code engine where it gives the same run
            (:func:`~da3c_opt.reliability.simulate_perturbed`: the faults that are scenario
            events, with the box saturation), else the team loop; ``"python"``: the team loop.
    """
    from da3c_opt.team.metrics import moving_mean

    dur = as_positive_scalar(duration, "duration")
    if dur <= t_fault:
        raise InvalidInputError("duration", f"a duration > t_fault = {t_fault} s", duration)
    sc0 = base
    case0 = fault_case(sc0, fault_spec("none", t_fault), saturation)
    spec = fault_spec(name, t_fault, case0.scenario.n_robots)
    case = fault_case(sc0, spec, saturation)
    pr = simulate_perturbed(case, spec.perturbation, duration=dur, engine=engine)
    rep = check_safety(pr)
    run = pr.run
    en = _err_norm(run)
    t = run.t
    after = t >= t_fault - 1e-12
    before = (t >= 0.5 * t_fault - 1e-12) & ~after
    late = t >= t[-1] - 0.25 * (t[-1] - t[0]) - 1e-12
    if name == "grasp_offset":
        if reference_error is None:
            ref_res = run_fault("none", t_fault, dur, saturation, base, engine=engine)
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
    engine: str = "auto",
) -> tuple[FaultResult, ...]:
    """Every fault (default all of :data:`FAULTS`) with every saturation mode (``engine``: as
    :func:`run_fault`)."""
    todo = list(FAULTS) if names is None else list(names)
    out = []
    for sat in saturations:
        ref_err = None
        for nm in todo:
            res = run_fault(nm, t_fault, duration, sat, base, ref_err, engine)
            if nm == "none":
                ref_err = res.error_after
            out.append(res)
            if on_result is not None:
                on_result(res)
    return tuple(out)
