"""The ``da3c`` command.

Each subcommand lives in its own module under :mod:`da3c_opt.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (called with the parsed
arguments, returning the exit code). Errors of the toolkit (:class:`Da3cError`) end the command
with one readable line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from da3c_opt.errors import Da3cError

#: subcommand modules, in the order they appear in ``da3c --help``
COMMAND_MODULES = [
    "da3c_opt.cli.capability_cmd",
    "da3c_opt.cli.team_capability_cmd",
    "da3c_opt.cli.sim_cmd",
    "da3c_opt.cli.demo_cmd",
    "da3c_opt.cli.sweep_cmd",
    "da3c_opt.cli.bench_cmd",
]


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr (no usage block), exit code 2; subparsers inherit
    the class (``add_subparsers`` defaults to ``type(self)``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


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


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except Da3cError as exc:
        print(f"da3c {args.command}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("da3c: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
