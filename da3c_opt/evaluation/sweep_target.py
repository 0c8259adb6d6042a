"""Sweep targets ``eval_e2``, ``eval_e3``, ``eval_e4``: aware, agnostic and oracle on one
configuration.

One run simulates both controllers on the same scenario and solves the oracle
(:mod:`da3c_opt.evaluation.oracle`) for its limits, so each table row is one cell of the
sensitivity heat maps (``docs/evaluation.md``). Parameters:

============== ===============================================================
gamma_scale    Γx = Γr = Γφ = Γf = gamma_scale (0: keep the scenario's, the tuned gains)
friction_model ``"load"`` (µ_l = c g m, the tuned reading) or ``"viscous"`` (µ_l = c)
delay          bus delay [s]
drop           bus drop probability
duration       simulated time [s]
engine         simulator engine (``auto``: generated code where it applies)
optimise       E3 only: ``"with"`` / ``"without"`` null-space manipulability optimisation
path_feedback  K_p [1/s] of the position feedback into the reference input of both controllers
               (:class:`~da3c_opt.evaluation.path_feedback.PathFeedback`; 0: off, the paper)
============== ===============================================================

E3's limits come from the arms' postures, so its oracle is solved on the aware run's own logged
limit schedule (as in :func:`~da3c_opt.evaluation.compare.compare_runs`), per cell.

Metrics: per axis x, y the mean |deviation from the desired velocity| of aware, agnostic and
oracle [m/s], the optimality ratios (deviation / oracle's, the oracle's floored at
``ORACLE_FLOOR`` = 1e-6 m/s where it tracks exactly), the agnostic-over-aware deviation
ratio, the aware windup [N s] and saturated fraction, aware messages, aware final path error [m].
"""

from __future__ import annotations

from functools import partial
from typing import Any

from da3c_opt.evaluation.metrics import ORACLE_FLOOR
from da3c_opt.sweep.targets import Param, SweepTarget, register_target

AXES = ("x", "y")
METRICS = (
    *(f"dev_{c}_{a}" for c in ("aware", "agnostic", "oracle") for a in AXES),
    *(f"ratio_{c}_{a}" for c in ("aware", "agnostic") for a in AXES),
    *(f"agnostic_over_aware_{a}" for a in AXES),
    "windup_aware",
    "windup_agnostic",
    "saturated_aware",
    "messages_aware",
    "path_final_aware",
    "path_final_agnostic",
)
UNITS = {m: "m/s" for m in METRICS if m.startswith("dev_")}
UNITS.update(windup_aware="N s", windup_agnostic="N s", path_final_aware="m")
UNITS["path_final_agnostic"] = "m"


def _scenario(name: str, config: dict[str, Any], seed: int) -> Any:
    import dataclasses

    from da3c_opt.evaluation.presets import scale_gains
    from da3c_opt.team.scenario import BusSpec, load_scenario

    sc = load_scenario(name)
    if config["gamma_scale"] > 0.0:
        sc = scale_gains(sc, float(config["gamma_scale"]))
    obj = dataclasses.replace(sc.object, friction_model=str(config["friction_model"]))
    bus = BusSpec(drop=float(config["drop"]), delay=float(config["delay"]), seed=seed % 2**31)
    return dataclasses.replace(sc, object=obj, bus=bus, duration=float(config["duration"]))


#: oracle metrics of this worker process, by (scenario, friction model, duration): the oracle
#: depends on the true plant, the limits and the horizon only, not on gains or the bus
_ORACLES: dict[tuple[str, str, float], dict[str, Any]] = {}


def _oracle_abs(sc: Any, run: Any) -> dict[str, Any]:
    """The oracle's metrics on ``run``'s limits and samples, solved for the mean |deviation|
    only (the LP: the one objective the sweep's metrics use; no QP)."""
    from da3c_opt.evaluation.metrics import controller_metrics
    from da3c_opt.evaluation.oracle import oracle_for_run

    return controller_metrics(oracle_for_run(sc, run, "abs"))


def run_eval(name: str, config: dict[str, Any], seed: int) -> dict[str, float]:
    """One cell: aware, agnostic and the oracle on the configured scenario.

    Raises:
        DivergenceError: a controller's gains diverged; names every controller that did (both
            are run) and the earliest time [s].
    """
    from da3c_opt.errors import DivergenceError
    from da3c_opt.evaluation.metrics import controller_metrics
    from da3c_opt.team.loop import simulate

    sc = _scenario(name, config, seed)
    eng = str(config["engine"])
    opt: dict[str, Any] = {"optimise": config["optimise"] == "with"} if sc.arms is not None else {}
    kp = float(config["path_feedback"])
    if kp > 0.0:
        from da3c_opt.evaluation.path_feedback import PathFeedback

        opt["hooks"] = [PathFeedback(kp)]
    runs, failed = {}, []
    for c in ("aware", "agnostic"):  # both run, so a failed row says which diverged
        try:
            runs[c] = simulate(sc, c, aware=c == "aware", engine=eng, **opt)
        except DivergenceError as exc:
            failed.append((c, exc))
    if failed:
        names = " and ".join(c for c, _ in failed)
        detail = "; ".join(f"{c}: {e}" for c, e in failed)
        raise DivergenceError(names, "adaptive gains", min(e.t for _, e in failed), detail)
    table = {c: controller_metrics(r) for c, r in runs.items()}
    if sc.arms is not None:  # limits depend on the run: no cache
        table["oracle"] = _oracle_abs(sc, runs["aware"])
    else:
        key = (name, str(config["friction_model"]), float(config["duration"]))
        if key not in _ORACLES:
            _ORACLES[key] = _oracle_abs(sc, runs["aware"])
        table["oracle"] = _ORACLES[key]
    out: dict[str, float] = {}
    for c in ("aware", "agnostic", "oracle"):
        dev = table[c]["deviation_from_desired"]["mean_abs"]
        for i, a in enumerate(AXES):
            out[f"dev_{c}_{a}"] = float(dev[i])
    for c in ("aware", "agnostic"):
        for a in AXES:
            floor = max(out[f"dev_oracle_{a}"], ORACLE_FLOOR)
            out[f"ratio_{c}_{a}"] = out[f"dev_{c}_{a}"] / floor
    for a in AXES:
        out[f"agnostic_over_aware_{a}"] = out[f"dev_agnostic_{a}"] / max(
            out[f"dev_aware_{a}"], 1e-300
        )
    out["windup_aware"] = float(table["aware"]["windup"])
    out["windup_agnostic"] = float(table["agnostic"]["windup"])
    out["saturated_aware"] = float(table["aware"]["saturated_fraction"])
    out["messages_aware"] = float(table["aware"]["messages"])
    out["path_final_aware"] = float(table["aware"]["path_error"]["final"])
    out["path_final_agnostic"] = float(table["agnostic"]["path_error"]["final"])
    return out


def eval_target(name: str) -> SweepTarget:
    """The evaluation target of built-in scenario ``name`` (E2, E4: fixed force limits; E3:
    the arms' posture-dependent limits, with an ``optimise`` parameter)."""
    params = {
        "gamma_scale": Param(float, low=0.0, doc="all adaptation gains (0: the scenario's)"),
        "friction_model": Param(str, choices=("load", "viscous"), doc="friction reading"),
        "delay": Param(float, low=0.0, unit="s", doc="bus delay"),
        "drop": Param(float, low=0.0, high=0.999, doc="bus drop probability"),
        "duration": Param(float, low=0.0, low_open=True, unit="s", doc="simulated time"),
        "engine": Param(str, choices=("auto", "python", "generated"), doc="simulator engine"),
        "path_feedback": Param(float, low=0.0, unit="1/s", doc="position feedback gain K_p"),
    }
    defaults: dict[str, Any] = {
        "gamma_scale": 0.0,
        "friction_model": "load",
        "delay": 0.0,
        "drop": 0.0,
        "duration": {"e2": 60.0, "e3": 36.0}.get(name, 90.0),
        "engine": "auto",
        "path_feedback": 0.0,
    }
    if name == "e3":
        params["optimise"] = Param(
            str, choices=("with", "without"), doc="null-space manipulability optimisation"
        )
        defaults["optimise"] = "with"
    return SweepTarget(
        name=f"eval_{name}",
        description=f"{name.upper()}: aware, agnostic and the optimal-control oracle, same metrics",
        defaults=defaults,
        parameters=params,
        metrics=METRICS,
        run=partial(run_eval, name),
        metric_units=UNITS,
    )


for _name in ("e2", "e3", "e4"):
    register_target(eval_target(_name), replace=True)
