"""E5 (the PyBullet team, ``da3c demo``) real-time factor against its engine limits, one run.

    python benchmarks/pybullet_e5.py [--quick] [--json] [--duration S] [--rounds N]

Five loops on the built-in scenario, interleaved round by round (the same load for each):

* ``fast``: ``run_e5(config)``, the loop ``da3c demo`` runs (kernels, plain-float state reads,
  the controllers and the motion laws each in one generated-C call per step, ``engine="auto"``);
* ``python-engine``: the same fast path robot by robot in Python (``engine="python"``: the
  controllers and the motion laws in Python);
* ``validated``: ``run_e5(config, validated=True)``, the same configuration through the
  validated public functions (the reference the fast path is tested against, within 1e-9);
* ``engine``: the same world (object, table, the three robots at their start configurations)
  stepped with the object read and the viscous friction only: no controller, no coupling (the
  robots, unactuated, move under gravity): the floor of any E5 loop in PyBullet;
* ``engine+coupling``: the same, plus every robot's spring-damper coupling read and applied
  each step (``SpringDamperCoupling.apply_at``, as the loop does);
* ``engine+coupling+io``: the same, plus every robot's own PyBullet calls of a step in the
  loop ``da3c demo`` runs (one ``getJointStates``, one ``setJointMotorControlArray``) without
  the control between them (the arms held by their gravity torque at the start pose, the
  admittance robot at its start pose): what is left when the controllers, the capability, the
  motion laws and the logs cost nothing (the floor of any loop that reads and commands every
  robot from Python).

Real-time factor = simulated time / time of the loop (wall clock and the process's CPU time);
the median over the rounds is reported. Timings on a shared machine are noisy: the load
average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from dataclasses import replace
from typing import Any

from da3c_opt.bullet.world import point_kinematics
from da3c_opt.experiments.e5 import E5Config, run_e5


def engine_loop(cfg: E5Config, coupling: bool, io: bool = False) -> tuple[float, float]:
    """(wall, CPU) real-time factors of the E5 world stepped without a controller (module
    docstring), with or without the couplings; ``io`` adds every robot's per-step state read,
    pinocchio calls and actuation (module docstring)."""
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus

    steps = int(round(cfg.duration / cfg.world.dt))
    bus = CommunicationBus(receivers=[s.label for s in cfg.robots])
    with PyBulletWorld(cfg.world) as world:
        members = [RobotStack(s, cfg, world, bus, len(cfg.robots)) for s in cfg.robots]
        couplings = [(m.coupling, m._g) for m in members] if coupling else []
        for m in members:  # the arms' holding torque (io), computed once
            m._hold = m.model.gravity_torque(m.q0)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            obj = world.object_floats()
            if io:
                for m in members:
                    _robot_io(m)
            for cp, g in couplings:
                p_g, v_g, _ = point_kinematics(
                    obj.position, obj.rotation, obj.velocity, obj.omega, g
                )
                cp.apply_at(p_g, v_g)
            world._apply_viscous(obj.position, obj.velocity, obj.omega)
            world.step()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return cfg.duration / max(wall, 1e-9), cfg.duration / max(cpu, 1e-9)


def _robot_io(m: Any) -> None:
    """One robot's own PyBullet calls of an E5 step with the compiled engine, without the
    control arithmetic: the joint read and the command (an arm: its gravity torque at the start
    pose, ``m._hold``; the admittance robot: its start pose)."""
    m.pb.joint_tuples()
    if m.ct is not None:
        m.pb._apply_torques(m._hold)
    else:
        m.pb._position_control(m.q0, m.dq_d)


def e5_loop(cfg: E5Config, validated: bool, motion: str = "auto") -> tuple[float, float]:
    """(wall, CPU) real-time factors of ``run_e5`` (the loop only, as ``da3c demo`` reports)."""
    res = run_e5(cfg, validated=validated, engine=motion)
    return res.real_time_factor, cfg.duration / max(res.cpu_time, 1e-9)


LOOPS = ("fast", "python-engine", "validated", "engine", "engine+coupling", "engine+coupling+io")


def run(duration: float = 10.0, rounds: int = 3) -> dict[str, Any]:
    """Median (wall, CPU) real-time factors of the loops over ``rounds`` interleaved
    rounds of ``duration`` [s] simulated each, with the load average before and after."""
    cfg = replace(E5Config(), duration=duration)
    calls = {
        "fast": lambda: e5_loop(cfg, False),
        "python-engine": lambda: e5_loop(cfg, False, "python"),
        "validated": lambda: e5_loop(cfg, True),
        "engine": lambda: engine_loop(cfg, False),
        "engine+coupling": lambda: engine_loop(cfg, True),
        "engine+coupling+io": lambda: engine_loop(cfg, True, io=True),
    }
    samples: dict[str, list[tuple[float, float]]] = {k: [] for k in LOOPS}
    load0 = list(os.getloadavg())
    for _ in range(rounds):
        for k in LOOPS:
            samples[k].append(calls[k]())
    out: dict[str, Any] = {
        "duration_s": duration,
        "rounds": rounds,
        "load_average_start": load0,
        "load_average_end": list(os.getloadavg()),
    }
    for k, v in samples.items():
        out[k] = {
            "wall_rtf": statistics.median(a for a, _ in v),
            "cpu_rtf": statistics.median(b for _, b in v),
            "wall_rtf_all": [a for a, _ in v],
            "cpu_rtf_all": [b for _, b in v],
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s simulated, one round")
    ap.add_argument("--json", action="store_true", help="print the raw result as JSON")
    ap.add_argument("--duration", type=float, default=None, help="simulated time per loop [s]")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds (median)")
    a = ap.parse_args(argv)
    duration = a.duration or (2.0 if a.quick else 10.0)
    rounds = a.rounds or (1 if a.quick else 3)
    res = run(duration, rounds)
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(
        f"E5, {duration:g} s simulated, median of {rounds} rounds; load {res['load_average_start']}"
    )
    for k in LOOPS:
        r = res[k]
        print(f"{k:18s} wall {r['wall_rtf']:6.2f}x   CPU {r['cpu_rtf']:6.2f}x real time")
    fast = res["fast"]["cpu_rtf"]
    ceilings = ", ".join(
        f"{k} {res[k]['cpu_rtf']:.1f}x ({fast / res[k]['cpu_rtf']:.0%})"
        for k in ("engine", "engine+coupling", "engine+coupling+io")
    )
    print(f"the loop (CPU) {fast:.2f}x real time against the ceilings {ceilings}")
    print(f"load at end {res['load_average_end']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
