"""The output directory of a sweep: safe names, no writes through symbolic links, and the spec
record that keeps one experiment per directory.

- :func:`check_name`: a spec's ``name`` names the default output directory
  (``da3c_out/sweeps/NAME``), so it must stay one plain path component: no separator, no ``..``,
  not absolute, no leading dot, no control character.
- :func:`prepare_out_dir` refuses an output directory that is a symbolic link; every file of the
  directory is opened with ``O_NOFOLLOW`` (:func:`open_nofollow`) or written to a fresh temporary
  file renamed over it (:func:`write_atomic`), so a link planted in its place is never followed.
- ``OUT/sweep.json`` (:func:`check_spec_record`, :func:`write_spec_record`) holds the SHA-256 of the
  normalised spec (:func:`normalised_spec`: target, seed, samples, parameters, base, metrics,
  imports; the name and description do not change results) and the spec itself. A resume with
  another spec is refused naming the changed fields; only raising ``samples`` of a spec without
  grid parameters, or appending values to the outermost grid parameter, is accepted (it adds
  runs, the old ones stay the first ones with the same seeds).
  :func:`fresh_run_dir` gives the directory of a separate run (``--new``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from da3c_opt.errors import OutputError, ScenarioError

#: the spec record in the output directory
RECORD = "sweep.json"
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def check_name(name: Any) -> str:
    """``name`` when it is one plain path component, else :class:`ScenarioError` on ``name``."""
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError("name", "a non-empty string", name)
    bad = None
    if _CONTROL.search(name):
        bad = "no control characters"
    elif "/" in name or "\\" in name or (os.altsep and os.altsep in name) or ":" in name:
        bad = "no path separator or drive"
    elif name.startswith(".") or ".." in name:
        bad = "no leading dot and no '..'"
    elif len(name) > 100:
        bad = "at most 100 characters"
    if bad:
        raise ScenarioError(
            "name", f"a plain directory name ({bad}), got {name!r}", name[:100] + "..."
        )
    return name


def _oserror(path: Path, exc: OSError) -> OutputError:
    return OutputError(path, f"cannot be written ({exc.strerror or type(exc).__name__})")


def prepare_out_dir(out: Path) -> Path:
    """Create ``out`` (parents too) and check it is a real directory, not a symbolic link.

    Raises:
        OutputError: ``out`` is a link, a file, or cannot be created.
    """
    if out.is_symlink():
        raise OutputError(out, "is a symbolic link: refusing to write through it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(out, "exists and is not a directory") from None
    except OSError as exc:
        raise _oserror(out, exc) from None
    if not stat.S_ISDIR(os.lstat(out).st_mode):  # pragma: no cover - raced by another process
        raise OutputError(out, "is not a directory")
    return out


def open_nofollow(path: Path, mode: str) -> IO[Any]:
    """Open ``path`` (``"r"``, ``"a"``, ``"rb"``, ``"rb+"``; text modes in UTF-8) without
    following a symbolic link in its place.

    Raises:
        OutputError: ``path`` is a symbolic link or cannot be opened.
    """
    flags = {
        "r": os.O_RDONLY,
        "a": os.O_WRONLY | os.O_APPEND | os.O_CREAT,
        "rb": os.O_RDONLY,
        "rb+": os.O_RDWR,
    }[mode]
    try:
        fd = os.open(path, flags | _NOFOLLOW, 0o644)
    except OSError as exc:
        if path.is_symlink():
            raise OutputError(path, "is a symbolic link: refusing to write through it") from None
        raise _oserror(path, exc) from None
    if "b" in mode:
        return os.fdopen(fd, mode)
    return os.fdopen(fd, mode, newline="", encoding="utf-8")


def write_atomic(path: Path, data: bytes | Callable[[Path], object]) -> Path:
    """Write ``data`` (bytes, or a function writing a given path) to a fresh file beside ``path``
    and rename it over ``path``: a link in its place is replaced, never followed.

    Raises:
        OutputError: the file cannot be written.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    except OSError as exc:
        raise _oserror(path, exc) from None
    try:
        with os.fdopen(fd, "wb") as f:
            if isinstance(data, bytes):
                f.write(data)
        if not isinstance(data, bytes):
            data(Path(tmp))
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _oserror(path, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


# --------------------------------------------------------------------------- spec record
def normalised_spec(spec: Any) -> dict[str, Any]:
    """The fields of a :class:`~da3c_opt.sweep.spec.SweepSpec` that decide its results, as JSON
    values (tuples as lists, parameters by name)."""
    params = {
        p.name: {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in (
                ("kind", p.kind),
                ("values", p.values),
                ("weights", p.weights),
                ("low", p.low),
                ("high", p.high),
                ("mean", p.mean),
                ("std", p.std),
            )
        }
        for p in spec.parameters
    }
    data = {
        "target": spec.target,
        "seed": spec.seed,
        "samples": spec.samples,
        "parameters": params,
        "parameter_order": list(spec.parameter_names),
        "base": dict(spec.base),
        "metrics": list(spec.metrics),
        "imports": list(spec.imports),
    }
    return json.loads(json.dumps(data, sort_keys=True, default=str))


def spec_hash(normalised: dict[str, Any]) -> str:
    """SHA-256 of a normalised spec (sorted JSON)."""
    text = json.dumps(normalised, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _changed(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict) and key in ("parameters", "base"):
            out += [f"{key}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        else:
            out.append(key)
    return out


def _table_has_rows(table: Path) -> bool:
    try:
        with open_nofollow(table, "rb") as f:
            return f.read(1 << 20).count(b"\n") >= 2
    except OutputError:
        return table.is_symlink()


def _read_record(out: Path) -> dict[str, Any] | None:
    path = out / RECORD
    if not path.exists() and not path.is_symlink():
        return None
    try:
        with open_nofollow(path, "r") as f:
            data = json.loads(f.read(1 << 22))
        spec = data["spec"]
        if not isinstance(spec, dict) or data["spec_sha256"] != spec_hash(spec):
            raise ValueError("hash mismatch")
    except (OutputError, ValueError, KeyError, TypeError) as exc:
        raise ScenarioError(
            "out", f"a readable spec record; {path} is damaged ({exc}): use --new", str(path)
        ) from None
    return spec


def _grows(old: dict[str, Any], new: dict[str, Any], changed: list[str]) -> bool:
    """``new`` only adds runs after ``old``'s, which keep their indices (hence their seeds and
    run ids): more ``samples`` of a spec without grid parameters, or more values appended to
    the outermost grid parameter (the one varying slowest)."""
    if changed == ["samples"]:
        no_grid = not any(p["kind"] == "grid" for p in new["parameters"].values())
        return no_grid and new["samples"] >= old["samples"]
    if len(changed) != 1 or not changed[0].startswith("parameters."):
        return False
    name = changed[0].removeprefix("parameters.")
    grid = [n for n in new["parameter_order"] if new["parameters"][n]["kind"] == "grid"]
    a, b = old["parameters"].get(name), new["parameters"][name]
    if not grid or grid[0] != name or a is None or a["kind"] != "grid":
        return False
    same_rest = all(a[k] == b[k] for k in a if k != "values")
    return same_rest and b["values"][: len(a["values"])] == a["values"]


def check_spec_record(out: Path, spec: Any, table: Path) -> None:
    """Refuse to resume in ``out`` a sweep whose spec differs from the one recorded there.

    Raises:
        ScenarioError: on ``out``, naming the changed fields (or a table without a record).
    """
    new = normalised_spec(spec)
    old = _read_record(out)
    if old is None:
        if _table_has_rows(table):
            raise ScenarioError(
                "out",
                f"a directory of this sweep: {table} has results but no spec record "
                f"{RECORD} (made by another version?); pass --new or another --out",
                str(out),
            )
        return
    changed = _changed(old, new)
    if not changed:
        return
    if _grows(old, new, changed):
        return
    raise ScenarioError(
        "out",
        f"the spec this directory was made with; changed: {', '.join(changed)} "
        f"(pass --new for a separate run, or another --out)",
        str(out),
    )


def write_spec_record(out: Path, spec: Any) -> None:
    """Write ``OUT/sweep.json`` (the normalised spec and its hash) atomically."""
    new = normalised_spec(spec)
    text = json.dumps({"spec_sha256": spec_hash(new), "spec": new}, indent=1, sort_keys=True)
    write_atomic(out / RECORD, (text + "\n").encode())


def fresh_run_dir(out: Path) -> Path:
    """``out`` when it does not exist yet, else the first free ``out-2``, ``out-3``, …"""
    for candidate in _candidates(out):
        if not candidate.exists() and not candidate.is_symlink():
            return candidate
    raise OutputError(out, "no free directory name for a new run")  # pragma: no cover


def _candidates(out: Path) -> Iterator[Path]:
    yield out
    for n in range(2, 10_000):
        yield out.with_name(f"{out.name}-{n}")


__all__ = [
    "RECORD",
    "check_name",
    "check_spec_record",
    "fresh_run_dir",
    "normalised_spec",
    "open_nofollow",
    "prepare_out_dir",
    "spec_hash",
    "write_atomic",
    "write_spec_record",
]
