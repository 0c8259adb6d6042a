"""The one TOML reader of the package (``tomllib``, or ``tomli`` before Python 3.11) and the
strict-table check of its file formats (scenarios, problems, sweep specs)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def unknown_key(
    table: Mapping[str, Any], allowed: set[str] | frozenset[str]
) -> tuple[str, str] | None:
    """``(key, "a known key (one of [...])")`` for the first unknown key of ``table`` (sorted),
    or ``None``: the one wording of an unknown key, for the caller's error type."""
    unknown = sorted(set(table) - set(allowed))
    if not unknown:
        return None
    return unknown[0], f"a known key (one of {sorted(allowed)})"


def check_keys(
    table: Mapping[str, Any],
    allowed: set[str] | frozenset[str],
    path: str,
    error: Callable[[str, str, Any], Exception],
) -> None:
    """Raise ``error(field, expected, value)`` for the first unknown key of ``table``
    (``field`` is ``path.key``, or ``key`` at the top level)."""
    bad = unknown_key(table, allowed)
    if bad is not None:
        key, expected = bad
        raise error(f"{path}.{key}" if path else key, expected, key)


def strict_table(
    value: Any,
    allowed: set[str] | frozenset[str],
    path: str,
    error: Callable[[str, str, Any], Exception],
) -> Mapping[str, Any]:
    """``value`` when it is a table with known keys only; else ``error(field, expected, value)``."""
    if not isinstance(value, Mapping):
        raise error(path, "a table", value)
    check_keys(value, allowed, path, error)
    return value


__all__ = ["check_keys", "strict_table", "tomllib", "unknown_key"]
