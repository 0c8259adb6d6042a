"""CasADi code generation with a compile cache.

``compile_function(f)`` emits C for a :class:`casadi.Function` (``CodeGenerator``), compiles it with
the machine's C compiler (``gcc -O3 -fPIC -shared`` or ``$CC``) into a cache directory keyed by a
hash of the generated source, and loads it with :func:`casadi.external`. The cache directory is
``$DA3C_CACHE`` or the user cache dir (``platformdirs``). With no compiler it falls back to the
interpreted function and warns once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Any

import casadi as ca

from da3c_opt.errors import CodegenError, InvalidInputError

_WARNED: set[str] = set()
_LOADED: dict[str, Any] = {}


def cache_dir() -> Path:
    """Directory holding generated sources and shared libraries (created on demand)."""
    env = os.environ.get("DA3C_CACHE")
    if env:
        p = Path(env)
    else:
        try:
            from platformdirs import user_cache_dir

            p = Path(user_cache_dir("da3c_opt")) / "codegen"
        except ImportError:  # pragma: no cover
            p = Path.home() / ".cache" / "da3c_opt" / "codegen"
    p.mkdir(parents=True, exist_ok=True)
    return p


def find_compiler() -> str | None:
    """The C compiler to use (``$CC``, then gcc, cc, clang), or ``None``."""
    for cand in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def _warn_once(key: str, msg: str) -> None:
    if key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)


def generate_source(functions: list[Any], name: str) -> str:
    """C source of ``functions`` (casadi.Function objects) as one translation unit."""
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "mex": False})
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
            return (Path(tmp) / f"{name}.c").read_text()
        finally:
            os.chdir(cwd)


def compile_source(source: str, name: str, extra_flags: list[str] | None = None) -> Path:
    """Compile C source to a shared library in the cache (reused when the hash matches)."""
    cc = find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set $CC or install gcc)")
    flags = ["-O3", "-fPIC", "-shared"] + list(extra_flags or [])
    key = hashlib.sha256((source + " ".join(flags)).encode()).hexdigest()[:16]
    d = cache_dir()
    lib = d / f"{name}_{key}.so"
    if lib.exists():
        return lib
    src = d / f"{name}_{key}.c"
    src.write_text(source)
    tmp_lib = d / f"{name}_{key}.{os.getpid()}.tmp.so"
    proc = subprocess.run(
        [cc, *flags, str(src), "-o", str(tmp_lib), "-lm"],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise CodegenError(
            f"compiling {src} failed (exit {proc.returncode})", source=src, output=proc.stderr
        )
    os.replace(tmp_lib, lib)  # atomic: concurrent processes never see a half-written library
    return lib


def compile_function(f: Any, name: str | None = None, fallback: bool = True) -> Any:
    """A compiled (``casadi.external``) copy of CasADi function ``f``.

    Args:
        f: a :class:`casadi.Function`.
        name: base name of the generated files (default ``f.name()``).
        fallback: with no compiler, return ``f`` itself and warn once (instead of raising).

    Raises:
        InvalidInputError: ``f`` is not a CasADi function.
        CodegenError: compilation or loading failed (or no compiler and ``fallback`` is False).
    """
    if not isinstance(f, ca.Function):
        raise InvalidInputError("f", "a casadi.Function", f)
    base = name or f.name()
    try:
        source = generate_source([f], base)
        key = hashlib.sha256(source.encode()).hexdigest()[:16]
        if key in _LOADED:
            return _LOADED[key]
        lib = compile_source(source, base)
    except CodegenError as exc:
        if fallback and find_compiler() is None:
            _warn_once(
                "nocc", "no C compiler found: using interpreted CasADi instead of generated code"
            )
            return f
        raise exc
    try:
        ext = ca.external(f.name(), str(lib))
    except Exception as exc:  # casadi raises RuntimeError
        raise CodegenError(f"loading {lib} failed: {exc}", source=lib) from None
    _LOADED[key] = ext
    return ext
