"""Registry of what a sweep can run: name → :class:`SweepTarget`.

A target is a function ``run(config, seed) -> {metric: number}`` with its default configuration
and the typed, bounded parameters a spec may set. Workers look targets up by name in their own
process, so a target must be registered when its module is imported: the built-in ones
(:mod:`da3c_opt.sweep.target_capability`, :mod:`da3c_opt.sweep.target_team`, …) are imported on
first use; user targets are listed in the spec's ``imports``.

Example of a user target (``my_pkg/targets.py``)::

    from da3c_opt.sweep.targets import Param, SweepTarget, register_target

    def _run(config, seed):
        return {"cost": config["gain"] ** 2}

    register_target(SweepTarget(
        name="my_target", description="...", defaults={"gain": 1.0},
        parameters={"gain": Param(float, low=0.0, low_open=True, unit="N/m")},
        metrics=("cost",), run=_run))
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from da3c_opt.errors import ScenarioError, UnknownNameError

#: the types a parameter may have
PARAM_TYPES: tuple[type, ...] = (float, int, str, bool)

#: modules defining the built-in targets, imported on first use of the registry
BUILTIN_TARGET_MODULES = (
    "da3c_opt.sweep.target_capability",
    "da3c_opt.sweep.target_team",
    "da3c_opt.sweep.target_pybullet",
    "da3c_opt.evaluation.sweep_target",
    "da3c_opt.sweep.target_reliability",
)


@dataclass(frozen=True)
class Param:
    """A parameter of a target.

    Attributes:
        type: ``float``, ``int``, ``str`` or ``bool`` (an int is accepted for a float).
        low, high: inclusive bounds of a number (``None`` = unbounded); ``low_open`` excludes
            ``low`` itself (e.g. a strictly positive scale).
        choices: the allowed values (strings), ``None`` = any.
        unit: SI unit, for docs and figures.
        doc: one line of documentation.
    """

    type: type
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[Any, ...] | None = None
    unit: str = ""
    doc: str = ""

    def describe(self) -> str:
        parts = [self.type.__name__]
        if self.low is not None or self.high is not None:
            lo = "(" if self.low_open else "["
            parts.append(
                f"{lo}{'-inf' if self.low is None else self.low}, "
                f"{'inf' if self.high is None else self.high}]"
            )
        if self.choices is not None:
            parts.append(f"one of {list(self.choices)}")
        if self.unit:
            parts.append(f"[{self.unit}]")
        return " ".join(parts)


@dataclass(frozen=True)
class SweepTarget:
    """Something a sweep can run.

    Attributes:
        name: registry name (the spec's ``target``).
        description: one line.
        defaults: the configuration used where the spec sets nothing (every parameter).
        parameters: name → :class:`Param`, the names a spec may set.
        metrics: the metric names ``run`` returns (all of them, every run).
        run: ``run(config, seed) -> dict[str, float]``; ``config`` holds every parameter;
            ``seed`` is the run's own seed for any randomness of the run. It must be a
            module-level function (it runs in worker processes) and should raise a
            :class:`~da3c_opt.errors.Da3cError` for a run that cannot be done.
        check: optional ``check(config)`` raising :class:`ScenarioError` for invalid
            combinations, called once when a spec is loaded.
        metric_units: metric → SI unit, for docs and figures.
    """

    name: str
    description: str
    defaults: Mapping[str, Any]
    parameters: Mapping[str, Param]
    metrics: tuple[str, ...]
    run: Callable[[dict[str, Any], int], Mapping[str, float]]
    check: Callable[[dict[str, Any]], None] | None = field(default=None)
    metric_units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = set(self.parameters) - set(self.defaults)
        extra = set(self.defaults) - set(self.parameters)
        if missing or extra:
            raise ScenarioError(
                f"target {self.name}.defaults",
                f"a default for every parameter (missing {sorted(missing)}, extra {sorted(extra)})",
            )
        for p in self.parameters.values():
            if p.type not in PARAM_TYPES:
                raise ScenarioError(f"target {self.name}.parameters", "float, int, str or bool")
        for k, v in self.defaults.items():
            self.check_value(k, v, f"target {self.name}.defaults.{k}")

    def check_value(self, name: str, value: Any, where: str) -> Any:
        """``value`` converted to the parameter's type, after checking type, bounds, choices.

        Raises:
            ScenarioError: naming ``where``.
        """
        p = self.parameters[name]
        if p.type is bool:
            if not isinstance(value, bool):
                raise ScenarioError(where, f"true or false, got {value!r}", value)
            out: Any = value
        elif p.type is str:
            if not isinstance(value, str):
                raise ScenarioError(where, f"a string, got {value!r}", value)
            out = value
        else:
            ok = isinstance(value, int) if p.type is int else isinstance(value, (int, float))
            if isinstance(value, bool) or not ok:
                raise ScenarioError(
                    where, f"a{'n integer' if p.type is int else ' number'}, got {value!r}", value
                )
            if isinstance(value, int) and abs(value) > 2**63 - 1:
                raise ScenarioError(where, "a number of at most 19 digits, got a huge integer")
            out = p.type(value)
            if not math.isfinite(float(out)):
                raise ScenarioError(where, f"a finite number, got {value!r}", value)
            if p.low is not None and (out < p.low or (p.low_open and out == p.low)):
                raise ScenarioError(
                    where, f"a value {'>' if p.low_open else '>='} {p.low}, got {value!r}", value
                )
            if p.high is not None and out > p.high:
                raise ScenarioError(where, f"a value <= {p.high}, got {value!r}", value)
        if p.choices is not None and out not in p.choices:
            raise UnknownNameError(where, str(out), [str(c) for c in p.choices])
        return out

    def check_config(self, config: dict[str, Any]) -> None:
        """Run the target's combination check, if any."""
        if self.check is not None:
            self.check(config)


_REGISTRY: dict[str, SweepTarget] = {}
_BUILTINS_LOADED = False


def register_target(target: SweepTarget, replace: bool = False) -> SweepTarget:
    """Add a target to the registry (``replace=True`` to redefine a name)."""
    if not isinstance(target, SweepTarget):
        raise ScenarioError("target", "a SweepTarget", target)
    if target.name in _REGISTRY and not replace and _REGISTRY[target.name] is not target:
        raise ScenarioError("target", f"a new name ({target.name!r} is registered)", target.name)
    _REGISTRY[target.name] = target
    return target


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    for mod in BUILTIN_TARGET_MODULES:
        try:
            importlib.import_module(mod)
        except ImportError:  # pragma: no cover - a missing optional dependency
            continue


def available_targets() -> list[str]:
    """Names of the registered targets (built-ins included)."""
    _load_builtins()
    return sorted(_REGISTRY)


def get_target(name: Any) -> SweepTarget:
    """The target registered under ``name``.

    Raises:
        UnknownNameError: the name is not registered (the message lists the known ones).
    """
    _load_builtins()
    if not isinstance(name, str) or name not in _REGISTRY:
        raise UnknownNameError("target", str(name), sorted(_REGISTRY))
    return _REGISTRY[name]


__all__ = [
    "BUILTIN_TARGET_MODULES",
    "PARAM_TYPES",
    "Param",
    "SweepTarget",
    "available_targets",
    "get_target",
    "register_target",
]
