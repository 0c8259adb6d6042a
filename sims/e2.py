"""E2, ability-aware vs ability-agnostic (paper Sec. V-A-2).

Usage: ``python sims/e2.py [--json] [--out DIR] [--duration S] [--no-plot]``

Thin wrapper around :mod:`da3c_opt.cli.sim_e2` (the same as ``da3c sim e2``); the scenario file is
``sims/scenarios/e2.toml`` (a copy of the package's) unless ``--scenario`` says otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from da3c_opt.cli import sim_e2 as e2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    e2.add_arguments(parser)
    parser.set_defaults(scenario=str(Path(__file__).resolve().parent / "scenarios" / "e2.toml"))
    return e2.run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
