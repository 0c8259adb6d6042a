"""Perturbed team runs: fixed force sets, a team case, the perturbation and its hooks on the
team loop (measurement noise, bus change, safety probes); see :mod:`da3c_opt.reliability`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_vector
from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.reliability.generated_run import generated_reason, run_generated_case
from da3c_opt.team.generated import ENGINES
from da3c_opt.team.logs import TeamRun
from da3c_opt.team.loop import TeamHooks, torque_force_set
from da3c_opt.team.loop import run as run_team
from da3c_opt.team.scenario import Scenario
from da3c_opt.team.setup import TeamSetup, build_setup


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
        bus_drop: drop probability per (step, sender, receiver) link after ``bus_from``.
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


def _setup(case: TeamCase, pert: Perturbation, duration: float | None, optimise: bool) -> TeamSetup:
    """The run of ``case`` under ``pert`` (fresh controllers)."""
    return build_setup(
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


def simulate_perturbed(
    case: TeamCase,
    perturbation: Perturbation | None = None,
    duration: float | None = None,
    optimise: bool = False,
    truncate: bool = False,
    engine: str = "auto",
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
        engine: ``"auto"`` (default) / ``"generated"`` / ``"casadi"``: the generated-code
            engine where it gives the same run
            (:mod:`da3c_opt.reliability.generated_run`), else the team loop; ``"python"``:
            the team loop.

    Raises:
        InvalidInputError: a perturbation that does not fit the team.
        Da3cError: from the controllers (e.g. diverged gains) or the capability of an arm.
    """
    t_cpu = time.process_time()
    pert = perturbation or Perturbation()
    setup = _setup(case, pert, duration, optimise)
    if engine not in ENGINES:
        raise InvalidInputError("engine", f"one of {ENGINES}", engine)
    if engine != "python" and generated_reason(case, pert, duration) is None:
        fast = run_generated_case(case, setup, engine)
        if fast is not None:
            run, poly, vtau, finite = fast
            return PerturbedRun(
                run=run,
                saturation=case.saturation,
                poly_ratio=poly,
                virtual_tau_ratio=vtau,
                gains_finite=finite,
                xdot_measured=run.xdot.copy(),
                cpu_time=time.process_time() - t_cpu,
            )
        # a stopped run: again on the team loop (fresh controllers)
        setup = _setup(case, pert, duration, optimise)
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


__all__ = [
    "BusChange",
    "FixedLimit",
    "MeasurementNoise",
    "Perturbation",
    "PerturbedRun",
    "SafetyProbes",
    "TeamCase",
    "simulate_perturbed",
]
