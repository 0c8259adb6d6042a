"""Fuzz the capability problem-file loader (``da3c_opt.problems.parse`` / ``load``) with hypothesis.

Random TOML text and structured mutations of the shipped problem files: the loader either
returns a valid :class:`CapabilityProblem` (whose solve then gives a finite answer or a
``Da3cError``) or raises a ``Da3cError``; never another exception, never a NaN. Bounded in
examples (seeded by the project's hypothesis profile in CI).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from da3c_opt import problems
from da3c_opt.errors import Da3cError

BUILTIN = problems.builtin_problems()
RAW = {n: tomllib.loads(problems.builtin_problem_path(n).read_text()) for n in BUILTIN}
KEYS = sorted({k for raw in RAW.values() for k in raw} | {"tau_max", "rows", "two_sided", "urdf"})
TMP = Path(tempfile.mkdtemp(prefix="da3c_fuzz_"))

scalars = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.text(max_size=12),
    st.booleans(),
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=8) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=12,
)


def _check_outcome(fn: Any) -> None:
    """``fn()`` returns a problem that solves to a finite result or raises a Da3cError."""
    try:
        prob = fn()
    except Da3cError as exc:
        assert str(exc)  # a readable message
        return
    assert isinstance(prob, problems.CapabilityProblem)
    try:
        res = prob.solve()
    except Da3cError:
        return
    assert math.isfinite(res.magnitude) and np.all(np.isfinite(res.force))


def _toml_value(v: Any) -> str:
    """A TOML literal for ``v`` (NaN/inf as TOML's nan/inf)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


@st.composite
def mutated(draw: Any) -> dict[str, Any]:
    """A shipped problem with 1-3 structured mutations."""
    raw = dict(RAW[draw(st.sampled_from(BUILTIN))])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["drop", "set", "add", "resize", "perturb"]))
        key = draw(st.sampled_from(KEYS))
        if op == "drop":
            raw.pop(key, None)
        elif op == "set":
            raw[key] = draw(values)
        elif op == "add":
            raw[draw(st.text(min_size=1, max_size=8))] = draw(values)
        elif op == "resize" and isinstance(raw.get(key), list):
            v = list(raw[key])
            raw[key] = v[: draw(st.integers(0, len(v)))] + draw(
                st.lists(st.floats(-10, 10), max_size=3)
            )
        elif op == "perturb" and isinstance(raw.get(key), list) and raw[key]:
            v = list(raw[key])
            i = draw(st.integers(0, len(v) - 1))
            v[i] = draw(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5))
            raw[key] = v
    return raw


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_parse_mutations(raw: dict[str, Any]) -> None:
    _check_outcome(lambda: problems.parse(raw, "<fuzz>"))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_load_mutated_files(raw: dict[str, Any]) -> None:
    """The same mutations written as TOML files and read by ``load``."""
    path = TMP / "mutated.toml"
    try:
        text = "\n".join(f'"{k}" = {_toml_value(v)}' for k, v in raw.items())
    except TypeError:
        return
    path.write_text(text, encoding="utf-8")
    _check_outcome(lambda: problems.load(path))


toml_like = st.lists(
    st.one_of(
        st.sampled_from(
            ["q = [", "]", "=", '"', "[[x]]", "[t]", "robot = ", "direction", "\n", "nan", "1e999"]
        ),
        st.text(max_size=10),
    ),
    max_size=20,
).map("".join)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=200), toml_like, st.binary(max_size=100).map(repr)))
def test_load_random_text(text: str) -> None:
    path = TMP / "random.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _check_outcome(lambda: problems.load(path))


@settings(max_examples=30, deadline=None)
@given(st.binary(max_size=64))
def test_load_random_bytes(data: bytes) -> None:
    """Non-UTF-8 files are a ScenarioError too."""
    path = TMP / "bytes.toml"
    path.write_bytes(data)
    _check_outcome(lambda: problems.load(path))


def test_every_builtin_loads_and_mutation_space_is_live() -> None:
    """The unmutated files are valid problems (so mutations start from valid input)."""
    for name, raw in RAW.items():
        prob = problems.parse(dict(raw), name)
        assert math.isfinite(prob.solve().magnitude)
