"""How much command lag the E5 loop tolerates: the in-process E5 (``run_e5``'s loop, same
stacks, same world) with every robot's joint command applied ``lag`` steps after the state it
was computed from (none before), deterministic, no transport.

    python benchmarks/e5_command_lag.py LAG SECONDS [GAMMA_X]

prints the mean |ẋ − ẋ_des| (x, y) [m/s], or the time and error of the first failure. The
study of docs/decentralized.md (decentralized runtime, E5) is this script for LAG in 0, 1, 2, 4
and γ_x in 6000 (E5), 1500, 600, 20 s each.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np


def run(lag: int, seconds: float, gamma_x: float = 6000.0) -> str:
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus
    from da3c_opt.errors import Da3cError
    from da3c_opt.experiments.e5 import E5Config, nominal_reference, reference_inputs

    cfg = replace(E5Config(), duration=seconds, gamma_x=gamma_x)
    dt = cfg.world.dt
    T = int(round(seconds / dt))
    labels = [s.label for s in cfg.robots]
    bus = CommunicationBus(0.0, 0.0, 0, receivers=labels, dt=dt)
    V, F_refs = reference_inputs(
        nominal_reference(cfg), np.arange(T) * dt, cfg.circle_radius, cfg.circle_period
    )
    vel = np.zeros((T, 3))
    with PyBulletWorld(cfg.world) as world:
        members = [RobotStack(s, cfg, world, bus, len(labels)) for s in cfg.robots]
        queues: list[deque[Any]] = []
        real = []
        for m in members:
            m.attach_log(T)
            q: deque[Any] = deque()
            queues.append(q)
            real.append((m.pb._apply_torques, m.pb._position_control))
            m.pb._apply_torques = lambda tau, q=q: q.append((tau.copy(), None))
            m.pb._position_control = lambda a, b, *_, q=q: q.append((a.copy(), b.copy()))
        try:
            for i in range(T):
                t = i * dt
                obj = world.object_floats()
                xo = np.array((obj.velocity[0], obj.velocity[1], obj.omega[2]))
                vel[i] = xo
                for m in members:
                    m.step(i, t, obj, xo, F_refs[i])
                for m in members:
                    m.finish(t)
                for q, (torque, position) in zip(queues, real, strict=True):
                    if len(q) > lag:
                        a, b = q.popleft()
                        torque(a) if b is None else position(a, b)
                for m in members:
                    m.couple(i, obj)
                world._apply_viscous(obj.position, obj.velocity, obj.omega)
                world.step()
        except Da3cError as exc:
            return f"lag {lag} gamma_x {gamma_x:g}: fails at t = {i * dt:.3f} s ({exc})"
    dev = np.abs(vel[:, :2] - V[:, :2]).mean(axis=0)
    return f"lag {lag} gamma_x {gamma_x:g}: mean |dev| (x, y) = {dev[0]:.4f}, {dev[1]:.4f} m/s"


if __name__ == "__main__":
    a = sys.argv[1:]
    print(run(int(a[0]), float(a[1]), float(a[2]) if len(a) > 2 else 6000.0))
