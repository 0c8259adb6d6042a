"""Sweep target ``e5``: the heterogeneous PyBullet team (paper Sec. V-C,
:mod:`da3c_opt.experiments.e5`).

A run reads the built-in scenario file ``da3c_opt/scenarios/e5.toml``, writes its parameters
into the parsed TOML, builds the configuration with :func:`da3c_opt.experiments.e5.config_from_dict`
(so every E5 check applies) and runs :func:`da3c_opt.experiments.e5.run_e5`. The bus randomness is
seeded with the run seed (``bus.seed = seed mod 2**31``).

Parameters (defaults: the scenario file): ``duration`` [s] (simulation.duration),
``object_mass`` [kg], ``lateral_friction`` (Coulomb coefficient), ``viscous_linear`` [N s/m],
``viscous_angular`` [N m s/rad] (the true object, [world]), ``nominal_mass`` [kg] (the
controllers' initial estimate), ``mu``, ``gamma_x`` ([controller]), ``drop``, ``delay`` [s]
([bus]), ``stiffness`` [N/m] ([coupling]), ``delta_scale`` (every robot's δ × this) and
``f_max`` [N] (every robot's F_max).

Metrics: mean |error| per axis against the modified reference and mean |deviation| from the
desired circle [m/s], the largest measured per-axis force over F_max after 3 s
(``max_force_ratio``, ≤ 1 when the limits hold), the largest |τ|/τmax of any robot's command,
torque-limit violations (steps), deficiency messages. Wall-clock numbers (real-time factor) are
not metrics: they would differ between identical runs.

E5 is slow (a fraction of real time on a shared 2-core machine): keep ``duration`` short in
exploratory sweeps.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from da3c_opt._toml import tomllib
from da3c_opt.sweep.targets import Param, SweepTarget, register_target

SCENARIO_FILE = Path(__file__).resolve().parent.parent / "scenarios" / "e5.toml"

#: flat parameter name -> (table, key) of e5.toml
FIELDS: dict[str, tuple[str, str]] = {
    "duration": ("simulation", "duration"),
    "object_mass": ("world", "object_mass"),
    "lateral_friction": ("world", "lateral_friction"),
    "viscous_linear": ("world", "viscous_linear"),
    "viscous_angular": ("world", "viscous_angular"),
    "nominal_mass": ("nominal", "mass"),
    "mu": ("controller", "mu"),
    "gamma_x": ("controller", "gamma_x"),
    "drop": ("bus", "drop"),
    "delay": ("bus", "delay"),
    "stiffness": ("coupling", "stiffness"),
}
_PARAMS: dict[str, Param] = {
    "duration": Param(float, low=0.0, low_open=True, unit="s", doc="simulated time"),
    "object_mass": Param(float, low=0.0, low_open=True, unit="kg", doc="true object mass"),
    "lateral_friction": Param(float, low=0.0, doc="Coulomb friction coefficient"),
    "viscous_linear": Param(float, low=0.0, unit="N s/m", doc="true viscous friction"),
    "viscous_angular": Param(float, low=0.0, unit="N m s/rad", doc="true rotational friction"),
    "nominal_mass": Param(float, low=0.0, low_open=True, unit="kg", doc="initial estimate"),
    "mu": Param(float, low=0.0, doc="µ-modification gain"),
    "gamma_x": Param(float, low=0.0, doc="Γx"),
    "drop": Param(float, low=0.0, high=0.999, doc="bus drop probability"),
    "delay": Param(float, low=0.0, unit="s", doc="bus delay"),
    "stiffness": Param(float, low=0.0, low_open=True, unit="N/m", doc="coupling stiffness"),
    "delta_scale": Param(float, low=0.0, low_open=True, doc="every δ × this"),
    "f_max": Param(float, low=0.0, low_open=True, unit="N", doc="every robot's F_max"),
}
METRICS = (
    "mean_abs_error_x",
    "mean_abs_error_y",
    "mean_abs_deviation_x",
    "mean_abs_deviation_y",
    "max_force_ratio",
    "max_torque_ratio",
    "torque_violations",
    "messages",
)


def scenario_dict() -> dict[str, Any]:
    """The parsed built-in ``e5.toml``."""
    return tomllib.loads(SCENARIO_FILE.read_text(encoding="utf-8"))


def apply_config(data: dict[str, Any], config: dict[str, Any], seed: int) -> dict[str, Any]:
    """A copy of the E5 TOML ``data`` with the run's configuration written in."""
    out = copy.deepcopy(data)
    for name, (table, key) in FIELDS.items():
        if name in config:
            out.setdefault(table, {})[key] = config[name]
    for robot in out.get("robots", []):
        robot["delta"] = float(robot["delta"]) * config.get("delta_scale", 1.0)
        if "f_max" in config:
            robot["f_max"] = config["f_max"]
    out.setdefault("bus", {})["seed"] = int(seed % 2**31)
    return out


def run_e5_target(config: dict[str, Any], seed: int) -> dict[str, float]:
    """One E5 run (see the module docstring)."""
    from da3c_opt.errors import Da3cError
    from da3c_opt.experiments.e5 import config_from_dict, run_e5

    cfg = config_from_dict(apply_config(scenario_dict(), config, seed))
    res = run_e5(cfg)
    if not res.finite():
        raise Da3cError("the E5 simulation diverged (NaN or inf in the logs)")
    err, dev = res.mean_abs_error(), res.mean_abs_deviation()
    s = res.summary()
    robots = s["robots"].values()
    return {
        "mean_abs_error_x": float(err[0]),
        "mean_abs_error_y": float(err[1]),
        "mean_abs_deviation_x": float(dev[0]),
        "mean_abs_deviation_y": float(dev[1]),
        "max_force_ratio": max(float(r["max_force"]) / float(r["force_limit"]) for r in robots),
        "max_torque_ratio": max(float(r["max_torque_ratio"]) for r in robots),
        "torque_violations": float(res.torque_violations),
        "messages": float(res.messages),
    }


def _check(config: dict[str, Any]) -> None:
    """The configuration must build (delta < f_max for every robot, …)."""
    from da3c_opt.errors import ScenarioError
    from da3c_opt.sweep.execute import stdout_to_stderr

    try:
        with stdout_to_stderr():  # importing pybullet prints a banner on fd 1
            from da3c_opt.experiments.e5 import config_from_dict

            config_from_dict(apply_config(scenario_dict(), config, 0))
    except ScenarioError:
        raise
    except Exception as exc:
        raise ScenarioError("e5", f"a valid E5 configuration ({exc})", None) from None


def e5_target() -> SweepTarget:
    data = scenario_dict()
    defaults: dict[str, Any] = {
        name: float(data[table][key]) for name, (table, key) in FIELDS.items()
    }
    defaults["delta_scale"] = 1.0
    defaults["f_max"] = float(data["robots"][0].get("f_max", 10.0))
    return SweepTarget(
        name="e5",
        description="PyBullet heterogeneous team E5 (iiwa, Panda, mobile manipulator)",
        defaults=defaults,
        parameters=_PARAMS,
        metrics=METRICS,
        run=run_e5_target,
        check=_check,
        metric_units={m: "m/s" for m in METRICS[:4]},
    )


if SCENARIO_FILE.is_file():
    register_target(e5_target(), replace=True)
