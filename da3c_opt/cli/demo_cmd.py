"""``da3c demo``: the toolkit's main job — experiment E5 on built-in defaults.

Three heterogeneous robots (KUKA iiwa, Franka Panda, mobile manipulator) push an object along a
circle in PyBullet (DIRECT mode), each running its own DA3C stack. Prints the summary (or one
JSON object with ``--json``), writes figures and logs to ``--out`` (default ``./da3c_out``).
"""

from __future__ import annotations

import argparse
from typing import Any

DEFAULT_DURATION = 20.0  # [s] simulated


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="run the PyBullet heterogeneous team (experiment E5) on built-in defaults",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help=f"simulated time [s] (default {DEFAULT_DURATION:g})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", default="da3c_out", help="output directory (default ./da3c_out)")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI (needs a display)")
    p.add_argument("--gif", action="store_true", help="also render a headless animation e5.gif")
    p.add_argument("--scenario", default=None, help="an E5 scenario TOML instead of the defaults")
    p.add_argument(
        "--shutdown", default=None, metavar="LABEL@T", help="switch robot LABEL off at T [s]"
    )
    from da3c_opt.cli.sim_e5 import add_compare_argument

    add_compare_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from da3c_opt.cli.sim_e5 import config_from_args, print_result
    from da3c_opt.experiments.e5 import run_with_outputs

    cfg = config_from_args(args, default_duration=DEFAULT_DURATION)
    result, paths = run_with_outputs(cfg, args.out, progress=True, gif=args.gif)
    out = None
    if args.json:
        s = result.summary()
        out = {
            "robots": {
                k: {"max_force": v["max_force"], "force_limit": v["force_limit"]}
                for k, v in s["robots"].items()
            },
            "mean_abs_error": s["mean_abs_error"],
            "real_time_factor": s["real_time_factor"],
            "messages": s["messages"],
        }
    print_result(args, cfg, result, paths, out)
    return 0
