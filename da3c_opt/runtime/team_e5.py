"""``da3c team e5``: the PyBullet team (E5) as one plant node and one node per robot
(:mod:`da3c_opt.runtime.roles_e5`), gathered into the :class:`E5Result` of ``da3c demo`` and
compared with the in-process run of the same configuration.

The supervisor's machinery is the one of ``da3c team e2`` (:mod:`da3c_opt.runtime.supervisor`:
processes or threads, kills, clean-up); only the nodes' role and the gathering differ.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from types import SimpleNamespace
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError
from da3c_opt.experiments.e5_config import E5Config
from da3c_opt.runtime.roles_e5 import ROBOT_FIELDS, e5_config


def check_e5_spec(spec: Any, cfg: E5Config) -> None:
    """What ``da3c team e5`` refuses beyond :func:`~da3c_opt.runtime.supervisor.check_spec`:
    more than one kill (the in-process reference switches one robot off) and ``--optimise``
    (the E5 stack's null-space tracking is always on). A restart is the killed robot's (checked
    there); whether it can re-grasp is decided when it is back (:func:`check_regrasp`)."""
    from da3c_opt.runtime.supervisor import check_spec

    check_spec(spec, tuple(s.label for s in cfg.robots))
    if len(spec.kills) > 1:
        raise InvalidInputError("--kill", "at most one robot for e5", spec.kills)
    if spec.optimise:
        raise InvalidInputError(
            "--optimise", "no --optimise for e5 (its robots always track manipulability)", True
        )


def check_regrasp(spec: Any, cfg: E5Config, events: list[dict[str, Any]]) -> None:
    """Refuse a run whose restarted robot could not re-grasp (InvalidInputError naming
    ``--restart``: the gap and the tolerance). A restart that did not come back before the
    run ended is in the events (``rejoin_failed``, or no ``peer_rejoined``), as for e2."""
    from da3c_opt.runtime.roles_e5 import regrasp_tolerance

    for name, t in spec.restarts.items():
        mine = [e for e in events if e.get("node") == name]
        refused = next((e for e in mine if e["kind"] == "regrasp_refused"), None)
        if refused is not None:
            tol = regrasp_tolerance(cfg, next(s for s in cfg.robots if s.label == name))
            raise InvalidInputError(
                "--restart",
                f"a restart while {name}'s gripper is within {tol * 1e3:.1f} mm of its grasp "
                f"point (f_max / stiffness); at t = {refused['t']:.3f} s it was "
                f"{refused['gap_m'] * 1e3:.1f} mm away: the released object moved on",
                f"{name}@{t:g}",
            )


def e5_result(
    cfg: E5Config, plant: dict[str, Any], records: dict[str, Any], events: list[Any]
) -> Any:
    """The plant's logs as the :class:`E5Result` of ``da3c demo`` (same fields, same metrics):
    the modified reference is the mean of the active robots' copies, as in-process; messages
    and bytes are the robots' deficiency sends; wall and CPU time are the plant's."""
    from da3c_opt.experiments.e5 import _result, nominal_reference, reference_inputs

    dt = cfg.world.dt
    N = plant["position"].shape[0]
    V_des, _ = reference_inputs(
        nominal_reference(cfg), np.arange(N) * dt, cfg.circle_radius, cfg.circle_period
    )
    logs = {s.label: {f: plant[f"{s.label}_{f}"] for f in ROBOT_FIELDS} for s in cfg.robots}
    on = np.stack([logs[s.label]["active"] > 0 for s in cfg.robots], axis=1)  # (N, K)
    refs = np.stack([logs[s.label]["xdot_ref"] for s in cfg.robots], axis=1)  # (N, K, 3)
    n_on = on.sum(axis=1)
    vref = np.where(
        n_on[:, None] > 0, (refs * on[..., None]).sum(axis=1) / np.maximum(n_on, 1)[:, None], V_des
    )
    violations = sum(
        int(((logs[s.label]["torque_ratio"] > 1.0) & on[:, i]).sum())
        for i, s in enumerate(cfg.robots)
        if s.control == "torque"
    )
    sends = [
        r.get("by_topic", {}).get("deficiency", [0, 0])
        for n, rs in records.items()
        if n != "plant"
        for r in rs
    ]
    bus = SimpleNamespace(messages=sum(s[0] for s in sends), bytes=sum(s[1] for s in sends))
    p = records["plant"][0]
    notes = [f"t={e['t']:.3f} s: {e['kind']} {e['node']}" for e in events]
    return _result(
        cfg,
        plant["position"],
        plant["velocity"],
        V_des,
        vref,
        logs,
        bus,
        (p["wall_s"], p["cpu_s"]),
        violations,
        notes,
    )


def run_team_e5(spec: Any) -> tuple[Any, dict[str, Any]]:
    """Run ``spec`` (a :class:`~da3c_opt.runtime.supervisor.TeamSpec` whose scenario is ``e5``
    or an E5 TOML): the :class:`E5Result` and the nodes' records, events and the plant's
    command ages [steps] (``ages``: plant slot − slot of the state the applied command
    answered; ``aims``: plant slot − slot the command was computed for, 0 when the node's
    horizon was right), each robot's measured joint positions per slot (``q``: {label: (N,
    n)})."""
    from da3c_opt.runtime.supervisor import gather, node_configs, run_processes, run_threads

    cfg = e5_config(spec.scenario, spec.duration)
    check_e5_spec(spec, cfg)
    names = tuple(s.label for s in cfg.robots)
    events: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="da3c_team_e5_") as out:
        cfgs = [dataclasses.replace(c, experiment="e5") for c in node_configs(spec, names, out)]
        if spec.transport == "zenoh":
            run_processes(spec, cfgs, events)
        else:
            run_threads(spec, cfgs)
        records, plant = gather(out)
    events.extend(json.loads(str(plant.pop("events"))))
    events.extend(e for n, recs in records.items() for r in recs for e in r.pop("events", []))
    events.sort(key=lambda e: e["t"])
    check_regrasp(spec, cfg, events)
    ages = plant.pop("command_age_steps")
    aims = plant.pop("command_aim_error_steps")
    joints = {s.label: plant.pop(f"{s.label}_q") for s in cfg.robots}
    return e5_result(cfg, plant, records, events), {
        "records": records,
        "events": events,
        "ages": ages,
        "aims": aims,
        "q": joints,
        "config": cfg,
    }


def _node_e5(recs: list[dict[str, Any]], killed: list[int]) -> dict[str, Any]:
    """The e2 numbers of a node, and for a robot its slots without a new sample and its stack
    steps on a held sample (:class:`~da3c_opt.runtime.roles_e5.RobotE5Role`)."""
    from da3c_opt.runtime.report import node_summary

    out = node_summary(recs, killed)
    for key in ("stale_slots", "held_steps", "ahead_samples"):
        if key in recs[0]:
            out[key] = sum(int(r[key]) for r in recs)
    return out


def summarise_e5(transport: str, result: Any, info: dict[str, Any], reference: Any) -> dict:
    """The JSON of ``da3c team e5``: the e2 keys (``transport``, ``nodes``, ``latency_ms``,
    ``latency_by_topic_ms``, ``events``), ``controllers`` with the ``da3c demo`` summary of the
    run and of the in-process reference and their ``deviation_ratio`` (per axis: the runtime's
    mean |ẋ − ẋ_des| over the in-process one's), ``command_age_steps`` and
    ``command_aim_error_steps`` (p50, p99, max, count)."""
    from da3c_opt.runtime.report import quantiles, quantiles_ms

    records, events = info["records"], info["events"]
    by_topic: dict[str, list[float]] = {}
    for recs in records.values():
        for r in recs:
            for topic, lat in r["latency"].items():
                by_topic.setdefault(topic, []).extend(lat)
    mine = result.summary()
    controllers: dict[str, Any] = {"runtime": mine}
    if reference is not None:
        ref = reference.summary()
        controllers["in_process"] = ref
        controllers["deviation_ratio"] = [
            float(a / b) if b > 0 else 0.0
            for a, b in zip(mine["mean_abs_deviation"], ref["mean_abs_deviation"], strict=True)
        ]
    killed = {e["node"]: [e["pid"]] for e in events if e["kind"] == "killed"}
    return {
        "transport": transport,
        "nodes": {n: _node_e5(recs, killed.get(n, [])) for n, recs in records.items()},
        "latency_ms": quantiles_ms([x for v in by_topic.values() for x in v]),
        "latency_by_topic_ms": {t: quantiles_ms(v) for t, v in sorted(by_topic.items())},
        "command_age_steps": quantiles(info["ages"]),
        "command_aim_error_steps": quantiles(info["aims"]),
        "controllers": controllers,
        "events": events,
    }


def run_cli(args: argparse.Namespace, spec: Any) -> int:
    """``da3c team e5`` (options of :mod:`da3c_opt.cli.team_cmd`, ``spec`` the TeamSpec they
    give; the default scenario is the built-in E5)."""
    from da3c_opt.cli.experiment_io import print_json, print_table

    result, info = run_team_e5(spec)
    reference = None
    if not args.no_reference:
        from da3c_opt.experiments.e5 import run_e5

        cfg = info["config"]
        shutdown = next(iter(spec.kills.items()), None)
        reference = run_e5(dataclasses.replace(cfg, shutdown=shutdown))
    out = summarise_e5(spec.transport, result, info, reference)
    if args.json:
        print_json(out)
        return 0
    rows = [
        [
            n,
            v["pid"],
            v["steps"],
            v["deadline_misses"],
            v["period_jitter_ms"],
            v["messages_sent"],
            v["cpu_share"],
        ]
        for n, v in out["nodes"].items()
    ]
    lat, age = out["latency_ms"], out["command_age_steps"]
    print_table(
        f"e5 over {spec.transport}, {spec.duration:g} s; latency p50 {lat['p50']:.3f} ms, "
        f"p99 {lat['p99']:.3f} ms, max {lat['max']:.3f} ms; command age p50 {age['p50']:g}, "
        f"max {age['max']:g} steps",
        ["node", "pid", "steps", "misses", "jitter [ms]", "sent", "cpu"],
        rows,
    )
    ctl = out["controllers"]
    print(f"mean |dev from desired| (x, y) [m/s]: {ctl['runtime']['mean_abs_deviation']}")
    if "in_process" in ctl:
        print(f"  in-process: {ctl['in_process']['mean_abs_deviation']}")
        print(f"  deviation ratio: {ctl['deviation_ratio']}")
    for e in out["events"]:
        print(f"  event t={e['t']:.3f} s {e['kind']} {e['node']}")
    return 0


__all__ = ["check_e5_spec", "check_regrasp", "e5_result", "run_cli", "run_team_e5", "summarise_e5"]
