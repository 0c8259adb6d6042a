"""The compile cache loads only libraries it built (see docs/security.md)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from da3c_opt.errors import CodegenError
from da3c_opt.symbolic import codegen

pytestmark = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")

PLANT = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) { fputs("planted code ran", f); fclose(f); }
}
"""


def _function(tag: str) -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function(f"trust_{tag}", [x], [ca.sin(x) * 3.0 + float(len(tag))])


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "cache"
    monkeypatch.setenv("DA3C_CACHE", str(d))
    monkeypatch.setattr(codegen, "_LOADED", {})
    return d


def _plant(lib: Path, marker: Path) -> None:
    """A shared library whose constructor writes ``marker`` when it is loaded, at ``lib``."""
    src = lib.parent / "planted.c"
    src.write_text(PLANT % marker)
    cc = codegen.find_compiler()
    assert cc is not None
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    src.unlink()


def _check_correct(f: ca.Function, ext: object) -> None:
    for x in ([0.3, -1.2], [2.0, 5.0]):
        np.testing.assert_allclose(np.asarray(ext(x)), np.asarray(f(x)), rtol=1e-14)


def test_cache_created_private_and_manifest_written(cache: Path) -> None:
    f = _function("a")
    ext = codegen.compile_function(f, fallback=False)
    assert (cache.stat().st_mode & 0o777) == 0o700
    _check_correct(f, ext)
    source = codegen.generate_source([f], f.name())
    lib = codegen.library_path(source, f.name())
    manifest = json.loads(codegen.manifest_path(lib).read_text())
    import hashlib

    assert manifest["library_sha256"] == hashlib.sha256(lib.read_bytes()).hexdigest()
    assert manifest["source_sha256"] == hashlib.sha256(source.encode()).hexdigest()
    # no temporary file is left behind
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("manifest", ["none", "stale", "garbage"])
def test_planted_library_is_never_loaded(cache: Path, tmp_path: Path, manifest: str) -> None:
    f = _function("planted")
    source = codegen.generate_source([f], f.name())
    lib = codegen.library_path(source, f.name())
    marker = tmp_path / "marker.txt"
    _plant(lib, marker)
    if manifest == "stale":  # a manifest for the right source, but of other bytes
        codegen.manifest_path(lib).write_text(
            json.dumps(
                {"source_sha256": codegen._sha256(source.encode()), "library_sha256": "0" * 64}
            )
        )
    elif manifest == "garbage":
        codegen.manifest_path(lib).write_text("{not json")
    # the planted file is a valid library: loading it would run its constructor
    ext = codegen.compile_function(f, fallback=False)
    assert not marker.exists(), "the planted library was loaded"
    _check_correct(f, ext)
    assert b"planted code ran" not in lib.read_bytes()  # replaced by a fresh build


def test_library_swapped_after_build_is_rebuilt(cache: Path, tmp_path: Path) -> None:
    f = _function("swap")
    codegen.compile_function(f, fallback=False)
    source = codegen.generate_source([f], f.name())
    lib = codegen.library_path(source, f.name())
    marker = tmp_path / "marker.txt"
    lib.unlink()
    _plant(lib, marker)  # the manifest still records the genuine bytes
    codegen._LOADED.clear()
    ext = codegen.compile_function(f, fallback=False)
    assert not marker.exists()
    _check_correct(f, ext)
    data = lib.read_bytes()
    lib.unlink()  # never rewrite a mapped library in place
    lib.write_bytes(data + b"\0")
    with pytest.raises(CodegenError, match="does not match its manifest"):
        codegen.load_library(lib, source, f.name())


def test_group_writable_cache_is_refused(cache: Path) -> None:
    cache.mkdir(mode=0o700)
    cache.chmod(0o770)
    with pytest.raises(CodegenError, match="writable by group or others.*chmod 700"):
        codegen.compile_function(_function("gw"), fallback=False)
    cache.chmod(0o700)
    codegen.compile_function(_function("gw"), fallback=False)


def test_cache_of_another_user_is_refused(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cache.mkdir(mode=0o700)
    uid = os.geteuid()
    monkeypatch.setattr(os, "geteuid", lambda: uid + 1)
    with pytest.raises(CodegenError, match="not by this user") as info:
        codegen.cache_dir()
    assert "\n" not in str(info.value)


def test_cache_that_is_a_file_is_refused(cache: Path) -> None:
    cache.write_text("x")
    with pytest.raises(CodegenError, match="not a directory"):
        codegen.cache_dir()


def test_tests_use_a_private_cache() -> None:
    d = Path(os.environ["DA3C_CACHE"])
    assert d.is_dir() and (d.stat().st_mode & 0o077) == 0
    assert d.stat().st_uid == os.geteuid()
