"""E1 (paper Sec. V-A-1): ``python sims/e1.py [--json] [--out DIR] [--duration S] [--no-plot]``.

Thin wrapper around :mod:`da3c_opt.cli.sim_e1` (the same as ``da3c sim e1``).
"""

from __future__ import annotations

import argparse
import sys

from da3c_opt.cli import sim_e1 as e1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    e1.add_arguments(parser)
    return e1.run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
