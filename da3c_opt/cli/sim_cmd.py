"""``da3c sim EXPERIMENT``: the paper's experiments.

Each experiment is a module exposing ``add_arguments(parser)`` and ``run(args) -> int``; the
common options ``--json`` and ``--out DIR`` are added here.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

#: experiment id -> module implementing it
EXPERIMENTS: dict[str, str] = {
    "e1": "da3c_opt.cli.sim_e1",
    "e2": "da3c_opt.cli.sim_e2",
    "e3": "da3c_opt.cli.sim_e3",
    "e4": "da3c_opt.cli.sim_e4",
    "e5": "da3c_opt.cli.sim_e5",
}

_HELP = {
    "e1": "three planar arms, null-space force-manipulability optimisation (paper V-A-1)",
    "e2": "ability-aware vs ability-agnostic adaptive control (paper V-A-2)",
    "e3": "DA3C with and without manipulability optimisation on a circle (paper V-A-3)",
    "e4": "on-the-fly adaptation: mass, friction and robot faults (paper V-B)",
    "e5": "PyBullet heterogeneous team: iiwa, Panda, mobile manipulator (paper V-C)",
}


def register(sub: Any) -> None:
    p = sub.add_parser("sim", help="run one of the paper's experiments (e1 ... e5)")
    exp = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    for name, modname in EXPERIMENTS.items():
        try:
            module = importlib.import_module(modname)
        except ImportError:
            continue
        ep = exp.add_parser(name, help=_HELP.get(name, ""))
        ep.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        ep.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
        module.add_arguments(ep)
        ep.set_defaults(func=module.run)
    p.set_defaults(func=lambda args: _no_experiment(p, args))


def _no_experiment(p: argparse.ArgumentParser, args: Any) -> int:
    p.print_help()
    return 1
