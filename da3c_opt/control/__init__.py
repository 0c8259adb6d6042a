"""The DA3C controller (paper Sec. IV): object and reference models, the ability-aware adaptive
controller with µ-modification and deficiency broadcast, the ability-agnostic baseline, the
communication bus, and Lyapunov / ideal-gain helpers."""

from da3c_opt.control.adaptive import (
    AdaptiveConfig,
    AdaptiveController,
    ControllerState,
    ControlOutput,
    Gains,
    Observation,
)
from da3c_opt.control.baseline import AgnosticController, agnostic_config
from da3c_opt.control.bus import CommunicationBus, DeficiencyMessage
from da3c_opt.control.deficiency_problem import DeficiencyResult, deficiency
from da3c_opt.control.exchange import step_team
from da3c_opt.control.ideal_gains import ideal_gains, ideal_gains_for_team, team_matrices
from da3c_opt.control.lyapunov import lyapunov_function, solve_lyapunov
from da3c_opt.control.object_model import (
    ObjectParams,
    generalized_mass,
    grasp_wrench_map,
    input_matrix,
    object_accel,
    planar_object_accel,
    spatial_object_accel,
)
from da3c_opt.control.rbf import RBFConfig, RBFFeatures, rbf_features
from da3c_opt.control.reference import ReferenceModel
from da3c_opt.control.saturation import (
    SaturationResult,
    clip_box,
    clip_polytope,
    erode_polytope,
    mu_modification_box,
    mu_modification_polytope,
    project_onto_polytope,
)

__all__ = [
    "AdaptiveConfig",
    "AdaptiveController",
    "AgnosticController",
    "CommunicationBus",
    "ControlOutput",
    "ControllerState",
    "DeficiencyMessage",
    "DeficiencyResult",
    "Gains",
    "ObjectParams",
    "Observation",
    "RBFConfig",
    "RBFFeatures",
    "ReferenceModel",
    "SaturationResult",
    "agnostic_config",
    "clip_box",
    "clip_polytope",
    "deficiency",
    "erode_polytope",
    "generalized_mass",
    "grasp_wrench_map",
    "ideal_gains",
    "ideal_gains_for_team",
    "input_matrix",
    "lyapunov_function",
    "mu_modification_box",
    "mu_modification_polytope",
    "object_accel",
    "planar_object_accel",
    "project_onto_polytope",
    "rbf_features",
    "solve_lyapunov",
    "spatial_object_accel",
    "step_team",
    "team_matrices",
]
