"""Sweep targets of ``da3c reliability``: one random team of the safety campaign, one fault.

``reliability_safety``: :func:`da3c_opt.reliability.run_random_scenario` on the team drawn
from ``scenario`` (its seed; the bus delay and drop are drawn from the lists ``delays`` /
``drops``, comma-separated, so the same seed gives the same team, delay and drop for every
adaptation law). A run a controller stops (diverged gains) is a *result* (``diverged = 1``),
not a failed run. ``reliability_fault``: :func:`da3c_opt.reliability.run_fault` on E3's arm
team. Both take ``adaptation`` and ``exchange`` (``docs/robust-adaptation.md``), and ``engine``
(``auto``: the generated-code engine where it gives the same run).
"""

from __future__ import annotations

from typing import Any

from da3c_opt.control.adaptation import ADAPTATIONS
from da3c_opt.control.message_age import EXCHANGES
from da3c_opt.errors import ScenarioError
from da3c_opt.sweep.targets import Param, SweepTarget, register_target

SAFETY_METRICS = (
    "diverged",
    "violating",
    "error",
    "delay",
    "drop",
    "arms",
    "max_force_ratio",
    "max_torque_ratio",
    "messages",
    "t_stop",
)
FAULT_METRICS = (
    "bounded",
    "error_before",
    "error_after",
    "error_late",
    "peak_error",
    "deviation_after",
    "max_force_ratio",
    "max_torque_ratio",
    "messages_after",
)


def parse_list(text: str, name: str, upper: float | None = None) -> tuple[float, ...]:
    """``"0,0.05,0.1"`` → (0.0, 0.05, 0.1); every value finite, >= 0 (and < ``upper``).

    Raises:
        ScenarioError: naming ``name``.
    """
    values = []
    for part in str(text).split(","):
        try:
            v = float(part)
        except ValueError:
            raise ScenarioError(name, f"comma-separated numbers, got {text!r}", text) from None
        if not (v >= 0.0 and v < (upper if upper is not None else float("inf"))):
            rng = f"in [0, {upper})" if upper is not None else "finite and >= 0"
            raise ScenarioError(name, f"values {rng}, got {v!r}", text)
        values.append(v)
    return tuple(values)


def _check_safety(config: dict[str, Any]) -> None:
    parse_list(config["delays"], "delays")
    parse_list(config["drops"], "drops", upper=1.0)


def run_safety(config: dict[str, Any], seed: int) -> dict[str, float]:
    """One random team (module docstring); ``seed`` is unused (the team is ``scenario``)."""
    from da3c_opt.reliability import run_random_scenario

    out = run_random_scenario(
        int(config["scenario"]),
        float(config["duration"]),
        delays=parse_list(config["delays"], "delays"),
        drops=parse_list(config["drops"], "drops", upper=1.0),
        adaptation=str(config["adaptation"]),
        exchange=str(config["exchange"]),
        engine=str(config["engine"]),
    )
    return out.metrics(float(config["duration"]))


def run_fault_target(config: dict[str, Any], seed: int) -> dict[str, float]:
    """One fault of :data:`da3c_opt.reliability.FAULTS` on E3's arm team."""
    from da3c_opt.reliability import run_fault
    from da3c_opt.team.controllers import with_adaptation
    from da3c_opt.team.scenario import load_scenario

    base = with_adaptation(load_scenario("e3"), config["adaptation"], config["exchange"])
    res = run_fault(
        config["fault"],
        float(config["t_fault"]),
        float(config["duration"]),
        config["saturation"],
        base,
        engine=str(config["engine"]),
    )
    return {
        "bounded": float(res.bounded),
        "error_before": res.error_before,
        "error_after": res.error_after,
        "error_late": res.error_late,
        "peak_error": res.peak_error,
        "deviation_after": res.deviation_after,
        "max_force_ratio": res.max_force_ratio,
        "max_torque_ratio": res.max_torque_ratio,
        "messages_after": float(res.messages_after),
    }


#: the ``engine`` parameter of both targets
_ENGINE = Param(
    str,
    choices=("python", "auto", "generated", "casadi"),
    doc="team engine (auto: generated code where it gives the same run)",
)


def _common() -> dict[str, Param]:
    return {
        "adaptation": Param(str, choices=ADAPTATIONS, doc="every controller's adaptation law"),
        "exchange": Param(str, choices=EXCHANGES, doc="use of the deficiency messages' age"),
    }


def _register() -> None:
    from da3c_opt.reliability import FAULTS

    register_target(
        SweepTarget(
            name="reliability_safety",
            description="one random team of the safety campaign (da3c_opt.reliability)",
            defaults={
                "scenario": 0,
                "duration": 2.0,
                "delays": "0,0.05",
                "drops": "0,0.2,0.5",
                "adaptation": "paper",
                "exchange": "paper",
                "engine": "python",
            },
            parameters={
                "scenario": Param(int, low=0, doc="seed of the random team"),
                "engine": _ENGINE,
                "duration": Param(float, low=0.0, low_open=True, unit="s", doc="simulated time"),
                "delays": Param(str, doc="bus delays to draw from [s], comma-separated"),
                "drops": Param(str, doc="drop probabilities to draw from, comma-separated"),
                **_common(),
            },
            metrics=SAFETY_METRICS,
            run=run_safety,
            check=_check_safety,
            metric_units={"error": "m/s", "delay": "s", "t_stop": "s"},
        ),
        replace=True,
    )
    register_target(
        SweepTarget(
            name="reliability_fault",
            description="one fault on E3's arm team (da3c_opt.reliability.run_fault)",
            defaults={
                "fault": "none",
                "saturation": "box",
                "t_fault": 10.0,
                "duration": 30.0,
                "adaptation": "paper",
                "exchange": "paper",
                "engine": "python",
            },
            parameters={
                "fault": Param(str, choices=tuple(FAULTS), doc="the fault"),
                "saturation": Param(str, choices=("box", "polytope"), doc="saturation"),
                "t_fault": Param(float, low=0.0, low_open=True, unit="s", doc="fault time"),
                "duration": Param(float, low=0.0, low_open=True, unit="s", doc="run length"),
                **_common(),
                "engine": _ENGINE,
            },
            metrics=FAULT_METRICS,
            run=run_fault_target,
            metric_units={"error_after": "m/s", "deviation_after": "m/s"},
        ),
        replace=True,
    )


_register()
