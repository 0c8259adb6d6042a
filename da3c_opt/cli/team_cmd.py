"""``da3c team e2|e3|e5``: the team as one OS process per robot and one for the plant
(:mod:`da3c_opt.runtime`), compared with the in-process simulation of the same scenario."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from typing import Any, NamedTuple

from da3c_opt.errors import InvalidInputError


class Experiment(NamedTuple):
    """What ``da3c team NAME`` runs: its help, how the run goes (``run(args, spec)``, the exit
    code) and the engine of the in-process reference run (numeric teams)."""

    help: str
    run: Callable[[argparse.Namespace, Any], int]
    reference_engine: str = "python"


def _run_e5(args: argparse.Namespace, spec: Any) -> int:
    from da3c_opt.runtime.team_e5 import run_cli

    return run_cli(args, spec)


_AT = re.compile(r"^([^@]+)@([0-9]*\.?[0-9]+)$")


def parse_at(values: list[str] | None, option: str) -> dict[str, float]:
    """``["C@4", ...]`` → {"C": 4.0}; raises InvalidInputError naming ``option``."""
    out: dict[str, float] = {}
    for v in values or []:
        m = _AT.match(v)
        if m is None:
            raise InvalidInputError(option, "ROBOT@SECONDS, e.g. C@4", v)
        if m.group(1) in out:
            raise InvalidInputError(option, "each robot at most once", v)
        out[m.group(1)] = float(m.group(2))
    return out


def register(sub: Any) -> None:
    p = sub.add_parser(
        "team", help="run a team with one process per robot over a transport (zenoh, local)"
    )
    p.add_argument(
        "experiment",
        choices=tuple(EXPERIMENTS),
        help="; ".join(f"{k}: {v.help}" for k, v in EXPERIMENTS.items()),
    )
    p.add_argument(
        "--scenario", default=None, help="scenario TOML or built-in name (default: experiment)"
    )
    p.add_argument(
        "--optimise", action="store_true", help="arms: null-space manipulability optimisation"
    )
    p.add_argument("--transport", default="zenoh", help="zenoh (processes) or local (threads)")
    p.add_argument("--duration", type=float, default=10.0, help="run time [s] (default 10)")
    p.add_argument("--host", default="127.0.0.1", help="address the nodes listen on")
    p.add_argument("--port", type=int, default=0, help="first port (default: free ports)")
    p.add_argument("--kill", action="append", metavar="ROBOT@S", help="kill a robot at S s")
    p.add_argument("--restart", action="append", metavar="ROBOT@S", help="restart it at S s")
    p.add_argument("--net-delay", type=float, default=0.0, help="added delay per message [s]")
    p.add_argument("--net-jitter", type=float, default=0.0, help="added U(0, J) delay [s]")
    p.add_argument("--net-drop", type=float, default=0.0, help="drop probability per message")
    p.add_argument("--start-timeout", type=float, default=60.0, help="[s] for nodes to meet")
    p.add_argument(
        "--engine",
        default="auto",
        help="robots' controller step: auto (compiled where it covers the controller) or python",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="run every node under SCHED_FIFO at this priority (1-99; needs the privilege)",
    )
    p.add_argument("--no-reference", action="store_true", help="skip the in-process run")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from da3c_opt.runtime.supervisor import TeamSpec

    spec = TeamSpec(
        scenario=args.scenario or args.experiment,
        duration=float(args.duration),
        transport=args.transport,
        host=args.host,
        port=int(args.port),
        kills=parse_at(args.kill, "--kill"),
        restarts=parse_at(args.restart, "--restart"),
        net_delay=float(args.net_delay),
        net_jitter=float(args.net_jitter),
        net_drop=float(args.net_drop),
        start_timeout=float(args.start_timeout),
        optimise=bool(args.optimise),
        engine=args.engine,
        rt_priority=args.rt_priority,
    )
    return EXPERIMENTS[args.experiment].run(args, spec)


def _run_numeric(args: argparse.Namespace, spec: Any) -> int:
    """A numeric team (E2, E3): the supervisor's run, the in-process reference, the JSON or
    the table."""
    from da3c_opt.cli.experiment_io import print_json, print_table
    from da3c_opt.runtime.report import reference_scenario, summarise
    from da3c_opt.runtime.supervisor import run_team

    run_, info = run_team(spec)
    reference = None
    if not args.no_reference:
        from da3c_opt.team.loop import simulate
        from da3c_opt.team.scenario import load_scenario

        sc = reference_scenario(load_scenario(spec.scenario), spec.kills)
        engine = EXPERIMENTS[args.experiment].reference_engine
        reference = simulate(
            sc, "aware", optimise=spec.optimise, duration=spec.duration, engine=engine
        )
    out = summarise(spec.transport, run_, info, reference)
    if args.json:
        print_json(out)
        return 0
    rows = [
        [n, v["pid"], v["steps"], v["deadline_misses"], v["period_jitter_ms"], v["messages_sent"]]
        for n, v in out["nodes"].items()
    ]
    lat = out["latency_ms"]
    print_table(
        f"{args.experiment} over {spec.transport}, {spec.duration:g} s; latency p50 "
        f"{lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, max {lat['max']:.3f} ms",
        ["node", "pid", "steps", "misses", "jitter [ms]", "sent"],
        rows,
    )
    ctl = out["controllers"]
    print(f"mean |dev from desired| (x, y) [m/s]: {ctl['runtime']['mean_abs_deviation']}")
    if "in_process" in ctl:
        print(f"  in-process: {ctl['in_process']['mean_abs_deviation']}")
    for e in out["events"]:
        print(f"  event t={e['t']:.3f} s {e['kind']} {e['node']}")
    return 0


#: the experiments ``da3c team`` runs
EXPERIMENTS = {
    "e2": Experiment("the numeric team of E2 (fixed per-axis limits)", _run_numeric),
    "e3": Experiment(
        "the planar arms of E3 (each robot's node runs its own arm)", _run_numeric, "auto"
    ),
    "e5": Experiment("the PyBullet team of E5 (a physics node, one node per robot)", _run_e5),
}
