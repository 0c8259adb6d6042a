"""Readers of scenario-file fields: each checks one value and raises a
:class:`~da3c_opt.errors.ScenarioError` naming its path (e.g. ``"controller.mu"``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from da3c_opt._toml import strict_table
from da3c_opt._validate import FloatArray
from da3c_opt.errors import ScenarioError

FRICTION_MODELS = ("load", "viscous")
SATURATIONS = ("box", "polytope")


def err(path: str, expected: str, value: Any = None) -> ScenarioError:
    return ScenarioError(path, expected, value)


def take(table: Mapping[str, Any], key: str, path: str, default: Any = ...) -> Any:
    if key in table:
        return table[key]
    if default is ...:
        raise err(f"{path}.{key}" if path else key, "a value (missing)")
    return default


def check_keys(table: Any, allowed: set[str], path: str) -> Mapping[str, Any]:
    return strict_table(table, allowed, path, ScenarioError)


def num(value: Any, path: str, lo: float | None = None, strict: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise err(path, "a number", value)
    x = float(value)
    if not np.isfinite(x):
        raise err(path, "a finite number", value)
    if lo is not None and (x <= lo if strict else x < lo):
        raise err(path, f"a number {'>' if strict else '>='} {lo}", value)
    return x


def arr(value: Any, path: str, shape: tuple[int | None, ...], positive: bool = False) -> FloatArray:
    if isinstance(value, (str, bytes, bool)):
        raise err(path, "a numeric array", value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise err(path, "a numeric array (rectangular, numbers only)", value) from None
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise err(path, f"an array of shape {want}, got {arr.shape}", value)
    if arr.size == 0:
        raise err(path, "a non-empty array", value)
    if not np.all(np.isfinite(arr)):
        raise err(path, "finite values", value)
    if positive and np.any(arr <= 0):
        raise err(path, "strictly positive entries", value)
    return arr


def string(value: Any, path: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str):
        raise err(path, "a string", value)
    if choices is not None and value not in choices:
        raise err(path, f"one of {list(choices)}", value)
    return value
