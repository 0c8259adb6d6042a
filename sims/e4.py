"""E4, on-the-fly adaptation (paper Sec. V-B).

Usage: ``python sims/e4.py [--json] [--out DIR] [--duration S] [--no-plot]``

Thin wrapper around :mod:`da3c_opt.cli.sim_e4` (the same as ``da3c sim e4``); the scenario file is
``sims/scenarios/e4.toml`` (a copy of the package's) unless ``--scenario`` says otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from da3c_opt.cli import sim_e4 as e4


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    e4.add_arguments(parser)
    parser.set_defaults(scenario=str(Path(__file__).resolve().parent / "scenarios" / "e4.toml"))
    return e4.run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
