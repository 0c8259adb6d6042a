"""The warm-start cache of compiled chunks (da3c_opt/symbolic/step_cache.py, docs/security.md):
a verified entry is loaded without building the graph; a tampered entry is never loaded; an
edit of the package's source, another layout or chunk length misses."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest
from test_codegen_trust import _plant  # a library whose constructor writes a marker

from da3c_opt.symbolic import chunk_driver, codegen, step_cache, team_step
from da3c_opt.symbolic.team_step import TeamStepLayout

pytestmark = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")

LAYOUT = TeamStepLayout(n_robots=1, n_centres=0, rbf_input=(0, 1, 2), rbf_bias=True, aware=True)
N = 2


def _inputs(layout: TeamStepLayout) -> list[Any]:
    rng = np.random.default_rng(3)
    return [
        rng.normal(size=layout.n_state),
        rng.normal(size=(layout.n_input, N)),
        np.abs(rng.normal(size=layout.n_param)) + 0.1,
        float(N),
    ]


def _outputs(f: Any, args: list[Any]) -> list[np.ndarray]:
    return [np.asarray(v, dtype=float) for v in f(*args)]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A cache holding the compiled chunk of LAYOUT (plain library and step entry), built once,
    and the interpreted chunk's outputs on fixed inputs (the ground truth)."""
    d = tmp_path_factory.mktemp("step_cache") / "cache"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DA3C_CACHE", str(d))
        ext = step_cache.compiled_chunk(LAYOUT, N)
        key = step_cache.chunk_key(LAYOUT, N)
        assert step_cache.verified_entry(key) is not None
    args = _inputs(LAYOUT)
    truth = _outputs(team_step.build_chunk(LAYOUT, N), args)
    for a, b in zip(_outputs(ext, args), truth, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)
    return {"dir": d, "key": key, "args": args, "truth": truth}


@pytest.fixture
def cache(built: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A private copy of the built cache, and a count of the graphs built (``builds``)."""
    d = tmp_path / "cache"
    shutil.copytree(built["dir"], d)
    d.chmod(0o700)
    monkeypatch.setenv("DA3C_CACHE", str(d))
    monkeypatch.setattr(codegen, "_LOADED", {})
    return d


@pytest.fixture
def builds(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The chunk lengths of the graphs built (the compiled chunk's C source)."""
    calls: list[int] = []
    real = chunk_driver.chunk_source

    def counted(layout: TeamStepLayout, n: int) -> tuple[str, str]:
        calls.append(n)
        return real(layout, n)

    monkeypatch.setattr(chunk_driver, "chunk_source", counted)
    return calls


def _check(f: Any, built: dict[str, Any]) -> None:
    for a, b in zip(_outputs(f, built["args"]), built["truth"], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


def test_a_verified_entry_loads_without_building_the_graph(
    cache: Path, builds: list[int], built: dict[str, Any]
) -> None:
    f = step_cache.compiled_chunk(LAYOUT, N)
    assert builds == []
    assert step_cache.TIMES["hit"] is True
    _check(f, built)


def _entry(cache: Path, built: dict[str, Any]) -> tuple[Path, Path, dict[str, Any]]:
    lib, man = step_cache.entry_paths(built["key"])
    assert lib.parent == cache
    return lib, man, json.loads(man.read_text())


@pytest.mark.parametrize("how", ["key", "version", "hash", "function", "garbage", "missing"])
def test_a_tampered_manifest_is_refused_and_rebuilt(
    cache: Path, builds: list[int], built: dict[str, Any], how: str
) -> None:
    lib, man, m = _entry(cache, built)
    if how == "key":  # the entry of another key
        m["key"] = "0" * 64
    elif how == "version":
        m["version"] = step_cache.ENTRY_VERSION + 1
    elif how == "hash":
        m["library_sha256"] = "f" * 64
    elif how == "function":  # not a plain identifier
        m["function"] = "../da3c_team_chunk"
    if how == "garbage":
        man.write_text("{not json")
    elif how == "missing":
        man.unlink()
    else:
        man.write_text(json.dumps(m))
    assert step_cache.verified_entry(built["key"]) is None
    f = step_cache.compiled_chunk(LAYOUT, N)
    assert builds == [N]  # a miss: the graph is built again, the plain cache verifies
    _check(f, built)
    assert step_cache.verified_entry(built["key"]) is not None  # the entry is written again


@pytest.mark.parametrize("how", ["planted", "link", "group_writable"])
def test_a_tampered_library_is_never_loaded(
    cache: Path, builds: list[int], built: dict[str, Any], tmp_path: Path, how: str
) -> None:
    lib, _, _ = _entry(cache, built)
    marker = tmp_path / "marker.txt"
    if how == "planted":  # other bytes under the entry's name, its manifest kept
        _plant(lib, marker)
    elif how == "link":  # a link to a library with the right bytes, outside the cache
        outside = tmp_path / "outside.so"
        shutil.copy(lib, outside)
        lib.unlink()
        lib.symlink_to(outside)
    else:
        lib.chmod(0o660)
    assert step_cache.verified_entry(built["key"]) is None
    f = step_cache.compiled_chunk(LAYOUT, N)
    assert not marker.exists()
    assert builds == [N]
    _check(f, built)
    assert step_cache.verified_entry(built["key"]) is not None
    assert not lib.is_symlink()


def test_an_edit_of_the_package_source_misses_the_cache(
    cache: Path,
    builds: list[int],
    built: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pkg = tmp_path / "da3c_opt"
    shutil.copytree(step_cache._PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    monkeypatch.setattr(step_cache, "_PACKAGE", pkg)
    step_cache.package_fingerprint.cache_clear()
    try:
        assert step_cache.chunk_key(LAYOUT, N) == built["key"]  # the same files: the same key
        with open(pkg / "symbolic" / "bus_step.py", "a") as f:  # an edit of one module
            f.write("\n# edited\n")
        step_cache.package_fingerprint.cache_clear()
        key = step_cache.chunk_key(LAYOUT, N)
        assert key != built["key"]
        assert step_cache.verified_entry(key) is None
        f = step_cache.compiled_chunk(LAYOUT, N)
        assert builds == [N]
        _check(f, built)
        assert step_cache.verified_entry(key) is not None
    finally:
        step_cache.package_fingerprint.cache_clear()


def test_another_layout_or_length_has_another_key(built: dict[str, Any]) -> None:
    import dataclasses

    others = [
        step_cache.chunk_key(LAYOUT, N + 1),
        step_cache.chunk_key(dataclasses.replace(LAYOUT, aware=False), N),
        step_cache.chunk_key(dataclasses.replace(LAYOUT, bus_lag=1), N),
        step_cache.chunk_key(
            dataclasses.replace(
                LAYOUT, adaptation=dataclasses.replace(LAYOUT.adaptation, projection=True)
            ),
            N,
        ),
    ]
    assert step_cache.chunk_key(LAYOUT, N) == built["key"]
    assert len({built["key"], *others}) == len(others) + 1


def test_generate_source_does_not_change_the_working_directory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """generate_source writes in a temporary directory by prefix (os.chdir is per process:
    not thread-safe)."""

    def refuse(path: Any) -> None:
        raise AssertionError("os.chdir called")

    monkeypatch.setattr("os.chdir", refuse)
    x = ca.SX.sym("x", 2)
    src = codegen.generate_source([ca.Function("cwd_probe", [x], [2.0 * x])], "cwd_probe")
    assert "cwd_probe" in src
