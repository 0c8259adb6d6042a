"""The ``da3c`` command.

Each subcommand lives in its own module under :mod:`da3c_opt.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (called with the parsed
arguments, returning the exit code).

Every failure ends the command with exactly one line on stderr and a non-zero exit, never a
traceback; control characters of user strings echoed in the line are escaped
(:func:`escape_control`):

- a toolkit error (:class:`Da3cError`), or an argument the parser refuses: exit 2;
- a file-system error (read-only or full disk, permission denied, a file where a directory is
  expected): ``error: cannot ... PATH: reason``, exit 1;
- any other exception (a bug): ``internal error: Type: message``, exit 1 (``DA3C_DEBUG=1`` shows
  the traceback instead);
- SIGINT: ``interrupted``, exit 130; SIGTERM: ``terminated``, exit 143 (both unwind, so sweep
  workers and a local Ray instance are stopped).

``kill -USR1 PID`` on a running ``da3c`` process writes every thread's Python stack to the
process's original stderr (:mod:`faulthandler`), to see where a command hangs.

Python warnings raised while the command runs (e.g. numpy RuntimeWarnings) are held back: on
success each is printed as one ``da3c: warning:`` line, on failure they are dropped so that the
error stays the only line. When stderr is not a terminal (scripts, CI), everything else the
command writes to stderr (progress lines, solver chatter of C libraries, worker output) is held
back the same way (file descriptor 2 goes to a temporary file) and replayed only on success; on
a terminal it is shown live.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import signal
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator, Sequence
from typing import Any, NoReturn

from da3c_opt.errors import Da3cError

#: characters escaped in messages: C0/C1 controls, DEL, Unicode line/paragraph separators
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")
#: longest error line printed [characters]
MAX_LINE = 2000


def escape_control(text: str) -> str:
    """``text`` on one line: control characters as ``\\n``, ``\\t``, ``\\xNN``, ``\\uNNNN``; cut
    to :data:`MAX_LINE` characters."""

    def esc(m: re.Match[str]) -> str:
        return m.group().encode("unicode_escape").decode("ascii")

    out = _CONTROL.sub(esc, str(text))
    return out if len(out) <= MAX_LINE else out[: MAX_LINE - 3] + "..."


#: subcommand modules, in the order they appear in ``da3c --help``
COMMAND_MODULES = [
    "da3c_opt.cli.capability_cmd",
    "da3c_opt.cli.team_capability_cmd",
    "da3c_opt.cli.sim_cmd",
    "da3c_opt.cli.demo_cmd",
    "da3c_opt.cli.sweep_cmd",
    "da3c_opt.cli.team_cmd",
    "da3c_opt.cli.reliability_cmd",
    "da3c_opt.cli.bench_cmd",
]


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr (no usage block), exit code 2; subparsers inherit
    the class (``add_subparsers`` defaults to ``type(self)``)."""

    def error(self, message: str) -> NoReturn:
        line = escape_control(f"{self.prog}: error: {message} (see '{self.prog} --help')")
        self.exit(2, line + "\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="da3c",
        description="Ability-aware multi-robot collaborative manipulation (DA3C) toolkit.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in COMMAND_MODULES:
        try:
            module = importlib.import_module(mod)
        except ImportError as exc:  # a missing optional dependency removes the command only
            print(f"da3c: command module {mod} unavailable: {exc}", file=sys.stderr)
            continue
        module.register(sub)
    return parser


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the command unwinds (finally blocks run)."""


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise _Terminated()

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _held_stderr(enabled: bool) -> Iterator[list[bytes]]:
    """While enabled, stderr (Python and fd 2) goes to a temporary file; its content is put in
    the yielded list when the block ends."""
    held: list[bytes] = []
    if not enabled:
        yield held
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield held
        return
    old = sys.stderr
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        sys.stderr = open(2, "w", closefd=False, errors="backslashreplace")  # noqa: SIM115
        try:
            yield held
        finally:
            with contextlib.suppress(Exception):
                sys.stderr.flush()
            sys.stderr = old
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            held.append(tmp.read())


def _stderr_is_terminal() -> bool:
    try:
        return os.isatty(2)
    except OSError:  # pragma: no cover
        return False


def _say(line: str) -> None:
    with contextlib.suppress(OSError, ValueError):
        print(escape_control(line), file=sys.stderr, flush=True)


def _os_error(exc: OSError) -> str:
    what = exc.strerror or str(exc) or type(exc).__name__
    path = exc.filename if exc.filename is not None else ""
    return f"{type(exc).__name__}: {path}{': ' if path else ''}{what}"


def _run_command(args: argparse.Namespace) -> tuple[int, str | None]:
    """(exit code, error line or None)."""
    cmd = f"da3c {args.command}"
    try:
        return int(args.func(args) or 0), None
    except Da3cError as exc:
        return 2, f"{cmd}: error: {type(exc).__name__}: {exc}"
    except KeyboardInterrupt:
        return 130, "da3c: interrupted"
    except _Terminated:
        return 143, "da3c: terminated"
    except BrokenPipeError:  # stdout closed by the reader (da3c ... | head)
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return 1, None
    except OSError as exc:
        return 1, f"{cmd}: error: {_os_error(exc)}"
    except RecursionError:
        return 1, f"{cmd}: error: input nested too deeply"
    except MemoryError:
        return 1, f"{cmd}: error: out of memory"
    except Exception as exc:
        if os.environ.get("DA3C_DEBUG"):
            raise
        return 1, f"{cmd}: internal error: {type(exc).__name__}: {exc} (DA3C_DEBUG=1 shows more)"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    with (
        _sigterm_unwinds(),
        warnings.catch_warnings(record=True) as caught,
        _held_stderr(not _stderr_is_terminal()) as held,
    ):
        warnings.simplefilter("default")
        code, error = _run_command(args)
    if error is not None:
        _say(error)
        return code
    for chunk in held:
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.write(chunk.decode("utf-8", "backslashreplace"))
            sys.stderr.flush()
    for w in caught:
        _say(f"da3c: warning: {w.category.__name__}: {w.message}")
    return code


def _stack_dumps_on_sigusr1() -> None:
    """``SIGUSR1`` writes every thread's stack to a duplicate of the original stderr's
    descriptor (the command may hold fd 2 in a temporary file while it runs)."""
    import faulthandler

    if not hasattr(signal, "SIGUSR1"):  # pragma: no cover - not on Windows
        return
    with contextlib.suppress(OSError, ValueError, RuntimeError):
        faulthandler.register(signal.SIGUSR1, file=os.dup(2), all_threads=True)


def entry() -> NoReturn:
    """The ``da3c`` process: stack dumps on ``SIGUSR1``, then :func:`main` and its exit code."""
    _stack_dumps_on_sigusr1()
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
