"""Presets of a scenario file: ``[presets.<name>.<section>] <field> = {value, source, why}``,
each value read by the reader of the field it sets and marked ``"paper"`` (stated in the paper)
or ``"ours"`` (a choice of this toolkit, with the reason). :mod:`da3c_opt.evaluation.presets`
applies them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from da3c_opt.control.adaptation import ADAPTATIONS
from da3c_opt.team.scenario_fields import FRICTION_MODELS, SATURATIONS
from da3c_opt.team.scenario_fields import check_keys as _check_keys
from da3c_opt.team.scenario_fields import num as _num
from da3c_opt.team.scenario_fields import string as _str
from da3c_opt.team.scenario_fields import take as _take


@dataclass(frozen=True)
class PresetEntry:
    """A preset's value, its source (``"paper"`` or ``"ours"``) and the reason."""

    value: Any
    source: str
    why: str


PRESET_NAMES = ("paper", "tuned")
PRESET_SOURCES = ("paper", "ours")


def _gain(value: Any, path: str) -> float:
    return _num(value, path, 0.0)


#: the fields a preset may set, ``"<section>.<field>"`` → reader of the value (one line each)
PRESET_FIELDS: dict[str, Any] = {
    **{f"controller.{g}": _gain for g in ("gamma_x", "gamma_r", "gamma_n", "gamma_phi")},
    **{f"controller.{g}": _gain for g in ("gamma_f", "mu")},
    "controller.saturation": lambda v, p: _str(v, p, SATURATIONS),
    "controller.adaptation": lambda v, p: _str(v, p, ADAPTATIONS),
    "object.friction_model": lambda v, p: _str(v, p, FRICTION_MODELS),
    "evaluation.path_feedback": lambda v, p: _num(v, p, 0.0, strict=False),
}


def read_presets(raw: Any) -> dict[str, dict[str, PresetEntry]]:
    """``[presets.<name>.<section>] <field> = {value, source, why}`` → name → field → entry."""
    raw = _check_keys(raw, set(PRESET_NAMES), "presets")
    sections = {k.split(".", 1)[0] for k in PRESET_FIELDS}
    out: dict[str, dict[str, PresetEntry]] = {}
    for name, tables in raw.items():
        out[name] = {}
        for sec, fields in _check_keys(tables, sections, f"presets.{name}").items():
            allowed = {k.split(".", 1)[1] for k in PRESET_FIELDS if k.startswith(sec + ".")}
            for key, entry in _check_keys(fields, allowed, f"presets.{name}.{sec}").items():
                p = f"presets.{name}.{sec}.{key}"
                e = _check_keys(entry, {"value", "source", "why"}, p)
                out[name][f"{sec}.{key}"] = PresetEntry(
                    value=PRESET_FIELDS[f"{sec}.{key}"](_take(e, "value", p), f"{p}.value"),
                    source=_str(_take(e, "source", p), f"{p}.source", PRESET_SOURCES),
                    why=_str(_take(e, "why", p), f"{p}.why"),
                )
    return out


__all__ = ["PRESET_FIELDS", "PRESET_NAMES", "PRESET_SOURCES", "PresetEntry", "read_presets"]
