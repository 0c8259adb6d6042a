"""E5 (paper Sec. V-C): ``python sims/e5.py [--json] [--out DIR] [--duration S] [--scenario FILE]
[--shutdown C@10] [--gif] [--gui] [--compare]``.

Thin wrapper around :mod:`da3c_opt.experiments.e5` (the same runner as ``da3c demo``): a KUKA
iiwa, a Franka Panda and a mobile manipulator push an object along a circle in PyBullet,
each with its own DA3C stack. Writes ``e5.png`` (like the paper's Fig. 11), ``e5.npz``, ``e5.csv``,
``e5_summary.json`` (and ``e5.gif`` with ``--gif``) to ``--out``.
"""

from __future__ import annotations

import argparse
import sys

from da3c_opt.cli import sim_e5 as e5
from da3c_opt.errors import Da3cError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    e5.add_arguments(parser)
    try:
        return e5.run(parser.parse_args(argv))
    except Da3cError as exc:
        print(f"e5: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
