"""Bad inputs over the whole public API: every case raises the documented ``Da3cError`` subclass
with a message naming the argument.

The suite is a table of :class:`Entry` rows: a callable, a factory of good keyword arguments and,
per argument, the kinds of bad value to try (``KINDS``: NaN, inf, wrong shape, strings, objects,
complex, empty, non-symmetric / non-SPD matrices, negative scalars, unknown names ...). Each bad
value is made from the good one, so a variant differs from a valid call in exactly one argument.
Special cases that are not a transformation of one argument (singular Jacobians, zero
directions, infeasible biases, malformed files) are :class:`Case` rows.

Every entry's good call is also run (``test_good_call_succeeds``): a bad variant only counts
because the same call with the good value passes. ``test_count`` prints the number of cases and
entry points.

To extend: add an ``Entry`` (or ``Case``) to ``ENTRIES`` / ``CASES``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from da3c_opt import capability as cap
from da3c_opt import geometry as geo
from da3c_opt import manipulability as man
from da3c_opt import problems
from da3c_opt.errors import (
    Da3cError,
    InfeasibleError,
    InvalidInputError,
    ScenarioError,
    SolverError,
    UnboundedError,
    UnknownNameError,
)
from da3c_opt.robots import load, planar_arm, planar_arm_urdf

# --------------------------------------------------------------------------- bad-value kinds


def _first(v: Any, x: complex | float) -> Any:
    a = np.array(v, dtype=complex if isinstance(x, complex) else float)
    a.flat[0] = x
    return a


def _longer(v: Any) -> Any:
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return np.array([float(a), 1.0])
    return np.concatenate([a, a[:1]], axis=0)


def _nonsym(v: Any) -> Any:
    a = np.array(v, dtype=float)
    a[0, -1] += 0.5 * (1.0 + abs(a[0, -1]))
    return a


def _nonspd(v: Any) -> Any:
    a = np.array(v, dtype=float)
    return -a  # symmetric, negative definite


def _singular_spd(v: Any) -> Any:
    a = np.array(v, dtype=float)
    return np.zeros_like(a)


#: kind -> transformation of the good value into a bad one
KINDS: dict[str, Callable[[Any], Any]] = {
    "nan": lambda v: _first(v, math.nan),
    "inf": lambda v: _first(v, math.inf),
    "longer": _longer,  # wrong length / shape (one more row)
    "extra_dim": lambda v: np.asarray(v, dtype=float)[None, ...],
    "flat": lambda v: np.ravel(np.asarray(v, dtype=float)),  # matrix given as a vector
    "cols": lambda v: np.asarray(v, dtype=float)[:, :-1],  # one column fewer
    "str": lambda v: "abc",
    "object": lambda v: object(),
    "none": lambda v: None,
    "complex": lambda v: _first(v, 1.0 + 1.0j),
    "empty": lambda v: np.zeros((0,) + np.shape(v)[1:]),
    "negative": lambda v: (
        -np.abs(np.asarray(v, dtype=float)) - 1.0
        if np.ndim(v)
        else -abs(float(v)) - 1.0
        if isinstance(v, (int, float))
        else -1.0
    ),
    "zero": lambda v: np.zeros_like(np.asarray(v, dtype=float)) if np.ndim(v) else 0.0,
    "nonsym": _nonsym,
    "nonspd": _nonspd,
    "singular": _singular_spd,
    "unknown": lambda v: "no_such_name",
    "int_name": lambda v: 42,
    "scalar_nan": lambda v: math.nan,
    "scalar_inf": lambda v: math.inf,
    "bool": lambda v: True,
}

VEC = ("nan", "inf", "longer", "extra_dim", "str", "object", "complex", "empty")
MAT = ("nan", "inf", "flat", "cols", "str", "object", "complex", "empty")
SPD = MAT + ("nonsym", "nonspd", "singular")
SYM = MAT + ("nonsym",)
POS_VEC = VEC + ("negative", "zero")
POS = ("scalar_nan", "scalar_inf", "negative", "str", "object")
NONNEG = ("scalar_nan", "scalar_inf", "negative", "str")
NAME = ("unknown", "int_name")


# --------------------------------------------------------------------------- table


@dataclasses.dataclass(frozen=True)
class Entry:
    """One public entry point: ``fn(**good())`` succeeds; each ``bad[arg]`` kind raises.

    ``exc`` maps an argument to the exception class expected for it (default
    :class:`InvalidInputError`; ``"unknown"`` names default to :class:`UnknownNameError`).
    ``argument`` maps an argument to the name the error must carry (default: itself).
    ``xfail`` maps ``arg`` or ``arg:kind`` to a reason (strict xfail: a known bug in a module
    whose owner is still editing it).
    """

    name: str
    fn: Callable[..., Any]
    good: Callable[[], dict[str, Any]]
    bad: dict[str, tuple[str, ...]]
    exc: dict[str, type[Exception]] = dataclasses.field(default_factory=dict)
    argument: dict[str, str] = dataclasses.field(default_factory=dict)
    xfail: dict[str, str] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Case:
    """One special bad call: ``fn(**kwargs())`` raises ``exc`` naming ``argument``."""

    name: str
    fn: Callable[..., Any]
    kwargs: Callable[[], dict[str, Any]]
    exc: type[Exception]
    argument: str
    xfail: str = ""
    contains: bool = False  # the error's argument is a file path containing ``argument``


@functools.cache
def robot(name: str) -> Any:
    return load(name)


def planar() -> Any:
    return robot("planar4_a")


def panda() -> Any:
    return robot("panda")


def J2() -> np.ndarray:
    r = planar()
    return r.task_jacobian(r.q_home)


def J3() -> np.ndarray:
    r = panda()
    return r.task_jacobian(r.q_home)


def tau3() -> np.ndarray:
    return panda().tau_max.copy()


def bias3() -> np.ndarray:
    r = panda()
    return r.gravity_torque(r.q_home)


def spd2() -> np.ndarray:
    return np.array([[2.0, 0.3], [0.3, 1.0]])


def spd3() -> np.ndarray:
    return np.array([[2.0, 0.3, 0.1], [0.3, 1.0, 0.0], [0.1, 0.0, 1.5]])


def q7() -> np.ndarray:
    return panda().q_home.copy()


def _robot_methods() -> list[Entry]:
    """Every public method of :class:`RobotModel` taking joint-space arrays."""
    out = []
    for rname in ("planar4_a", "panda"):

        def r(rname: str = rname) -> Any:
            return robot(rname)

        def q(rname: str = rname) -> np.ndarray:
            return robot(rname).q_home + 0.1

        def z(rname: str = rname) -> np.ndarray:
            return np.full(robot(rname).n, 0.1)

        out += [
            Entry(
                f"{rname}.jacobian", lambda **k: r().jacobian(**k), lambda: {"q": q()}, {"q": VEC}
            ),
            Entry(
                f"{rname}.task_jacobian",
                lambda **k: r().task_jacobian(**k),
                lambda: {"q": q(), "rows": (0, 1)},
                {"q": VEC, "rows": ("str", "longer_rows", "bad_row", "empty_rows")},
            ),
            Entry(
                f"{rname}.jacobian_dot",
                lambda **k: r().jacobian_dot(**k),
                lambda: {"q": q(), "dq": z()},
                {"q": VEC, "dq": VEC},
            ),
            Entry(
                f"{rname}.jacobian_derivatives",
                lambda **k: r().jacobian_derivatives(**k),
                lambda: {"q": q()},
                {"q": VEC},
            ),
            Entry(
                f"{rname}.mass_matrix",
                lambda **k: r().mass_matrix(**k),
                lambda: {"q": q()},
                {"q": VEC},
            ),
            Entry(
                f"{rname}.bias_torque",
                lambda **k: r().bias_torque(**k),
                lambda: {"q": q(), "dq": z(), "ddq": z()},
                {"q": VEC, "dq": VEC, "ddq": VEC},
            ),
            Entry(
                f"{rname}.gravity_torque",
                lambda **k: r().gravity_torque(**k),
                lambda: {"q": q()},
                {"q": VEC},
            ),
            Entry(
                f"{rname}.nonlinear_effects",
                lambda **k: r().nonlinear_effects(**k),
                lambda: {"q": q(), "dq": z()},
                {"q": VEC, "dq": VEC},
            ),
            Entry(
                f"{rname}.forward_dynamics",
                lambda **k: r().forward_dynamics(**k),
                lambda: {"q": q(), "dq": z(), "tau": z()},
                {"q": VEC, "dq": VEC, "tau": VEC},
            ),
            Entry(
                f"{rname}.frame_pose",
                lambda **k: r().frame_pose(**k),
                lambda: {"q": q()},
                {"q": VEC},
            ),
            Entry(
                f"{rname}.ee_position",
                lambda **k: r().ee_position(**k),
                lambda: {"q": q()},
                {"q": VEC},
            ),
            Entry(
                f"{rname}.with_tau_max",
                lambda **k: r().with_tau_max(**k),
                lambda: {"tau_max": r().tau_max * 0.5},
                {"tau_max": POS_VEC},
            ),
        ]
    return out


KINDS["longer_rows"] = lambda v: (0, 1, 2, 3, 4, 5, 0)
KINDS["bad_row"] = lambda v: (0, 7)
KINDS["empty_rows"] = lambda v: ()


ENTRIES: list[Entry] = [
    # ---------------------------------------------------------------- robots
    Entry(
        "robots.load",
        load,
        lambda: {"name": "planar4_a"},
        {"name": NAME},
        argument={"name": "robot"},
    ),
    Entry(
        "robots.planar_arm",
        planar_arm,
        lambda: {"lengths": [0.3, 0.2], "masses": [1.0, 0.5], "tau_max": [1.0, 0.5]},
        {"lengths": POS_VEC, "masses": POS_VEC, "tau_max": POS_VEC},
    ),
    Entry(
        "robots.planar_arm_urdf",
        planar_arm_urdf,
        lambda: {"lengths": [0.3, 0.2], "masses": [1.0, 0.5]},
        {"lengths": POS_VEC, "masses": POS_VEC},
    ),
    *_robot_methods(),
    # ---------------------------------------------------------------- geometry
    Entry(
        "geometry.force_polytope",
        geo.force_polytope,
        lambda: {"J": J3(), "tau_max": tau3(), "bias": bias3(), "tau_min": -tau3()},
        {"J": MAT, "tau_max": POS_VEC, "bias": VEC, "tau_min": VEC},
    ),
    Entry(
        "geometry.wfme_matrix",
        geo.wfme_matrix,
        lambda: {"J": J3(), "tau_max": tau3(), "damping": 0.0},
        {"J": MAT, "tau_max": POS_VEC, "damping": NONNEG},
    ),
    Entry(
        "geometry.wfme",
        geo.wfme,
        lambda: {"J": J3(), "tau_max": tau3(), "damping": 0.0},
        {"J": MAT, "tau_max": POS_VEC, "damping": NONNEG},
    ),
    Entry(
        "geometry.distance",
        geo.distance,
        lambda: {"A": spd3(), "B": 2.0 * spd3()},
        {"A": SPD, "B": SPD + ("cols",)},
    ),
    Entry(
        "geometry.log_map",
        geo.log_map,
        lambda: {"base": spd3(), "X": 2.0 * spd3()},
        {"base": SPD, "X": SPD},
    ),
    Entry(
        "geometry.exp_map",
        geo.exp_map,
        lambda: {"base": spd3(), "V": np.diag([0.1, -0.2, 0.3])},
        {"base": SPD, "V": SYM},
    ),
    Entry("geometry.mandel", geo.mandel, lambda: {"M": spd3()}, {"M": SYM}),
    Entry(
        "geometry.unmandel",
        geo.unmandel,
        lambda: {"v": np.arange(1.0, 7.0)},
        {"v": ("nan", "inf", "longer", "extra_dim", "str", "object", "complex", "empty")},
    ),
    Entry(
        "geometry.nominal_task_ellipsoid",
        geo.nominal_task_ellipsoid,
        lambda: {"F_t": [1.0, 0.5, 0.0], "c_f": 0.5, "dim": 3},
        {"F_t": VEC + ("zero",), "c_f": POS, "dim": ("str", "negative", "scalar_nan", "bool")},
    ),
    Entry(
        "geometry.nominal_task_ellipsoid_full",
        geo.nominal_task_ellipsoid_full,
        lambda: {"F_t": [1.0, 0.5], "c_f": 0.5, "dim": 2},
        {"F_t": VEC + ("zero",), "c_f": POS},
    ),
    # ---------------------------------------------------------------- capability
    Entry(
        "capability.max_force_along",
        cap.max_force_along,
        lambda: {
            "J": J3(),
            "tau_max": tau3(),
            "direction": [0.0, 0.0, -1.0],
            "bias": bias3(),
            "backend": "closed_form",
            "solver": None,
        },
        {
            "J": MAT,
            "tau_max": POS_VEC,
            "direction": VEC + ("zero",),
            "bias": VEC,
            "backend": NAME,
        },
    ),
    Entry(
        "capability.max_force_along[cvxpy]",
        cap.max_force_along,
        lambda: {
            "J": J3(),
            "tau_max": tau3(),
            "direction": [0.0, 0.0, -1.0],
            "bias": bias3(),
            "backend": "cvxpy",
            "solver": "CLARABEL",
        },
        {"J": ("nan", "cols"), "direction": ("zero",), "solver": NAME},
    ),
    Entry(
        "capability.max_force_closed_form",
        cap.max_force_closed_form,
        lambda: {
            "J": J3(),
            "tau_max": tau3(),
            "direction": [1.0, 0.0, 0.0],
            "bias": bias3(),
            "tau_min": -tau3(),
        },
        {"J": MAT, "tau_max": POS_VEC, "direction": VEC + ("zero",), "bias": VEC, "tau_min": VEC},
    ),
    Entry(
        "capability.max_force_along_batch",
        cap.max_force_along_batch,
        lambda: {
            "J": np.stack([J3(), J3()]),
            "tau_max": tau3(),
            "direction": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
            "bias": np.stack([bias3(), bias3()]),
        },
        {
            "J": ("nan", "inf", "flat", "str", "object", "complex", "empty"),
            "tau_max": POS_VEC,
            "direction": ("nan", "inf", "flat", "str", "complex", "empty", "zero"),
            "bias": ("nan", "inf", "flat", "str", "complex"),
        },
    ),
    Entry(
        "capability.max_box",
        cap.max_box,
        lambda: {"J": J3(), "tau_max": tau3(), "bias": bias3(), "weights": [1.0, 1.0, 2.0]},
        {"J": MAT, "tau_max": POS_VEC, "bias": VEC, "weights": POS_VEC},
    ),
    Entry(
        "capability.capability_from_robot",
        cap.capability_from_robot,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "dq": np.zeros(7),
            "ddq": np.zeros(7),
            "direction": [0.0, 0.0, -1.0],
            "backend": "closed_form",
        },
        {
            "robot": ("str", "object"),
            "q": VEC,
            "dq": VEC,
            "ddq": VEC,
            "direction": VEC + ("zero",),
            "backend": NAME,
        },
    ),
    Entry(
        "capability.get_backend",
        cap.get_backend,
        lambda: {"name": "closed_form"},
        {"name": NAME},
        argument={"name": "backend"},
    ),
    Entry(
        "capability.available_solvers",
        cap.available_solvers,
        lambda: {"backend": "cvxpy"},
        {"backend": NAME},
    ),
    # ---------------------------------------------------------------- manipulability
    Entry(
        "manipulability.force_manipulability_jacobian",
        man.force_manipulability_jacobian,
        lambda: {"robot": panda(), "q": q7(), "rows": (0, 1, 2), "backend": "numeric"},
        {
            "robot": ("str", "object"),
            "q": VEC,
            "rows": ("str", "bad_row", "empty_rows"),
            "backend": NAME,
        },
    ),
    Entry(
        "manipulability.force_manipulability",
        man.force_manipulability,
        lambda: {"robot": panda(), "q": q7(), "damping": 0.0},
        {"robot": ("str",), "q": VEC, "damping": NONNEG},
    ),
    Entry(
        "manipulability.scale_target",
        man.scale_target,
        lambda: {"M_target": spd3(), "M_current": 2.0 * spd3(), "scale": "volume"},
        {"M_target": SPD, "M_current": SPD, "scale": ("unknown",)},
    ),
    Entry(
        "manipulability.nullspace_tracking_velocity",
        man.nullspace_tracking_velocity,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "xdot_task": [0.01, 0.0, 0.0],
            "M_target": spd3(),
            "gain": 1.0,
            "damping": 1e-3,
        },
        {
            "robot": ("str",),
            "q": VEC,
            "xdot_task": VEC,
            "M_target": SPD,
            "gain": POS,
            "damping": NONNEG,
        },
    ),
    Entry(
        "manipulability.build_tracking_qp",
        man.build_tracking_qp,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "xdot_task": [0.01, 0.0, 0.0],
            "M_target": spd3(),
            "dt": 0.002,
            "gain": 1.0,
        },
        {
            "robot": ("str",),
            "q": VEC,
            "xdot_task": VEC,
            "M_target": SPD,
            "dt": POS,
            "gain": POS,
        },
    ),
    Entry(
        "manipulability.nullspace_tracking_qp",
        man.nullspace_tracking_qp,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "xdot_task": [0.01, 0.0, 0.0],
            "M_target": spd3(),
            "dt": 0.002,
            "gain": 1.0,
        },
        {"q": ("nan",), "M_target": ("nonspd",), "dt": ("negative",), "solver": NAME},
    ),
    # ---------------------------------------------------------------- problems
    Entry(
        "problems.load",
        problems.load,
        lambda: {"source": "panda_home"},
        {"source": ("unknown", "int_name", "none")},
        exc={"source": InvalidInputError},
        argument={"source": "problem"},
    ),
]


def _entries_control() -> list[Entry]:
    from da3c_opt import control as ctl

    def nominal() -> Any:
        return ctl.ObjectParams(16.0, 16.0, 0.16, 0.16)

    box = (np.vstack([np.eye(2), -np.eye(2)]), np.ones(4))
    return [
        Entry(
            "control.ObjectParams",
            ctl.ObjectParams,
            lambda: {"mass": 20.0, "inertia": 20.0, "mu_l": 0.2, "mu_r": 0.2},
            {"mass": POS, "inertia": POS, "mu_l": NONNEG, "mu_r": NONNEG},
        ),
        Entry(
            "control.AdaptiveConfig",
            lambda **k: ctl.AdaptiveController(
                "A", [0.5, 0.0], nominal(), ctl.AdaptiveConfig(**k), 3
            ),
            lambda: {
                "gamma_x": 1.0,
                "Q": 1.0,
                "mu": 1.0,
                "delta_fraction": 0.1,
                "saturation": "box",
            },
            {
                "gamma_x": ("scalar_nan", "negative", "str"),
                "Q": ("scalar_nan", "negative", "str"),
                "mu": POS,
                "delta_fraction": ("scalar_nan", "negative"),
                "saturation": NAME,
            },
            exc={"saturation": InvalidInputError},
        ),
        Entry(
            "control.AdaptiveController",
            ctl.AdaptiveController,
            lambda: {
                "name": "A",
                "grasp": [0.5, 0.0],
                "nominal": nominal(),
                "config": ctl.AdaptiveConfig(),
                "n_robots": 3,
            },
            {
                "grasp": ("nan", "inf", "str", "complex", "empty", "extra_dim"),
                "nominal": ("str", "object"),
                "config": ("str", "object"),
                "n_robots": ("negative", "str", "zero"),
            },
        ),
        Entry(
            "control.Observation (via AdaptiveController.step)",
            lambda **k: ctl.AdaptiveController(
                "A", [0.5, 0.0], nominal(), ctl.AdaptiveConfig(), 1
            ).step(ctl.Observation(**k), 0.002),
            lambda: {"t": 0.0, "xdot_o": np.zeros(3), "F_ref": np.zeros(3), "F_max": np.ones(2)},
            {
                "t": ("scalar_nan", "scalar_inf", "str"),
                "xdot_o": VEC,
                "F_ref": VEC,
                "F_max": ("nan", "negative", "str", "complex"),
            },
            argument={"t": "obs", "xdot_o": "obs", "F_ref": "obs", "F_max": "obs"},
        ),
        Entry(
            "control.CommunicationBus",
            ctl.CommunicationBus,
            lambda: {"drop_probability": 0.5, "delay": 0.05},
            {
                "drop_probability": ("scalar_nan", "negative", "longer_prob", "str"),
                "delay": ("scalar_nan", "negative", "str"),
            },
        ),
        Entry(
            "control.clip_box",
            ctl.clip_box,
            lambda: {"F": [2.0, -0.5], "F_max": [1.0, 1.0]},
            {"F": VEC, "F_max": POS_VEC},
        ),
        Entry(
            "control.clip_polytope",
            ctl.clip_polytope,
            lambda: {"F": [2.0, -0.5], "A": box[0], "b": box[1]},
            {"F": VEC, "A": MAT, "b": VEC},
        ),
        Entry(
            "control.erode_polytope",
            ctl.erode_polytope,
            lambda: {"A": box[0], "b": box[1], "delta": np.full(2, 0.1)},
            {"A": MAT, "b": VEC, "delta": ("nan", "negative", "str", "longer")},
        ),
        Entry(
            "control.mu_modification_box",
            ctl.mu_modification_box,
            lambda: {"F": [2.0, -0.5], "F_max": [1.0, 1.0], "delta": [0.1, 0.1], "mu": 1.0},
            {"F": VEC, "F_max": POS_VEC, "delta": ("nan", "negative", "longer"), "mu": POS},
        ),
        Entry(
            "control.project_onto_polytope",
            ctl.project_onto_polytope,
            lambda: {"A": box[0], "b": box[1], "x": [2.0, 0.3]},
            {"A": MAT, "b": VEC, "x": VEC},
        ),
        Entry(
            "control.grasp_wrench_map",
            ctl.grasp_wrench_map,
            lambda: {"r_k": [0.5, 0.0], "planar": True},
            {"r_k": ("nan", "inf", "longer", "str", "complex", "empty")},
        ),
        Entry(
            "control.solve_lyapunov",
            ctl.solve_lyapunov,
            lambda: {"A_star": -np.eye(3), "Q": np.eye(3)},
            {"A_star": MAT + ("unstable",), "Q": SPD},
        ),
        Entry(
            "control.lyapunov_function",
            ctl.lyapunov_function,
            lambda: {"e": [0.1, 0.2, 0.0], "P": spd3()},
            {"e": VEC, "P": SPD},
        ),
        Entry(
            "control.RBFConfig",
            ctl.RBFConfig,
            lambda: {"centres": np.zeros((2, 2)), "widths": [0.1, 0.2]},
            {"centres": ("nan", "str", "complex", "empty"), "widths": POS_VEC},
        ),
        Entry(
            "control.planar_object_accel",
            ctl.planar_object_accel,
            lambda: {"params": nominal(), "xdot": np.zeros(3), "wrench": np.ones(3)},
            {"params": ("str",), "xdot": VEC, "wrench": VEC},
        ),
    ]


KINDS["longer_prob"] = lambda v: 1.5
KINDS["unstable"] = lambda v: np.eye(np.shape(v)[0])


def _entries_hardware() -> list[Entry]:
    from da3c_opt.control.admittance import AdmittanceController, AdmittanceGains
    from da3c_opt.control.computed_torque import (
        ComputedTorqueController,
        ComputedTorqueGains,
        critically_damped_gains,
    )

    def ct() -> Any:
        return ComputedTorqueController(panda(), critically_damped_gains(np.full(7, 16.0)))

    def adm() -> Any:
        return AdmittanceController(panda(), AdmittanceGains(), 0.002, q7())

    z7 = np.zeros(7)
    return [
        Entry(
            "control.ComputedTorqueGains.create",
            ComputedTorqueGains.create,
            lambda: {"kp": np.full(7, 16.0), "kv": np.full(7, 8.0), "n": 7},
            {"kp": POS_VEC, "kv": VEC + ("negative",)},
        ),
        Entry(
            "control.critically_damped_gains",
            critically_damped_gains,
            lambda: {"kp": np.full(7, 16.0)},
            {"kp": ("nan", "inf", "extra_dim", "str", "object", "complex", "empty", "negative")},
        ),
        Entry(
            "control.ComputedTorqueController",
            ComputedTorqueController,
            lambda: {"robot": panda(), "gains": critically_damped_gains(np.full(7, 16.0))},
            {"robot": ("str",), "gains": ("str", "object")},
        ),
        Entry(
            "ComputedTorqueController.command",
            lambda **k: ct().command(**k),
            lambda: {
                "q": q7(),
                "dq": z7,
                "q_d": q7(),
                "dq_d": z7,
                "ddq_d": z7,
                "F_cmd": np.ones(3),
            },
            {"q": VEC, "dq": VEC, "q_d": VEC, "dq_d": VEC, "ddq_d": VEC, "F_cmd": VEC},
        ),
        Entry(
            "control.AdmittanceGains",
            AdmittanceGains,
            lambda: {"mass": 2.0, "damping": 120.0, "ik_gain": 20.0},
            {"mass": POS, "damping": POS, "ik_gain": POS},
        ),
        Entry(
            "control.AdmittanceController",
            AdmittanceController,
            lambda: {"robot": panda(), "gains": AdmittanceGains(), "dt": 0.002, "q0": q7()},
            {"robot": ("str",), "gains": ("str",), "dt": POS, "q0": VEC},
        ),
        Entry(
            "AdmittanceController.step",
            lambda **k: adm().step(**k),
            lambda: {"F_des": np.ones(3), "F_meas": np.zeros(3)},
            {"F_des": VEC, "F_meas": VEC},
        ),
    ]


def _entries_sim() -> list[Entry]:
    from da3c_opt.experiments import e5
    from da3c_opt.sweep import get_target, load_spec
    from da3c_opt.team import scenario

    return [
        Entry(
            "team.scenario.load_scenario",
            scenario.load_scenario,
            lambda: {"path_or_name": "e2"},
            {"path_or_name": ("unknown", "int_name")},
            exc={"path_or_name": InvalidInputError},
            argument={"path_or_name": "scenario"},
        ),
        Entry(
            "experiments.e5.E5Config",
            e5.E5Config,
            lambda: {"duration": 1.0, "circle_radius": 0.1, "bus_drop": 0.0},
            {
                "duration": POS,
                "circle_radius": POS,
                "bus_drop": ("scalar_nan", "negative", "longer_prob"),
            },
        ),
        Entry(
            "sweep.get_target",
            get_target,
            lambda: {"name": "capability"},
            {"name": NAME},
            argument={"name": "target"},
        ),
        Entry(
            "sweep.load_spec",
            load_spec,
            lambda: {"spec": "capability_planar"},
            {"spec": ("unknown",)},
            exc={"spec": InvalidInputError},
        ),
    ]


def _entries_more() -> list[Entry]:
    """Methods of result objects, the team simulator, sweep specs, gains and RBF grids."""
    import tomllib

    from da3c_opt import control as ctl
    from da3c_opt.sweep import spec_from_dict
    from da3c_opt.team import loop as team
    from da3c_opt.team import scenario

    def poly() -> Any:
        return geo.force_polytope(J3(), tau3(), bias3())

    spec = tomllib.loads(
        Path(__import__("da3c_opt.sweep", fromlist=["x"]).__file__)
        .with_name("specs")
        .joinpath("capability_planar.toml")
        .read_text()
    )
    true = ctl.ObjectParams(20.0, 20.0, 0.2, 0.2)
    return [
        Entry(
            "ForcePolytope.support",
            lambda **k: poly().support(**k),
            lambda: {"direction": [1.0, 0.0, 0.0]},
            {"direction": VEC + ("zero",)},
        ),
        Entry(
            "ForcePolytope.contains",
            lambda **k: poly().contains(**k),
            lambda: {"F": [1.0, 0.0, 0.0]},
            {"F": VEC},
        ),
        Entry(
            "control.RBFConfig.grid",
            ctl.RBFConfig.grid,
            lambda: {"lows": [-0.1, -0.1], "highs": [0.1, 0.1], "counts": [3, 3]},
            {"lows": ("nan", "str", "longer"), "highs": ("nan", "inf"), "counts": ("negative",)},
        ),
        Entry(
            "control.ideal_gains_for_team",
            ctl.ideal_gains_for_team,
            lambda: {
                "true_params": true,
                "nominal": true.scaled(0.8),
                "grasps": [[0.5, 0.0], [-0.25, 0.4]],
                "planar": True,
            },
            {"true_params": ("str",), "grasps": ("nan", "empty", "str")},
        ),
        Entry(
            "team.loop.simulate",
            team.simulate,
            lambda: {
                "sc": scenario.load_scenario("e2"),
                "variant": "aware",
                "duration": 0.01,
            },
            {"sc": ("str",), "duration": ("scalar_nan", "negative", "zero", "str")},
        ),
        Entry(
            "bullet.world.WorldConfig",
            lambda **k: __import__("da3c_opt.bullet.world", fromlist=["x"]).WorldConfig(**k),
            lambda: {"dt": 0.002, "object_mass": 4.0, "lateral_friction": 0.05},
            {"dt": POS, "object_mass": POS, "lateral_friction": NONNEG},
        ),
        Entry(
            "experiments.e1.load_e1_scenario",
            lambda **k: __import__("da3c_opt.experiments.e1", fromlist=["x"]).load_e1_scenario(**k),
            lambda: {"path": None},
            {"path": ("unknown",)},
            exc={"path": InvalidInputError},
            argument={"path": "scenario"},
        ),
        Entry(
            "sweep.spec_from_dict",
            spec_from_dict,
            lambda: {"data": dict(spec)},
            {"data": ("str", "none")},
            argument={"data": "spec"},
        ),
    ]


ENTRIES += _entries_control() + _entries_hardware() + _entries_sim() + _entries_more()


# --------------------------------------------------------------------------- special cases


def _tmp_file(text: str, suffix: str = ".toml") -> Path:
    import tempfile

    fd, name = tempfile.mkstemp(suffix=suffix, prefix="da3c_bad_")
    with open(fd, "w", encoding="utf-8") as f:
        f.write(text)
    return Path(name)


MALFORMED_TOML = 'q = [0.0, 1.0\ndirection = "x'
PANDA_TOML = Path(problems.builtin_problem_path("panda_home")).read_text()


def _problem_dict(**changes: Any) -> dict[str, Any]:
    import tomllib

    raw = tomllib.loads(PANDA_TOML)
    for k, v in changes.items():
        if v is ...:
            raw.pop(k)
        else:
            raw[k] = v
    return raw


def _singular_J() -> np.ndarray:
    J = J3().copy()
    J[2] = 0.0  # no joint moves the end effector along z: J^T F = 0 for F = e_z
    return J


CASES: list[Case] = [
    # singular Jacobians: never a NaN
    Case(
        "max_force_along: rank-deficient J, direction in the null space of J^T",
        cap.max_force_along,
        lambda: {"J": _singular_J(), "tau_max": tau3(), "direction": [0.0, 0.0, 1.0]},
        UnboundedError,
        "J",
    ),
    Case(
        "max_force_along[cvxpy]: rank-deficient J",
        cap.max_force_along,
        lambda: {
            "J": _singular_J(),
            "tau_max": tau3(),
            "direction": [0.0, 0.0, 1.0],
            "backend": "cvxpy",
            "solver": "CLARABEL",
        },
        UnboundedError,
        "J",
    ),
    Case(
        "max_force_along_batch: rank-deficient J",
        cap.max_force_along_batch,
        lambda: {"J": _singular_J()[None], "tau_max": tau3(), "direction": [[0.0, 0.0, 1.0]]},
        UnboundedError,
        "J",
    ),
    Case(
        "wfme_matrix: rank-deficient J without damping",
        geo.wfme_matrix,
        lambda: {"J": _singular_J(), "tau_max": tau3(), "damping": 0.0},
        UnboundedError,
        "J",
    ),
    Case(
        "force_polytope: rank-deficient J (unbounded polytope)",
        geo.force_polytope,
        lambda: {"J": _singular_J(), "tau_max": tau3()},
        UnboundedError,
        "J",
    ),
    # infeasible biases: the bias alone exceeds the torque limits
    Case(
        "max_force_along: bias beyond tau_max",
        cap.max_force_along,
        lambda: {"J": J3(), "tau_max": tau3(), "direction": [1.0, 0, 0], "bias": 2 * tau3()},
        InfeasibleError,
        "bias",
    ),
    Case(
        "max_force_along[cvxpy]: bias beyond tau_max",
        cap.max_force_along,
        lambda: {
            "J": J3(),
            "tau_max": tau3(),
            "direction": [1.0, 0, 0],
            "bias": 2 * tau3(),
            "backend": "cvxpy",
            "solver": "CLARABEL",
        },
        InfeasibleError,
        "bias",
    ),
    Case(
        "max_force_along_batch: bias beyond tau_max",
        cap.max_force_along_batch,
        lambda: {
            "J": J3()[None],
            "tau_max": tau3(),
            "direction": [[1.0, 0, 0]],
            "bias": [2 * tau3()],
        },
        InfeasibleError,
        "bias",
    ),
    Case(
        "max_box: bias beyond tau_max",
        cap.max_box,
        lambda: {"J": J3(), "tau_max": tau3(), "bias": 2 * tau3()},
        InfeasibleError,
        "bias",
    ),
    Case(
        "force_polytope: bias beyond tau_max",
        geo.force_polytope,
        lambda: {"J": J3(), "tau_max": tau3(), "bias": 2 * tau3()},
        InfeasibleError,
        "bias",
    ),
    Case(
        "force_polytope: tau_min above tau_max",
        geo.force_polytope,
        lambda: {"J": J3(), "tau_max": tau3(), "tau_min": 2 * tau3()},
        InvalidInputError,
        "tau_min",
    ),
    Case(
        "capability_from_robot: motion whose bias exceeds tau_max",
        cap.capability_from_robot,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "dq": np.zeros(7),
            "ddq": np.full(7, 1e4),
            "direction": [1.0, 0.0, 0.0],
        },
        InfeasibleError,
        "bias",
    ),
    # problem files
    Case(
        "problems.load: nonexistent file",
        problems.load,
        lambda: {"source": "/nonexistent/dir/problem.toml"},
        ScenarioError,
        "/nonexistent/dir/problem.toml",
        contains=True,
    ),
    Case(
        "problems.load: malformed TOML",
        problems.load,
        lambda: {"source": str(_tmp_file(MALFORMED_TOML))},
        ScenarioError,
        "da3c_bad_",
        contains=True,
    ),
    Case(
        "problems.parse: unknown key",
        problems.parse,
        lambda: {"raw": _problem_dict(colour="red")},
        ScenarioError,
        "colour",
    ),
    Case(
        "problems.parse: missing direction",
        problems.parse,
        lambda: {"raw": _problem_dict(direction=...)},
        ScenarioError,
        "direction",
    ),
    Case(
        "problems.parse: zero direction",
        problems.parse,
        lambda: {"raw": _problem_dict(direction=[0.0, 0.0, 0.0])},
        ScenarioError,
        "direction",
    ),
    Case(
        "problems.parse: q of the wrong length",
        problems.parse,
        lambda: {"raw": _problem_dict(q=[0.0, 1.0])},
        ScenarioError,
        "q",
    ),
    Case(
        "problems.parse: q as a string",
        problems.parse,
        lambda: {"raw": _problem_dict(q="zero")},
        ScenarioError,
        "q",
    ),
    Case(
        "problems.parse: NaN in dq",
        problems.parse,
        lambda: {"raw": _problem_dict(dq=[math.nan] * 7)},
        ScenarioError,
        "dq",
    ),
    Case(
        "problems.parse: unknown robot",
        problems.parse,
        lambda: {"raw": _problem_dict(robot="r2d2")},
        UnknownNameError,
        "robot",
    ),
    Case(
        "problems.parse: negative tau_max",
        problems.parse,
        lambda: {"raw": _problem_dict(tau_max=[-1.0] * 7)},
        ScenarioError,
        "tau_max",
    ),
    Case(
        "problems.parse: bias beyond the limits (ddq huge)",
        lambda **k: problems.parse(**k).solve(),
        lambda: {"raw": _problem_dict(ddq=[1e5] * 7)},
        InfeasibleError,
        "bias",
    ),
    # scenarios, sweep specs, E5 config files
    Case(
        "team.scenario.load_scenario: malformed TOML",
        lambda **k: __import__("da3c_opt.team.scenario", fromlist=["x"]).load_scenario(**k),
        lambda: {"path_or_name": _tmp_file(MALFORMED_TOML)},
        ScenarioError,
        "da3c_bad_",
        contains=True,
    ),
    Case(
        "team.scenario.scenario_from_dict: negative duration",
        lambda **k: _scenario_with(simulation={"name": "e2", "dt": 0.002, "duration": -5.0}),
        lambda: {},
        ScenarioError,
        "duration",
    ),
    Case(
        "experiments.e5.load_config: malformed TOML",
        lambda **k: __import__("da3c_opt.experiments.e5", fromlist=["x"]).load_config(**k),
        lambda: {"path": _tmp_file(MALFORMED_TOML)},
        ScenarioError,
        "scenario",
    ),
    Case(
        "experiments.e5.load_config: nonexistent file",
        lambda **k: __import__("da3c_opt.experiments.e5", fromlist=["x"]).load_config(**k),
        lambda: {"path": "/nonexistent/e5.toml"},
        InvalidInputError,
        "scenario",
    ),
    Case(
        "sweep.load_spec: malformed TOML",
        lambda **k: __import__("da3c_opt.sweep", fromlist=["x"]).load_spec(**k),
        lambda: {"spec": _tmp_file(MALFORMED_TOML)},
        InvalidInputError,
        "spec",
    ),
    # symbolic / codegen
    Case(
        "symbolic.compile_function: not a CasADi function",
        lambda **k: __import__("da3c_opt.symbolic.codegen", fromlist=["x"]).compile_function(**k),
        lambda: {"f": "not a function"},
        InvalidInputError,
        "f",
    ),
    Case(
        "symbolic.build_chain: unknown end-effector frame",
        lambda **k: __import__("da3c_opt.symbolic.kinematics", fromlist=["x"]).build_chain(**k),
        lambda: {"urdf_text": planar().urdf_text, "ee_frame": "no_such_frame"},
        InvalidInputError,
        "ee_frame",
    ),
    Case(
        "symbolic.build_chain: malformed URDF",
        lambda **k: __import__("da3c_opt.symbolic.kinematics", fromlist=["x"]).build_chain(**k),
        lambda: {"urdf_text": "<robot name='x'><link", "ee_frame": "tool"},
        InvalidInputError,
        "urdf",
    ),
    Case(
        "RobotModel.from_urdf_text: malformed URDF",
        lambda **k: type(planar()).from_urdf_text(**k),
        lambda: {"text": "<robot name='x'><link", "ee_frame": "tool"},
        InvalidInputError,
        "urdf",
    ),
    Case(
        "robots.planar_arm: lengths and masses of different sizes",
        planar_arm,
        lambda: {"lengths": [0.3, 0.2], "masses": [1.0], "tau_max": [1.0, 1.0]},
        InvalidInputError,
        "masses",
    ),
    Case(
        "capability.max_force_along: unknown solver of a known backend",
        cap.max_force_along,
        lambda: {
            "J": J3(),
            "tau_max": tau3(),
            "direction": [1.0, 0, 0],
            "backend": "casadi",
            "solver": "no_such_solver",
        },
        UnknownNameError,
        "solver",
    ),
    Case(
        "manipulability.scale_target: target of the wrong size",
        man.scale_target,
        lambda: {"M_target": spd2(), "M_current": spd3()},
        InvalidInputError,
        "M_target",
    ),
    Case(
        "manipulability.nullspace_tracking_velocity: target of the wrong size",
        man.nullspace_tracking_velocity,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "xdot_task": [0.0] * 3,
            "M_target": spd2(),
            "gain": 1.0,
        },
        InvalidInputError,
        "M_target",
    ),
    Case(
        "manipulability.nullspace_tracking_velocity: negative gain",
        man.nullspace_tracking_velocity,
        lambda: {
            "robot": panda(),
            "q": q7(),
            "xdot_task": [0.0] * 3,
            "M_target": spd3(),
            "gain": -1.0,
        },
        InvalidInputError,
        "gain",
    ),
]


def _scenario_with(**tables: Any) -> Any:
    import tomllib

    from da3c_opt.team.scenario import builtin_scenario_text, scenario_from_dict

    raw = tomllib.loads(builtin_scenario_text("e2"))
    raw.update(tables)
    return scenario_from_dict(raw, "e2-bad")


# --------------------------------------------------------------------------- parametrisation


def _variants() -> list[Any]:
    out = []
    for e in ENTRIES:
        for arg, kinds in e.bad.items():
            for kind in kinds:
                marks = []
                reason = e.xfail.get(f"{arg}:{kind}") or e.xfail.get(arg)
                if reason:
                    marks.append(pytest.mark.xfail(strict=True, reason=reason))
                out.append(pytest.param(e, arg, kind, id=f"{e.name}-{arg}-{kind}", marks=marks))
    return out


VARIANTS = _variants()


def _argument_matches(actual: str, expected: str) -> bool:
    """``actual`` (an error's ``.argument``) names ``expected``: equal, or qualified by a file
    or an index (``"panda.toml: q"``, ``"tau_max[2]"``, ``"world.dt"``)."""
    return (
        actual == expected
        or actual.endswith(f": {expected}")
        or f": {expected}[" in actual
        or actual.startswith(f"{expected}[")
        or actual.endswith(f".{expected}")
        or actual.startswith(f"{expected}.")
    )


def _expected_exc(e: Entry, arg: str, kind: str) -> type[Exception]:
    if arg in e.exc:
        return e.exc[arg]
    return UnknownNameError if kind == "unknown" else InvalidInputError


#: kinds that break the agreement of sizes between two arguments: the error may name either
MISMATCH_KINDS = {"longer", "cols"}


def _check(
    exc: BaseException,
    expected: type[Exception],
    argument: str | tuple[str, ...],
    contains: bool = False,
) -> None:
    """``exc`` is an ``expected`` whose message and ``.argument`` name (one of) ``argument``."""
    names = (argument,) if isinstance(argument, str) else argument
    assert isinstance(exc, expected), f"raised {type(exc).__name__}: {exc}"
    assert any(a in str(exc) for a in names), f"message {str(exc)!r} does not name {names}"
    if hasattr(exc, "argument"):
        ok = any(
            (a in exc.argument) if contains else _argument_matches(exc.argument, a) for a in names
        )
        assert ok, f".argument is {exc.argument!r}, expected {names}"


def _finite_everywhere(value: Any, depth: int = 0) -> bool:
    """No NaN in a result: numbers, arrays, and (one level into) dataclasses, tuples, lists."""
    if isinstance(value, bool) or value is None or depth > 2:
        return True
    if isinstance(value, (int, float, np.floating, np.integer)):
        return not np.isnan(value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or not np.isnan(value).any()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return all(
            _finite_everywhere(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)
        )
    if isinstance(value, (tuple, list)):
        return all(_finite_everywhere(v, depth + 1) for v in value[:64])
    return True


@pytest.mark.parametrize("entry", [pytest.param(e, id=e.name) for e in ENTRIES])
def test_good_call_succeeds(entry: Entry) -> None:
    """The good call of each entry works (and returns no NaN), so each bad variant differs from
    a working call in one argument only."""
    out = entry.fn(**entry.good())
    assert _finite_everywhere(out), f"{entry.name} returned a NaN for good input"


@pytest.mark.parametrize(("entry", "arg", "kind"), VARIANTS)
def test_bad_argument(entry: Entry, arg: str, kind: str) -> None:
    kwargs = entry.good()
    kwargs[arg] = KINDS[kind](kwargs.get(arg, 0.5))
    with pytest.raises(Da3cError) as info:
        entry.fn(**kwargs)
    name = entry.argument.get(arg, arg)
    # a size mismatch may be reported on either argument of the pair
    names = (name, *kwargs) if kind in MISMATCH_KINDS else name
    _check(info.value, _expected_exc(entry, arg, kind), names)


def _case_params() -> list[Any]:
    return [
        pytest.param(
            c,
            id=c.name,
            marks=[pytest.mark.xfail(strict=True, reason=c.xfail)] if c.xfail else [],
        )
        for c in CASES
    ]


@pytest.mark.parametrize("case", _case_params())
def test_bad_case(case: Case) -> None:
    with pytest.raises(Da3cError) as info:
        case.fn(**case.kwargs())
    _check(info.value, case.exc, case.argument, case.contains)


def test_count(capsys: pytest.CaptureFixture[str]) -> None:
    """Count the bad inputs and public entry points tried."""
    entry_points = {e.name.split("[")[0] for e in ENTRIES} | {c.name.split(":")[0] for c in CASES}
    n = len(VARIANTS) + len(CASES)
    with capsys.disabled():
        print(f"\nbad inputs: {n} cases over {len(entry_points)} public entry points")
    assert len(VARIANTS) > 300 and len(entry_points) > 50


# a solver error is a Da3cError too (used by the cvxpy entries above)
assert issubclass(SolverError, Da3cError)
