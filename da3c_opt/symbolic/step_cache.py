"""Warm start of the generated team engine: a compiled chunk found by its layout, unbuilt.

:func:`compiled_chunk` returns the compiled chunk function (the C of :mod:`da3c_opt.symbolic.
chunk_driver`, which computes :func:`da3c_opt.symbolic.team_step.build_chunk`) of a
:class:`~da3c_opt.symbolic.team_step.TeamStepLayout` and a chunk length. The plain compile
cache (:mod:`da3c_opt.symbolic.codegen`) is keyed by the generated C source, so a new process
would have to build the CasADi expression graph and generate the source (0.1–1.2 s) only to
find the library it already has. Here a second key, computed without the graph, names a copy
of that library:

    key = SHA-256 of (the layout's fields, the chunk length, every file of the installed
    ``da3c_opt`` package, the CasADi version, the compiler and its flags)

The package's files stand for "the code that builds the step": the symbolic modules read
constants and models from other parts of the package (the RK4 plant, saturation tolerances,
robot models), so any change to the package gives another key (a miss: the graph is built and
the source generated again; gcc runs only if the source changed, by the plain cache).

Trust (``docs/security.md``): loading a library runs it, so an entry is used only when it is
what this project wrote for this key. Each entry is a library ``chunk_KEY.so`` and its manifest
``chunk_KEY.json`` in the private cache directory (:func:`~da3c_opt.symbolic.codegen.cache_dir`,
0700, owned by the user), both written atomically after a verified build. Before
:func:`casadi.external` the manifest must be this format's version and record this full key,
the function's name (a plain identifier) and the SHA-256 of the library's bytes; the library is
opened without following links, checked (regular file of the user, not group/world-writable) and
hashed through that open file. Anything else (no entry, another key, other bytes, a garbage
manifest, a link) is a miss: the library is built and verified by the plain cache and the entry
written again; the refused bytes are never loaded.

The per-part times of the last call (:data:`TIMES`: key, graph build and C source, compile,
load) are kept for the benchmarks.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import re
import shutil
import time
from pathlib import Path
from typing import Any

import casadi as ca

from da3c_opt.symbolic import codegen

#: entry format version (part of the key and of every manifest)
ENTRY_VERSION = 2
#: per-part wall times [s] of the last :func:`compiled_chunk` call and whether it was a hit
TIMES: dict[str, Any] = {}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,200}")
_PACKAGE = Path(__file__).resolve().parents[1]


@functools.cache
def package_fingerprint() -> str:
    """SHA-256 of every file of the ``da3c_opt`` package (relative path and bytes, sorted by
    path; byte-code caches excluded), once per process."""
    root = str(_PACKAGE)
    files = []
    for d, dirs, names in os.walk(root):
        dirs[:] = [x for x in dirs if x != "__pycache__"]
        for nm in names:
            if not nm.endswith((".pyc", ".pyo")):
                path = os.path.join(d, nm)
                files.append((os.path.relpath(path, root).replace(os.sep, "/"), path))
    h = hashlib.sha256()
    for rel, path in sorted(files):
        with open(path, "rb") as f:
            data = f.read()
        r = rel.encode()
        h.update(b"%d:%s%d:" % (len(r), r, len(data)))
        h.update(data)
    return h.hexdigest()


def _canonical(value: Any) -> Any:
    """A JSON value of a layout field: dataclasses by type and every field (in order)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            "type": type(value).__qualname__,
            "fields": [
                [f.name, _canonical(getattr(value, f.name))] for f in dataclasses.fields(value)
            ],
        }
    if isinstance(value, tuple | list):
        return [_canonical(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return repr(value)
    return {"repr": repr(value), "type": type(value).__qualname__}


def chunk_key(layout: Any, n: int) -> str:
    """The entry key of the chunk of ``n`` steps of ``layout`` (module docstring)."""
    cc = codegen.find_compiler()
    material = {
        "version": ENTRY_VERSION,
        "layout": _canonical(layout),
        "n": n,
        "package": package_fingerprint(),
        "casadi": getattr(ca, "__version__", ""),
        "compiler": None if cc is None else shutil.which(cc),
        "flags": list(codegen.BASE_FLAGS),
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


def entry_paths(key: str) -> tuple[Path, Path]:
    """(library, manifest) of the entry ``key`` in the cache directory."""
    d = codegen.cache_dir()
    return d / f"chunk_{key[:32]}.so", d / f"chunk_{key[:32]}.json"


def _manifest(path: Path) -> dict[str, Any] | None:
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read(1 << 16))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def verified_entry(key: str) -> tuple[Path, str] | None:
    """(library, function name) of entry ``key`` when its manifest records this key and the
    library's exact bytes, else ``None`` (it must not be loaded)."""
    lib, man = entry_paths(key)
    m = _manifest(man)
    if m is None or m.get("version") != ENTRY_VERSION or m.get("key") != key:
        return None
    fname = m.get("function")
    if not isinstance(fname, str) or _NAME.fullmatch(fname) is None:
        return None
    got = codegen._read_verified(lib)
    if got is None or m.get("library_sha256") != got[0]:
        return None
    return lib, fname


def _store(key: str, built: Path, fname: str, source: str) -> None:
    """Copy the verified library ``built`` to entry ``key`` and write its manifest."""
    got = codegen._read_verified(built)
    if got is None:  # pragma: no cover - verified by the plain cache just before
        return
    data = built.read_bytes()
    if codegen._sha256(data) != got[0]:  # pragma: no cover - replaced meanwhile
        return
    lib, man = entry_paths(key)
    codegen._write_atomic(lib, data)
    manifest = {
        "version": ENTRY_VERSION,
        "key": key,
        "function": fname,
        "library_sha256": got[0],
        "source_sha256": codegen._sha256(source.encode()),
        "built_from": built.name,
    }
    codegen._write_atomic(man, (json.dumps(manifest, indent=1) + "\n").encode())


def compiled_chunk(layout: Any, n: int) -> Any:
    """The compiled chunk function of ``layout`` with ``n`` steps: a verified entry of this
    key when there is one (no graph built), else built, compiled through the plain cache and
    stored. With no C compiler: the interpreted function (the plain cache warns once).

    Raises:
        CodegenError: compiling or loading failed, or the cache directory is refused.
    """
    from da3c_opt.symbolic.chunk_driver import chunk_source
    from da3c_opt.symbolic.team_step import build_chunk

    TIMES.clear()
    t0 = time.perf_counter()
    key = chunk_key(layout, n) if codegen.find_compiler() is not None else None
    hit = verified_entry(key) if key is not None else None
    TIMES["key_s"] = time.perf_counter() - t0
    if hit is not None:
        t1 = time.perf_counter()
        f = codegen._external(*hit)
        TIMES.update(hit=True, load_s=time.perf_counter() - t1)
        return f
    t1 = time.perf_counter()
    if key is None:  # no compiler: the interpreted chunk (the plain cache warns once)
        f = build_chunk(layout, n)
        TIMES.update(hit=False, graph_s=time.perf_counter() - t1)
        return codegen.compile_function(f)
    source, name = chunk_source(layout, n)  # builds the inner step's graph and its C
    t3 = time.perf_counter()
    built = codegen.compile_source(source, name)
    t4 = time.perf_counter()
    ext = codegen.load_library(built, source, name)
    TIMES.update(hit=False, graph_s=t3 - t1, compile_s=t4 - t3, load_s=time.perf_counter() - t4)
    _store(key, built, name, source)
    return ext


__all__ = [
    "ENTRY_VERSION",
    "TIMES",
    "chunk_key",
    "compiled_chunk",
    "entry_paths",
    "package_fingerprint",
    "verified_entry",
]
