"""The paper's experiments E1–E5 as library functions (the ``da3c sim`` command is in
:mod:`da3c_opt.cli`).

The names below are imported on first use, so that importing this package (the CLI does) loads
neither pinocchio nor PyBullet.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "run_e1": "e1",
    "load_e1_scenario": "e1",
    "E1Result": "e1",
    "run_e2": "e2",
    "run_e3": "e3",
    "run_e4": "e4",
    "run_e5": "e5",
    "run_with_outputs": "e5",
    "E5Config": "e5_config",
    "load_config": "e5_config",
    "E5Result": "e5_result",
}


def __getattr__(name: str) -> Any:
    mod = _NAMES.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"da3c_opt.experiments.{mod}"), name)


__all__ = sorted(_NAMES)
