"""The JSON of ``da3c team``: per node timing, per topic latency, the run's tracking metrics next
to the in-process simulation of the same scenario, and the events."""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt.team.logs import TeamRun


def quantiles(samples: Any, scale: float = 1.0) -> dict[str, float]:
    """p50, p99, max of ``samples`` × ``scale`` and their count (zeros without samples)."""
    a = np.asarray(samples, dtype=float).ravel() * scale
    if not a.size:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0, "count": 0}
    p50, p99 = np.percentile(a, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(a.max()), "count": int(a.size)}


def quantiles_ms(samples: Any) -> dict[str, float]:
    """:func:`quantiles` [ms] of latencies [s]."""
    return quantiles(samples, 1e3)


def node_summary(recs: list[dict[str, Any]], killed: list[int]) -> dict[str, Any]:
    """One node's numbers over the incarnations that ended normally (a restarted robot:
    summed); ``pids`` lists every incarnation, the ``killed`` ones (no record) included."""
    steps = sum(r["steps"] for r in recs)
    wall = sum(r["wall_s"] for r in recs)
    # jitter: the incarnations' RMS period errors weighted by their steps
    jit = np.sqrt(sum(r["period_jitter_ms"] ** 2 * r["steps"] for r in recs) / max(steps, 1))
    return {
        "pid": recs[-1]["pid"],
        "pids": sorted(killed + [r["pid"] for r in recs]),
        "steps": steps,
        "deadline_misses": sum(r["deadline_misses"] for r in recs),
        "period_jitter_ms": float(jit),
        "messages_sent": sum(r["messages_sent"] for r in recs),
        "bytes_sent": sum(r["bytes_sent"] for r in recs),
        "cpu_share": float(sum(r["cpu_s"] for r in recs) / wall) if wall > 0 else 0.0,
        # process CPU time per step [µs] (the transport's threads included)
        "cpu_us_per_step": float(sum(r["cpu_s"] for r in recs) / steps * 1e6) if steps else 0.0,
        "rejected": {
            k: sum(r["rejected"].get(k, 0) for r in recs)
            for k in sorted({k for r in recs for k in r["rejected"]})
        },
        # the controller step that ran (robots of a numeric team: compiled, or python (why))
        "engine": recs[-1].get("engine"),
        # cyclic garbage the loops left (node.quiet_gc; None where the collector stayed on)
        "gc_collected": _total(r.get("gc_collected") for r in recs),
        # the loop thread's scheduling policy (``--rt-priority``: "fifo N")
        "scheduler": recs[-1].get("scheduler"),
    }


def _total(values: Any) -> int | None:
    """Σ of the values that are not None (None if all are)."""
    vals = [v for v in values if v is not None]
    return sum(vals) if vals else None


def phases(run: TeamRun, events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean |ẋ − ẋ_d| (x, y) [m/s] and max |ẋ − ẋ_d| between consecutive plant events
    (``peer_lost``, ``peer_rejoined``): [0, first), [first, second), ... [last, end]."""
    cuts = [0.0] + [e["t"] for e in events if e.get("by") == "plant"] + [float(run.t[-1]) + 1.0]
    out = []
    dev = np.abs(run.xdot[:, :2] - run.xdot_des[:, :2])
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        sel = (run.t >= a) & (run.t < b)
        if sel.any():
            out.append(
                {
                    "from": a,
                    "to": min(b, float(run.t[-1])),
                    "mean_abs_deviation": [float(v) for v in dev[sel].mean(axis=0)],
                    "max_abs_deviation": float(dev[sel].max()),
                }
            )
    return out


def reference_scenario(sc: Any, kills: dict[str, float]) -> Any:
    """``sc`` with a ``robot_off`` event at each kill time: the in-process run to compare a run
    with kills against (the in-process simulator has no restart: it compares until then)."""
    import dataclasses

    from da3c_opt.team.scenario import EventSpec

    extra = [EventSpec(t=t, kind="robot_off", robot=name) for name, t in kills.items()]
    events = tuple(sorted([*sc.events, *extra], key=lambda e: e.t))
    return dataclasses.replace(sc, events=events)


def summarise(
    transport: str,
    run: TeamRun,
    info: dict[str, Any],
    reference: TeamRun | None,
) -> dict[str, Any]:
    """The JSON object (module docstring). ``reference``: the in-process run of the same
    scenario and duration (``da3c sim``'s loop), or None."""
    from da3c_opt.team.metrics import run_summary

    records = info["records"]
    by_topic: dict[str, list[float]] = {}
    for recs in records.values():
        for r in recs:
            for topic, lat in r["latency"].items():
                by_topic.setdefault(topic, []).extend(lat)
    everything = [x for v in by_topic.values() for x in v]
    mine: dict[str, Any] = run_summary(run)
    controllers: dict[str, Any] = {"runtime": mine, "phases": phases(run, info["events"])}
    if reference is not None:
        ref: dict[str, Any] = run_summary(reference)
        controllers["in_process"] = ref
        controllers["phases_in_process"] = phases(reference, info["events"])
        # per axis: the runtime's mean |ẋ − ẋ_d| over the in-process run's (target: within 20 %)
        controllers["deviation_ratio"] = [
            float(a / b) if b > 0 else 0.0
            for a, b in zip(mine["mean_abs_deviation"], ref["mean_abs_deviation"], strict=True)
        ]
    return {
        "transport": transport,
        "nodes": {
            name: node_summary(
                recs,
                [e["pid"] for e in info["events"] if e["kind"] == "killed" and e["node"] == name],
            )
            for name, recs in records.items()
        },
        "latency_ms": quantiles_ms(everything),
        "latency_by_topic_ms": {t: quantiles_ms(v) for t, v in sorted(by_topic.items())},
        "controllers": controllers,
        "events": info["events"],
    }


__all__ = ["node_summary", "phases", "quantiles", "quantiles_ms", "reference_scenario", "summarise"]
