"""What one team run needs, built once: :class:`TeamSetup` and :func:`build_setup`.

The values enter here, validated (the scenario by its loader, the duration and the overrides by
:func:`build_setup`); the loop (:mod:`da3c_opt.team.loop`) and the generated-code engine
(:mod:`da3c_opt.team.generated`) trust them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.desired import DesiredReference, desired_reference
from da3c_opt.team.plant import PlanarObjectPlant
from da3c_opt.team.scenario import BusSpec, EventSpec, Scenario

if TYPE_CHECKING:
    from da3c_opt.control import AdaptiveController, CommunicationBus
    from da3c_opt.team.arms import ArmSample, PlanarArmTeam


class FixedForceSet(Protocol):
    """A fixed force set of a robot without an arm (e.g.
    :class:`da3c_opt.reliability.FixedLimit`): its per-axis box and its polygon."""

    @property
    def F_max(self) -> FloatArray: ...

    def polytope(self, scale: float = 1.0) -> tuple[FloatArray, FloatArray]: ...


@dataclass
class TeamSetup:
    """One team run, built once by :func:`build_setup` (N samples at t_k = k dt, K robots).

    Attributes:
        scenario: the scenario (its events are applied by the loop).
        variant: label stored in the result.
        aware: DA3C (True) or the ability-agnostic baseline.
        saturation: ``"box"`` or ``"polytope"`` (resolved: the override or the scenario's).
        dt: step [s]; N: number of samples.
        ref: the desired reference (t, ẋ_d, F_t*) of the N samples.
        xdot0: (3,) initial object velocity [m/s, m/s, rad/s].
        plant: the true object (the loop integrates it).
        arms: the planar arms (``None`` without arms); samples: their first sample.
        F_lim0: (K, 2) [N] initial per-axis force limits.
        delta: (K, 2) [N] the constant δ of the robots without arms (``None`` with arms, whose δ
            follows the current F_kmax inside the controller).
        force_sets: fixed force sets of the robots without arms (``None``: the box ``F_lim0``).
        controllers: one adaptive controller per robot.
        bus: the communication bus.
    """

    scenario: Scenario
    variant: str
    aware: bool
    saturation: str
    dt: float
    N: int
    ref: DesiredReference
    xdot0: FloatArray
    plant: PlanarObjectPlant
    arms: PlanarArmTeam | None
    samples: list[ArmSample] | None
    F_lim0: FloatArray
    delta: FloatArray | None
    force_sets: tuple[FixedForceSet, ...] | None
    controllers: list[AdaptiveController]
    bus: CommunicationBus

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.scenario.team.names)

    @property
    def events(self) -> tuple[EventSpec, ...]:
        return tuple(self.scenario.events)


def check_duration(sc: Scenario, duration: float | None) -> float:
    """The run's duration [s]: the scenario's, or ``duration`` (positive, at least dt)."""
    if not isinstance(sc, Scenario):
        raise InvalidInputError(
            "sc", f"a Scenario (see team.scenario.load_scenario), got {type(sc).__name__}"
        )
    dur = sc.duration if duration is None else as_positive_scalar(duration, "duration")
    if not np.isfinite(dur) or dur < sc.dt:
        raise InvalidInputError("duration", f"a duration >= dt = {sc.dt} s", duration)
    return float(dur)


def build_setup(
    sc: Scenario,
    variant: str,
    *,
    duration: float | None = None,
    aware: bool = True,
    saturation: str | None = None,
    bus: BusSpec | None = None,
    optimise: bool = False,
    force_sets: Sequence[FixedForceSet] | None = None,
    arm_tau_max: Sequence[Any] | None = None,
    grasp_error: Any = None,
) -> TeamSetup:
    """Build the run: reference, initial state, plant, arms, limits, δ, controllers, bus.

    Args:
        sc: the scenario; variant: label of the result.
        duration: override the scenario's duration [s].
        aware: DA3C (True) or the ability-agnostic baseline (clipped, no deficiency feedback).
        saturation: ``"box"`` / ``"polytope"`` (default: the scenario's).
        bus: override the scenario's bus (drop, delay, seed).
        optimise: arms only — null-space manipulability optimisation on.
        force_sets: robots without arms — one fixed force set per robot (default: the scenario's
            box ``team.F_max``).
        arm_tau_max: arms — (K, n) torque limits [N m] replacing the models' own.
        grasp_error: (K, 2) [m] added to the controllers' grasp-point estimates (the plant and
            the arms keep the true grasp points).

    Raises:
        InvalidInputError: a duration shorter than dt, a grasp error of the wrong shape.
    """
    from da3c_opt.control import CommunicationBus
    from da3c_opt.team.controllers import make_controller

    dur = check_duration(sc, duration)
    dt = sc.dt
    N = int(round(dur / dt)) + 1
    K = sc.n_robots
    ref = desired_reference(sc.reference, sc.nominal_object, dt, N, sc.object.xdot0)
    xdot0 = sc.object.xdot0 if sc.reference.kind == "force" else ref.xdot_des[0]
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=xdot0)
    arms = None
    samples = None
    if sc.arms is not None:
        from da3c_opt.team.arms import PlanarArmTeam

        arms = PlanarArmTeam(sc.arms, sc.team.grasp_points, plant.pose, optimise=optimise)
        if arm_tau_max is not None:
            for k, tau in enumerate(arm_tau_max):
                arms.robots[k] = arms.robots[k].with_tau_max(tau)
        samples = arms.sample(plant.pose, plant.xdot, dt)
        F_lim0 = np.array([s.F_kmax for s in samples])
    elif force_sets is not None:
        F_lim0 = np.array([fs.F_max for fs in force_sets])
    else:
        assert sc.team.F_max is not None
        F_lim0 = np.array(sc.team.F_max, dtype=float)
    # δ: constant (Appendix A) = fraction × the initial fixed limits; with arms, whose capability
    # changes with the configuration, δ = fraction × the current F_kmax (inside the controller)
    delta = None if arms is not None else sc.team.delta_fraction * F_lim0

    sc_ctrl = sc
    if grasp_error is not None:
        ge = np.asarray(grasp_error)
        if ge.shape != (K, 2):
            raise InvalidInputError("grasp_error", f"shape ({K}, 2)", ge.shape)
        team = dataclasses.replace(sc.team, grasp_points=sc.team.grasp_points + ge)
        sc_ctrl = dataclasses.replace(sc, team=team)
    ctrls = [
        make_controller(
            sc_ctrl,
            k,
            aware=aware,
            saturation=saturation,
            xdot0=xdot0,
            delta=None if delta is None else delta[k],
        )
        for k in range(K)
    ]
    bspec = sc.bus if bus is None else bus
    the_bus = CommunicationBus(
        drop_probability=bspec.drop,
        delay=bspec.delay,
        seed=bspec.seed,
        receivers=sc.team.names,
        dt=dt,
    )
    return TeamSetup(
        scenario=sc,
        variant=variant,
        aware=bool(aware),
        saturation=saturation or sc.controller.saturation,
        dt=dt,
        N=N,
        ref=ref,
        xdot0=np.asarray(xdot0, dtype=float),
        plant=plant,
        arms=arms,
        samples=samples,
        F_lim0=F_lim0,
        delta=delta,
        force_sets=None if force_sets is None else tuple(force_sets),
        controllers=ctrls,
        bus=the_bus,
    )


__all__ = ["FixedForceSet", "TeamSetup", "build_setup", "check_duration"]
