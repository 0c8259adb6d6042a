"""Reliability of the DA3C team: the safety property over random teams, and faults survived.

Two things are measured here:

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

The runs (:func:`simulate_perturbed`) are the team loop :func:`da3c_opt.team.loop.run` —
:func:`~da3c_opt.control.exchange.step_team` with the bus, the RK4 plant, the arms and the
scenario's events — built by :func:`da3c_opt.team.setup.build_setup` with controllers whose
grasp-point estimate may differ from the true grasp point, fixed polygonal force sets for robots
without arms (``simulate`` uses the box there) or other torque limits for the arms, and run with
hooks: noise on the velocity the controllers measure, a change of the bus (loss, delay) at a
given time, and the probes of the safety check. Without perturbation it reproduces ``simulate``
exactly (tested).

Error convention: e = ẋ_o − ẋ_o*, the true object velocity against the reference the team
tracks (mean of the active robots' copies of the modified reference), on x and y [m/s].
"""

from da3c_opt.reliability.faults import (
    FAULTS,
    FaultResult,
    FaultSpec,
    fault_case,
    fault_spec,
    run_fault,
    run_faults,
)
from da3c_opt.reliability.perturbed import (
    FixedLimit,
    Perturbation,
    PerturbedRun,
    TeamCase,
    simulate_perturbed,
)
from da3c_opt.reliability.random_teams import (
    CampaignSummary,
    ScenarioOutcome,
    random_case,
    run_random_scenario,
    summarise_campaign,
)
from da3c_opt.reliability.safety import SafetyReport, check_safety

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
