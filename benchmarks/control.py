"""Controller benchmark: time of one full DA3C controller step per robot, and real-time factors.

    python benchmarks/control.py [--quick] [--json] [--repeat N]

One "step" is :meth:`AdaptiveController.step` (control law, µ-modification / projection,
deficiency message, explicit-Euler update of the modified reference and of every adaptive law)
on a fresh :class:`Observation` each call, as a simulator would call it. Cases:

* planar box (the paper's E2 setting), inside the limits and saturated; agnostic (clipped);
* planar box with 9 RBF centres + bias;
* planar polytope: the force polytope of the 4-DOF arm ``planar4_a`` (8 half-planes), saturated;
* spatial (d = 6, f = 3) box, and polytope of the iiwa14 force polytope (14 half-spaces).

Then the real-time factor of a minimal 3-robot E2 loop written here (controllers + bus + Euler
plant, no logging), and of the project's simulator ``da3c_opt.experiments.e2.run_e2`` when
importable.
Timings are wall-clock medians on a shared machine: noisy. Target: < 100 µs per step.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from typing import Any

import numpy as np

from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    CommunicationBus,
    ObjectParams,
    Observation,
    RBFConfig,
    grasp_wrench_map,
    object_accel,
    planar_object_accel,
)
from da3c_opt.geometry.polytopes import force_polytope
from da3c_opt.robots import load

TRUE = ObjectParams(20.0, 20.0, 0.2, 0.2)
NOMINAL = TRUE.scaled(0.8)


def record_and_time(
    make: Any, grasp: Any, obj: ObjectParams, F_ref: Any, n: int, repeat: int, **obs_kw: Any
) -> dict[str, float]:
    """Record n observations of a closed loop (one robot pushing ``obj``, Euler plant) so that
    the state stays physical, then time a fresh controller replaying them: median over
    ``repeat`` blocks of the per-step time [µs]."""
    planar = len(grasp) == 2
    G = make().G  # (d, f) the controller's own grasp map
    ctrl = make()
    x = np.zeros(3 if planar else 6)
    obs = []
    for i in range(n):
        t = i * 0.002
        o = Observation(t, x.copy(), F_ref(t), **obs_kw)
        out = ctrl.step(o, 0.002)
        obs.append(o)
        acc = object_accel(obj, x, G @ out.F_applied, planar)
        x = x + 0.002 * acc
    blocks = []
    for _ in range(repeat):
        ctrl = make()
        t0 = time.perf_counter()
        for o in obs:
            ctrl.step(o, 0.002)
        blocks.append((time.perf_counter() - t0) / n * 1e6)
    return {"median_us": statistics.median(blocks), "min_us": min(blocks)}


def e2_ref(t: float) -> np.ndarray:
    return np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])


def planar_cases(n: int, repeat: int) -> dict[str, dict[str, float]]:
    out = {}
    g = [0.5, 0.0]

    def ctrl(**kw: Any) -> Any:
        return lambda: AdaptiveController("A", g, NOMINAL, AdaptiveConfig(**kw), 1)

    box = {"F_max": np.full(2, 1.0)}
    out["planar box, inside limits"] = record_and_time(
        ctrl(), g, TRUE, e2_ref, n, repeat, F_max=np.full(2, 100.0)
    )
    out["planar box, saturated"] = record_and_time(ctrl(), g, TRUE, e2_ref, n, repeat, **box)
    out["planar box, agnostic (clipped)"] = record_and_time(
        ctrl(aware=False), g, TRUE, e2_ref, n, repeat, **box
    )
    rbf = RBFConfig.grid([-0.1, -0.1], [0.1, 0.1], [3, 3], input_indices=(0, 1))
    out["planar box + 9 RBF, saturated"] = record_and_time(
        ctrl(rbf=rbf), g, TRUE, e2_ref, n, repeat, **box
    )
    arm = load("planar4_a")
    poly = force_polytope(arm.task_jacobian(arm.q_home), arm.tau_max)
    out["planar polytope (8 half-planes), saturated"] = record_and_time(
        ctrl(saturation="polytope"), g, TRUE, e2_ref, n, repeat, polytope=(poly.A, poly.b)
    )
    return out


def spatial_cases(n: int, repeat: int) -> dict[str, dict[str, float]]:
    out = {}
    # gravity off (the object floats / a table carries it); N_cg is still evaluated each step
    obj = ObjectParams(3.0, np.diag([0.2, 0.3, 0.4]), 0.5, 0.05, gravity=(0.0, 0.0, 0.0))
    centre = [0.0, 0.0, 0.0]  # a lone force-only robot can only be stable pushing at the CoM
    off = [0.2, 0.0, 0.0]
    iiwa = load("iiwa14")
    q = iiwa.q_home
    poly = force_polytope(iiwa.task_jacobian(q), iiwa.tau_max, iiwa.gravity_torque(q))

    def F_ref(t: float) -> np.ndarray:
        return np.array([30 * np.sin(t), 20 * np.cos(t), 0.0, 1.0 * np.sin(t), 0.0, 0.0])

    def ctrl(g: Any, **kw: Any) -> Any:
        return lambda: AdaptiveController("A", g, obj, AdaptiveConfig(**kw), 1)

    out["spatial box (d=6, f=3), saturated"] = record_and_time(
        ctrl(centre), centre, obj, F_ref, n, repeat, F_max=np.full(3, 5.0)
    )
    out["spatial box (d=6, f=6 wrench), saturated"] = record_and_time(
        ctrl(off, force_dim=6), off, obj, F_ref, n, repeat, F_max=np.full(6, 5.0)
    )
    out["spatial polytope iiwa14 (14 half-spaces), saturated"] = record_and_time(
        ctrl(centre, saturation="polytope"),
        centre,
        obj,
        F_ref,
        n,
        repeat,
        polytope=(poly.A, 0.05 * poly.b),
    )
    return out


def minimal_e2_loop(duration: float, saturation: str = "box") -> dict[str, float]:
    """Real-time factor of a bare 3-robot E2 loop (500 Hz): controllers, bus, Euler plant."""
    dt = 0.002
    grasps = {"A": [0.5, 0.0], "B": [-0.25, 0.4], "C": [-0.25, -0.4]}
    ctrls = [
        AdaptiveController(k, r, NOMINAL, AdaptiveConfig(saturation=saturation), 3)
        for k, r in grasps.items()
    ]
    G = {k: grasp_wrench_map(r, True) for k, r in grasps.items()}
    box = (np.vstack([np.eye(2), -np.eye(2)]), np.ones(4))
    bus = CommunicationBus(receivers=grasps)
    x = np.zeros(3)
    F_max = np.ones(2)
    steps = int(round(duration / dt))
    t0 = time.perf_counter()
    for i in range(steps):
        t = i * dt
        F_ref = np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])
        wrench = np.zeros(3)
        for c in ctrls:
            out = c.step(Observation(t, x, F_ref, bus.deliver(t, c.name), F_max, box), dt)
            if out.message is not None:
                bus.publish(out.message)
            wrench += G[c.name] @ out.F_applied
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    wall = time.perf_counter() - t0
    return {"simulated_s": duration, "wall_s": wall, "real_time_factor": duration / wall}


def compare_saturation(duration: float) -> dict[str, Any]:
    """E2's team and reference input (F_t* = 4 [sin 0.4t, sin 0.3t] N) with each robot's limits
    taken from the planar arms ``planar4_a|b|c`` frozen at ``q_home``: the box variant uses
    the largest square inside the force polygon (``max_box``), the polytope variant the polygon
    itself; δ = 10 % of the box half-width in both. Zero-delay two-phase bus (``step_team``)."""
    from da3c_opt.capability import max_box
    from da3c_opt.control import step_team
    from da3c_opt.control.reference import ReferenceModel

    dt = 0.002
    grasps = {"A": [0.5, 0.0], "B": [-0.25, 0.4], "C": [-0.25, -0.4]}
    arms = {"A": "planar4_a", "B": "planar4_b", "C": "planar4_c"}
    limits = {}
    for k, name in arms.items():
        robot = load(name)
        J = robot.task_jacobian(robot.q_home)
        poly = force_polytope(J, robot.tau_max)
        limits[k] = (max_box(J, robot.tau_max).half_widths, (poly.A, poly.b))
    ref = ReferenceModel.from_params(NOMINAL, True)
    out: dict[str, Any] = {}
    for sat in ("box", "polytope"):
        ctrls = [
            AdaptiveController(k, r, NOMINAL, AdaptiveConfig(saturation=sat), 3)
            for k, r in grasps.items()
        ]
        G = {k: grasp_wrench_map(r, True) for k, r in grasps.items()}
        bus = CommunicationBus(receivers=grasps)
        x, x_des = np.zeros(3), np.zeros(3)
        err, dev, viol = [], [], 0.0
        for i in range(int(round(duration / dt))):
            t = i * dt
            F_ref = np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])
            obs = [
                Observation(t, x, F_ref, F_max=limits[c.name][0], polytope=limits[c.name][1])
                for c in ctrls
            ]
            outs = step_team(ctrls, obs, bus, dt)
            wrench = np.zeros(3)
            for c, o in zip(ctrls, outs, strict=True):
                A, b = limits[c.name][1]
                viol = max(viol, float(np.max(A @ o.F_applied - b)))
                wrench += G[c.name] @ o.F_applied
            err.append(np.abs(outs[0].error[:2]))
            dev.append(np.abs(x - x_des)[:2])
            x = x + dt * planar_object_accel(TRUE, x, wrench)
            x_des = x_des + dt * ref.accel(x_des, F_ref)
        out[sat] = {
            "mean_abs_error": np.mean(err, axis=0).round(5).tolist(),
            "mean_abs_deviation": np.mean(dev, axis=0).round(5).tolist(),
            "max_polytope_violation": viol,
            "messages": bus.messages,
        }
    return out


def e2_variants(duration: float) -> dict[str, Any]:
    """E2 (F_t* = 4 [sin 0.4t, sin 0.3t] N, F_max = [1, 1] N, δ = 10 %, 80 % nominal) in a bare
    loop for several controller/bus variants: mean |e| against robot A's modified reference and
    mean deviation from the desired (unmodified) reference, per axis [m/s]."""
    from da3c_opt.control import step_team
    from da3c_opt.control.reference import ReferenceModel

    grasps = {"A": [0.5, 0.0], "B": [-0.25, 0.4], "C": [-0.25, -0.4]}
    G = {k: grasp_wrench_map(r, True) for k, r in grasps.items()}
    ref = ReferenceModel.from_params(NOMINAL, True)
    dt = 0.002

    def run(two_phase: bool = True, drop: float = 0.0, delay: float = 0.0, **kw: Any) -> Any:
        ctrls = [
            AdaptiveController(k, r, NOMINAL, AdaptiveConfig(**kw), 3) for k, r in grasps.items()
        ]
        bus = CommunicationBus(drop_probability=drop, delay=delay, seed=1, receivers=grasps)
        x, xd, err, dev, worst = np.zeros(3), np.zeros(3), [], [], 0.0
        F_max = np.ones(2)
        try:
            for i in range(int(round(duration / dt))):
                t = i * dt
                F_ref = np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])
                if two_phase:
                    obs = [Observation(t, x, F_ref, F_max=F_max) for _ in ctrls]
                    outs = list(step_team(ctrls, obs, bus, dt))
                else:
                    outs = []
                    for c in ctrls:
                        o = c.step(Observation(t, x, F_ref, bus.deliver(t, c.name), F_max), dt)
                        if o.message is not None:
                            bus.publish(o.message)
                        outs.append(o)
                wrench = sum(G[c.name] @ o.F_applied for c, o in zip(ctrls, outs, strict=True))
                worst = max(worst, max(float(np.max(np.abs(o.F_applied))) for o in outs))
                err.append(np.abs(outs[0].error[:2]))
                dev.append(np.abs(x - xd)[:2])
                x = x + dt * planar_object_accel(TRUE, x, wrench)
                xd = xd + dt * ref.accel(xd, F_ref)
        except Exception as exc:  # a diverging variant is a result, not a crash
            return {"diverged_at_s": round(i * dt, 3), "error": type(exc).__name__}
        return {
            "mean_abs_error": np.mean(err, axis=0).round(4).tolist(),
            "mean_abs_deviation": np.mean(dev, axis=0).round(4).tolist(),
            "max_force_ratio": worst,
            "messages": bus.messages,
            "bytes": bus.bytes,
        }

    return {
        "aware, step_team": run(),
        "aware, sequential step()": run(two_phase=False),
        "aware, forward-Euler gains": run(integration="explicit"),
        "aware, drops p=0.5": run(drop=0.5),
        "aware, delay 50 ms": run(delay=0.05),
        "aware, delay 50 ms, leakage 0.1": run(delay=0.05, leakage=0.1),
        "agnostic": run(aware=False),
    }


def project_sim_e2(duration: float) -> dict[str, Any] | None:
    try:
        from da3c_opt.experiments.e2 import run_e2
    except ImportError:
        return None
    try:
        t0 = time.perf_counter()
        run_e2(duration=duration, engine="python")  # both variants (aware and agnostic)
        wall = time.perf_counter() - t0
    except Exception as exc:  # the simulator belongs to another module; report, don't fail
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"simulated_s": 2 * duration, "wall_s": wall, "real_time_factor": 2 * duration / wall}


def bench_sim_realtime(duration: float) -> dict[str, Any]:
    """Real-time factor of the team simulator (``da3c_opt.team.loop.simulate``) on E2, per
    variant (one 500 Hz run of 3 robots each), with the share of wall time spent inside the
    controllers' ``compute`` + ``advance`` (the rest: plant RK4, bus, logging, loop). Target
    >= 100x."""
    from da3c_opt.control.adaptive import AdaptiveController
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario("e2")
    out: dict[str, Any] = {"target": 100.0}
    originals = {name: getattr(AdaptiveController, name) for name in ("compute", "advance")}
    spent = [0.0]

    def timed(fn: Any) -> Any:
        def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            r = fn(self, *args, **kwargs)
            spent[0] += time.perf_counter() - t0
            return r

        return wrapper

    for variant in ("aware", "agnostic"):
        spent[0] = 0.0
        for name, fn in originals.items():  # step() and step_team() both go through these
            setattr(AdaptiveController, name, timed(fn))
        try:
            t0 = time.perf_counter()
            simulate(sc, variant, aware=(variant == "aware"), duration=duration, engine="python")
            wall = time.perf_counter() - t0
        finally:
            for name, fn in originals.items():
                setattr(AdaptiveController, name, fn)
        out[variant] = {
            "simulated_s": duration,
            "wall_s": wall,
            "real_time_factor": duration / wall,
            "controller_share": spent[0] / wall,
        }
        # the generated-code engine (da3c_opt.team.generated) on the same run, in the same
        # process; its one-off build + C compile (cached on disk) is timed apart
        t0 = time.perf_counter()
        simulate(sc, variant, aware=(variant == "aware"), duration=0.1, engine="generated")
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        simulate(sc, variant, aware=(variant == "aware"), duration=duration, engine="generated")
        wall = time.perf_counter() - t0
        out[f"{variant}, generated"] = {
            "simulated_s": duration,
            "wall_s": wall,
            "real_time_factor": duration / wall,
            "build_s": build,
        }
    out["load_average"] = os.getloadavg()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (CI smoke run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument(
        "--compare", action="store_true", help="also compare box vs polytope saturation"
    )
    ap.add_argument("--e2", action="store_true", help="also run the E2 variants table")
    args = ap.parse_args(argv)
    n = 500 if args.quick else 4000
    duration = 5.0 if args.quick else 30.0
    steps = {**planar_cases(n, args.repeat), **spatial_cases(n, args.repeat)}
    result = {
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "step_us": steps,
        "minimal_e2_loop_box": minimal_e2_loop(duration, "box"),
        "minimal_e2_loop_polytope": minimal_e2_loop(duration, "polytope"),
        "project_sim_e2": project_sim_e2(duration),
        "sim_realtime": bench_sim_realtime(duration),
        "target_step_us": 100.0,
    }
    if args.compare:
        result["box_vs_polytope"] = compare_saturation(20.0 if args.quick else 60.0)
    if args.e2:
        result["e2_variants"] = e2_variants(20.0 if args.quick else 60.0)
    if args.json:
        json.dump(result, sys.stdout)
        print()
        return 0
    print(f"controller step per robot ({result['machine']}; shared machine, noisy)")
    for name, r in steps.items():
        flag = "ok" if r["median_us"] < 100.0 else "MISSED"
        print(f"  {name:<52s} {r['median_us']:7.1f} µs (min {r['min_us']:6.1f})  {flag}")
    for key in ("minimal_e2_loop_box", "minimal_e2_loop_polytope", "project_sim_e2"):
        r = result[key]
        if r is None:
            print(f"  {key}: not available")
        elif "error" in r:
            print(f"  {key}: {r['error']}")
        else:
            print(
                f"  {key:<27s} real-time factor {r['real_time_factor']:7.1f}x "
                f"({r['simulated_s']:.0f} s simulated in {r['wall_s']:.2f} s)"
            )
    for variant, r in result["sim_realtime"].items():
        if isinstance(r, dict) and "controller_share" in r:
            print(
                f"  team.loop E2 {variant:<15s} real-time factor {r['real_time_factor']:7.1f}x "
                f"(target 100x; {100 * r['controller_share']:.0f} % of wall time in controllers)"
            )
        elif isinstance(r, dict):
            print(
                f"  team.loop E2 {variant:<20s} real-time factor {r['real_time_factor']:7.1f}x "
                f"(target 100x; build + compile {r['build_s']:.2f} s, once)"
            )
    print(
        "  load average (1, 5, 15 min): {:.2f} {:.2f} {:.2f}".format(
            *result["sim_realtime"]["load_average"]
        )
    )
    if "box_vs_polytope" in result:
        print("box vs polytope saturation (E2 input, arm limits frozen at q_home):")
        for sat, r in result["box_vs_polytope"].items():
            print(
                f"  {sat:<9s} error vs modified ref {r['mean_abs_error']} m/s, deviation from "
                f"desired {r['mean_abs_deviation']} m/s, max A F - b "
                f"{r['max_polytope_violation']:.2e} N, messages {r['messages']}"
            )
    if "e2_variants" in result:
        print("E2 variants (bare loop; error vs modified ref, deviation from desired) [m/s]:")
        for name, r in result["e2_variants"].items():
            print(f"  {name:<34s} {r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
