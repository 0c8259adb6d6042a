"""Sweep targets ``e2``, ``e3``, ``e4``: the numeric team experiments (paper Sec. V-A, V-B).

Each target starts from the built-in scenario file (``da3c_opt/scenarios/<name>.toml``, read by
:mod:`da3c_opt.team.scenario`), writes the run's parameters into the parsed TOML (flat parameter
names mapped to scenario fields below), validates the result with the scenario loader
(:func:`~da3c_opt.team.scenario.scenario_from_dict`, so every scenario check applies), and runs
one variant with :func:`da3c_opt.team.loop.simulate`. The bus drop/delay randomness is seeded with
the run seed (``bus.seed = seed mod 2**31``), so repeated samples of a lossy bus differ.

Parameters (defaults: the scenario file's values):

============== ======================= ==========================================
name           scenario field          meaning
============== ======================= ==========================================
duration       simulation.duration     simulated time [s]
mass           object.mass             true object mass [kg]
inertia        object.inertia          true inertia about z [kg m²]
friction       object.friction         friction coefficient of the object
nominal_frac   nominal.fraction        controllers' initial estimate / true value
delta_fraction team.delta_fraction     δ as a fraction of F_max
F_max_scale    team.F_max (× scale)    per-axis force limits scale (no-arm scenarios)
mu             controller.mu           µ of the µ-modification (Appendix A)
gamma_x …      controller.gamma_*      adaptation gains Γx, Γr, Γφ, Γf
saturation     controller.saturation   ``"box"`` or ``"polytope"``
drop           bus.drop                message drop probability
delay          bus.delay               message delay [s]
variant        —                       ``aware`` / ``agnostic`` (no arms), ``with`` /
                                       ``without`` manipulability optimisation (arms)
engine         —                       simulator engine (default ``auto``: the generated-
                                       code fast path where it applies, see
                                       ``docs/fast_sim.md``; ``python`` for the reference)
============== ======================= ==========================================

Metrics (:func:`da3c_opt.team.metrics.run_summary`): mean |error| per axis against the reference
the team tracks [m/s], mean |deviation| from the desired reference [m/s], the largest
|F_applied| / F_max, bus messages; arm scenarios add the largest |τ| / τmax over the run.
"""

from __future__ import annotations

import copy
from functools import partial
from typing import Any

from da3c_opt._toml import tomllib
from da3c_opt.sweep.targets import Param, SweepTarget, register_target

#: flat parameter name -> (table, key) of the scenario file
FIELDS: dict[str, tuple[str, str]] = {
    "duration": ("simulation", "duration"),
    "mass": ("object", "mass"),
    "inertia": ("object", "inertia"),
    "friction": ("object", "friction"),
    "nominal_frac": ("nominal", "fraction"),
    "delta_fraction": ("team", "delta_fraction"),
    "mu": ("controller", "mu"),
    "gamma_x": ("controller", "gamma_x"),
    "gamma_r": ("controller", "gamma_r"),
    "gamma_phi": ("controller", "gamma_phi"),
    "gamma_f": ("controller", "gamma_f"),
    "saturation": ("controller", "saturation"),
    "drop": ("bus", "drop"),
    "delay": ("bus", "delay"),
}
#: defaults of optional scenario fields (as in the loader)
_OPTIONAL = {("controller", "saturation"): "box", ("bus", "drop"): 0.0, ("bus", "delay"): 0.0}

_PARAMS: dict[str, Param] = {
    "duration": Param(float, low=0.0, low_open=True, unit="s", doc="simulated time"),
    "mass": Param(float, low=0.0, low_open=True, unit="kg", doc="true object mass"),
    "inertia": Param(float, low=0.0, low_open=True, unit="kg m^2", doc="true inertia about z"),
    "friction": Param(float, low=0.0, doc="object friction coefficient"),
    "nominal_frac": Param(float, low=0.0, low_open=True, doc="initial estimate / true value"),
    "delta_fraction": Param(float, low=0.0, high=0.999, low_open=True, doc="δ / F_max"),
    "F_max_scale": Param(float, low=0.0, low_open=True, doc="force limits × this"),
    "mu": Param(float, low=0.0, doc="µ-modification gain"),
    "gamma_x": Param(float, low=0.0, doc="Γx"),
    "gamma_r": Param(float, low=0.0, doc="Γr"),
    "gamma_phi": Param(float, low=0.0, doc="Γφ (RBF weights)"),
    "gamma_f": Param(float, low=0.0, doc="Γf (deficiency feedback)"),
    "saturation": Param(str, choices=("box", "polytope"), doc="force-limit shape"),
    "drop": Param(float, low=0.0, high=0.999, doc="bus drop probability"),
    "delay": Param(float, low=0.0, unit="s", doc="bus delay"),
}

BASE_METRICS = (
    "mean_abs_error_x",
    "mean_abs_error_y",
    "mean_abs_deviation_x",
    "mean_abs_deviation_y",
    "max_force_ratio",
    "messages",
)
METRIC_UNITS = {m: "m/s" for m in BASE_METRICS[:4]}


def scenario_dict(name: str) -> dict[str, Any]:
    """The parsed TOML of a built-in scenario."""
    from da3c_opt.team.scenario import builtin_scenario_text

    return tomllib.loads(builtin_scenario_text(name))


def apply_config(data: dict[str, Any], config: dict[str, Any], seed: int) -> dict[str, Any]:
    """A copy of the scenario TOML ``data`` with the run's configuration written in."""
    out = copy.deepcopy(data)
    for name, (table, key) in FIELDS.items():
        if name in config:
            out.setdefault(table, {})[key] = config[name]
    if "F_max_scale" in config and "F_max" in out.get("team", {}):
        s = config["F_max_scale"]
        out["team"]["F_max"] = [[s * v for v in row] for row in out["team"]["F_max"]]
    out.setdefault("bus", {})["seed"] = int(seed % 2**31)
    return out


def run_team(scenario: str, config: dict[str, Any], seed: int) -> dict[str, float]:
    """One run of the team experiment ``scenario`` (see the module docstring)."""
    import numpy as np

    from da3c_opt.team.loop import simulate
    from da3c_opt.team.metrics import run_summary
    from da3c_opt.team.scenario import scenario_from_dict

    data = apply_config(scenario_dict(scenario), config, seed)
    sc = scenario_from_dict(data, source=f"sweep:{scenario}")
    variant = config["variant"]
    engine = str(config.get("engine", "auto"))
    if variant in ("aware", "agnostic"):
        run = simulate(sc, variant, aware=variant == "aware", engine=engine)
    else:
        run = simulate(sc, variant, aware=True, optimise=variant == "with", engine=engine)
    s = run_summary(run)
    err, dev = s["mean_abs_error"], s["mean_abs_deviation"]
    assert isinstance(err, list) and isinstance(dev, list)
    out = {
        "mean_abs_error_x": float(err[0]),
        "mean_abs_error_y": float(err[1]),
        "mean_abs_deviation_x": float(dev[0]),
        "mean_abs_deviation_y": float(dev[1]),
        "max_force_ratio": float(s["max_force_ratio"]),  # type: ignore[arg-type]
        "messages": float(s["messages"]),  # type: ignore[arg-type]
    }
    if run.tau is not None and run.tau_max is not None:
        ratio = np.abs(run.tau) / np.asarray(run.tau_max)[None, :, :]
        out["max_torque_ratio"] = float(np.max(ratio))
    return out


def team_target(scenario: str) -> SweepTarget:
    """The sweep target of a built-in team scenario (defaults read from its file)."""
    data = scenario_dict(scenario)
    has_arms = "arms" in data
    defaults: dict[str, Any] = {}
    params: dict[str, Param] = {}
    for name, (table, key) in FIELDS.items():
        value = data.get(table, {}).get(key, _OPTIONAL.get((table, key)))
        if value is None:
            continue
        defaults[name] = float(value) if _PARAMS[name].type is float else value
        params[name] = _PARAMS[name]
    if "F_max" in data.get("team", {}):
        defaults["F_max_scale"] = 1.0
        params["F_max_scale"] = _PARAMS["F_max_scale"]
    variants = ("with", "without") if has_arms else ("aware", "agnostic")
    defaults["variant"] = variants[0]
    params["variant"] = Param(str, choices=variants, doc="controller variant")
    defaults["engine"] = "auto"
    params["engine"] = Param(str, choices=("auto", "python", "generated"), doc="simulator engine")
    metrics = BASE_METRICS + (("max_torque_ratio",) if has_arms else ())
    return SweepTarget(
        name=scenario,
        description=f"numeric team experiment {scenario.upper()} (da3c_opt.team.loop), one variant",
        defaults=defaults,
        parameters=params,
        metrics=metrics,
        run=partial(run_team, scenario),
        metric_units=METRIC_UNITS,
    )


def _register() -> None:
    from da3c_opt.team.scenario import BUILTIN_SCENARIOS, SCENARIO_DIR

    for name in BUILTIN_SCENARIOS:
        if (SCENARIO_DIR / f"{name}.toml").is_file():
            register_target(team_target(name), replace=True)


_register()
