"""E3, DA3C with/without manipulability optimisation (paper Sec. V-A-3).

Usage: ``python sims/e3.py [--json] [--out DIR] [--duration S] [--no-plot]``

Thin wrapper around :mod:`da3c_opt.cli.sim_e3` (the same as ``da3c sim e3``); the scenario file is
``sims/scenarios/e3.toml`` (a copy of the package's) unless ``--scenario`` says otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from da3c_opt.cli import sim_e3 as e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    e3.add_arguments(parser)
    parser.set_defaults(scenario=str(Path(__file__).resolve().parent / "scenarios" / "e3.toml"))
    return e3.run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
