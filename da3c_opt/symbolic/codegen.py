"""CasADi code generation with a compile cache that only loads what it built.

``compile_function(f)`` emits C for a :class:`casadi.Function` (``CodeGenerator``), compiles it with
the machine's C compiler (``gcc -O3 -fPIC -shared`` or ``$CC``) into a cache directory keyed by a
hash of the generated source and the flags, and loads it with :func:`casadi.external`. With no
compiler it falls back to the interpreted function and warns once.

Trust (see ``docs/security.md``): loading a shared library runs its code (ELF constructors run
at ``dlopen``), so the cache never loads a file it did not build.

- The cache directory is ``$DA3C_CACHE`` or the per-user cache dir (``platformdirs``), created
  with mode 0700. A directory that is not owned by the current user, or that group or others can
  write, is refused with :class:`~da3c_opt.errors.CodegenError` (one line: why, and how to fix).
- Every library ``NAME_KEY.so`` has a manifest ``NAME_KEY.json`` beside it, written atomically
  (temporary file + ``os.replace``), holding the SHA-256 of the library's bytes and of the C
  source that made it. Before loading, the library is opened, checked (a regular file owned by
  the user, not group/world-writable), hashed through that open file and compared with the
  manifest, and the manifest's source hash with the source just generated. Any mismatch (no
  manifest, another source, other bytes) means: compile again into a fresh file (created with
  ``O_EXCL``) that atomically replaces the old one; the old bytes are never loaded.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Any

import casadi as ca

from da3c_opt.errors import CodegenError, InvalidInputError

_WARNED: set[str] = set()
_LOADED: dict[str, Any] = {}
#: compiler flags of every library (extra flags are appended)
BASE_FLAGS = ("-O3", "-fPIC", "-shared")
#: manifest format version
MANIFEST_VERSION = 1


def _default_cache() -> Path:
    try:
        from platformdirs import user_cache_dir

        return Path(user_cache_dir("da3c_opt")) / "codegen"
    except ImportError:  # pragma: no cover - platformdirs is a dependency
        return Path.home() / ".cache" / "da3c_opt" / "codegen"


def check_private_dir(path: Path, what: str = "code cache") -> None:
    """Refuse a directory that another user could write (or that is not one).

    Raises:
        CodegenError: ``path`` is not a directory, is not owned by the current user, or is
            group- or world-writable.
    """
    try:
        st = os.stat(path)
    except OSError as exc:
        raise CodegenError(f"{what} {path}: cannot be read ({exc.strerror})", source=path) from None
    if not stat.S_ISDIR(st.st_mode):
        raise CodegenError(f"{what} {path} is not a directory (set DA3C_CACHE)", source=path)
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    if uid is not None and st.st_uid != uid:
        raise CodegenError(
            f"{what} {path} is owned by uid {st.st_uid}, not by this user (uid {uid}): "
            "another user could plant code there; point DA3C_CACHE to a directory of your own",
            source=path,
        )
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CodegenError(
            f"{what} {path} is writable by group or others (mode {stat.S_IMODE(st.st_mode):o}): "
            f"another user could plant code there; run 'chmod 700 {path}' or set DA3C_CACHE",
            source=path,
        )


def cache_dir() -> Path:
    """Directory holding generated sources and shared libraries (created with mode 0700).

    Raises:
        CodegenError: it cannot be created, or another user could write it
            (:func:`check_private_dir`).
    """
    env = os.environ.get("DA3C_CACHE")
    p = Path(env) if env else _default_cache()
    if not p.exists():
        try:
            p.mkdir(parents=True, mode=0o700)
            os.chmod(p, 0o700)  # mkdir's mode is masked by the umask
        except FileExistsError:  # made by a concurrent process: checked below
            pass
        except OSError as exc:
            raise CodegenError(
                f"code cache {p}: cannot be created ({exc.strerror}); set DA3C_CACHE", source=p
            ) from None
    check_private_dir(p)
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
    with tempfile.TemporaryDirectory() as tmp:  # generate() writes PREFIX + name, no chdir
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def library_path(source: str, name: str, extra_flags: list[str] | None = None) -> Path:
    """Where the library of ``source`` lives in the cache (``NAME_KEY.so``)."""
    flags = [*BASE_FLAGS, *(extra_flags or [])]
    key = _sha256((source + " ".join(flags)).encode())[:16]
    return cache_dir() / f"{name}_{key}.so"


def manifest_path(lib: Path) -> Path:
    """The manifest beside library ``lib``."""
    return lib.with_suffix(".json")


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to a fresh file in ``path``'s directory, then rename it over ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _read_verified(path: Path) -> tuple[str, tuple[int, int]] | None:
    """(SHA-256, (device, inode)) of a regular file owned by this user and not writable by
    others, read through one open file; ``None`` when it is missing or fails a check."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None
        if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
            return None
        h = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            h.update(chunk)
        return h.hexdigest(), (st.st_dev, st.st_ino)
    finally:
        os.close(fd)


def _manifest(lib: Path) -> dict[str, Any] | None:
    try:
        with open(manifest_path(lib), "rb") as f:
            data = json.loads(f.read(1 << 16))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def verify_library(lib: Path, source: str) -> tuple[int, int] | None:
    """(device, inode) of ``lib`` when its manifest records this source and its exact bytes,
    else ``None`` (missing, planted, altered or stale: it must not be loaded)."""
    manifest = _manifest(lib)
    if manifest is None or manifest.get("source_sha256") != _sha256(source.encode()):
        return None
    got = _read_verified(lib)
    if got is None or manifest.get("library_sha256") != got[0]:
        return None
    return got[1]


def _build(source: str, lib: Path, flags: list[str]) -> None:
    """Compile ``source`` into a fresh file that replaces ``lib``, then write its manifest."""
    cc = find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set $CC or install gcc)")
    d = lib.parent
    src = lib.with_suffix(".c")
    _write_atomic(src, source.encode())
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{lib.stem}.", suffix=".so")  # O_EXCL, mode 0600
    os.close(fd)
    try:
        proc = subprocess.run(
            [cc, *flags, str(src), "-o", tmp, "-lm"], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            raise CodegenError(
                f"compiling {src} failed (exit {proc.returncode})", source=src, output=proc.stderr
            )
        got = _read_verified(Path(tmp))
        if got is None:  # pragma: no cover - the compiler wrote a file we cannot check
            raise CodegenError(f"compiling {src} produced no readable library", source=src)
        manifest = {
            "version": MANIFEST_VERSION,
            "library": lib.name,
            "library_sha256": got[0],
            "source_sha256": _sha256(source.encode()),
            "compiler": cc,
            "flags": flags,
        }
        os.replace(tmp, lib)  # atomic: concurrent processes never see a half-written library
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _write_atomic(manifest_path(lib), (json.dumps(manifest, indent=1) + "\n").encode())


def compile_source(source: str, name: str, extra_flags: list[str] | None = None) -> Path:
    """Compile C source to a shared library in the cache; an existing library is reused only
    when :func:`verify_library` accepts it, else it is rebuilt into a fresh file.

    Raises:
        CodegenError: no compiler, compilation failed, or the cache is refused.
    """
    flags = [*BASE_FLAGS, *(extra_flags or [])]
    lib = library_path(source, name, extra_flags)
    if verify_library(lib, source) is None:
        _build(source, lib, flags)
    return lib


def load_library(lib: Path, source: str, function_name: str) -> Any:
    """:func:`casadi.external` of ``lib`` after checking it against its manifest.

    Raises:
        CodegenError: the library does not match its manifest (never loaded), or loading failed.
    """
    ident = verify_library(lib, source)
    if ident is None:
        raise CodegenError(f"{lib} does not match its manifest: not loaded", source=lib)
    return _external(lib, function_name)


def _external(lib: Path, function_name: str) -> Any:
    """:func:`casadi.external` of a library the caller has just verified."""
    try:
        return ca.external(function_name, str(lib))
    except Exception as exc:  # casadi raises RuntimeError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CodegenError(f"loading {lib} failed: {first}", source=lib) from None


def compile_function(f: Any, name: str | None = None, fallback: bool = True) -> Any:
    """A compiled (``casadi.external``) copy of CasADi function ``f``.

    Args:
        f: a :class:`casadi.Function`.
        name: base name of the generated files (default ``f.name()``).
        fallback: with no compiler, return ``f`` itself and warn once (instead of raising).

    Raises:
        InvalidInputError: ``f`` is not a CasADi function.
        CodegenError: compilation or loading failed, the cache directory is refused, or no
            compiler and ``fallback`` is False.
    """
    if not isinstance(f, ca.Function):
        raise InvalidInputError("f", "a casadi.Function", f)
    base = name or f.name()
    try:
        source = generate_source([f], base)
        key = _sha256(source.encode())[:16]
        if key in _LOADED:
            return _LOADED[key]
        if find_compiler() is None:
            raise CodegenError("no C compiler found (set $CC or install gcc)")
        lib = compile_source(source, base)
    except CodegenError as exc:
        if fallback and find_compiler() is None:
            _warn_once(
                "nocc", "no C compiler found: using interpreted CasADi instead of generated code"
            )
            return f
        raise exc
    ext = load_library(lib, source, f.name())
    _LOADED[key] = ext
    return ext
