"""CPU per step of a runtime robot node, compiled controller step against the Python step, in
the same run: the plant and every robot node of a team on the local transport, stepped in turn
(no clocks, no zenoh: decoding, the step, packing and the in-process send; the E3 robots'
own arm included).

    python benchmarks/runtime_node_step.py [SECONDS]

prints, per team (E2, E3 without and with the null-space optimisation), the process CPU per
step of the plant and of a robot node (mean of its robots) with ``engine="python"`` and
``engine="auto"`` (compiled where it covers the controller: ``nodes.NAME.engine`` of ``da3c
team``), and the ratio. CPU time: meaningful on a loaded machine (report the load with it).
"""

from __future__ import annotations

import os
import sys
import time


def node_cpu(
    scenario: str, seconds: float, engine: str, optimise: bool = False
) -> tuple[float, float, str]:
    """(plant, robot) CPU per step [µs] of ``seconds`` of ``scenario``'s team (arms:
    ``optimise``, the null-space optimisation), and the engine a robot node ran."""
    from da3c_opt.runtime import codec
    from da3c_opt.runtime.node import Endpoint
    from da3c_opt.runtime.roles import ControllerRole, PlantRole
    from da3c_opt.runtime.transport import LocalHub, LocalTransport
    from da3c_opt.team.scenario import load_scenario

    sc = load_scenario(scenario)
    hub = LocalHub()
    plant = PlantRole(sc, seconds)
    ep_p = Endpoint(LocalTransport(hub), sc.name, "plant", codec.PLANT_ID)
    ep_p.listen("*", "force")
    ep_p.listen("*", "deficiency")
    robots = []
    for j, name in enumerate(sc.team.names):
        role = ControllerRole(sc, seconds, j, optimise=optimise, engine=engine)
        ep = Endpoint(LocalTransport(hub), sc.name, name, j)
        ep.listen("plant", "state")
        ep.listen("*", "deficiency")
        robots.append((role, ep))
    t_plant = t_robots = 0.0
    N = plant.setup.N
    for k in range(N):
        c0 = time.process_time()
        ep_p.inbox.poll()
        plant.step(ep_p, k)
        c1 = time.process_time()
        for role, ep in robots:
            ep.inbox.poll()
            role.step(ep, k)
        t_robots += time.process_time() - c1
        t_plant += c1 - c0
    return t_plant / N * 1e6, t_robots / N / len(robots) * 1e6, robots[0][0].engine


def main(argv: list[str]) -> int:
    seconds = float(argv[0]) if argv else 3.0
    print(f"load average {os.getloadavg()[0]:.1f}; {seconds:g} s per team and engine")
    for scenario, optimise in (("e2", False), ("e3", False), ("e3", True)):
        rows = {e: node_cpu(scenario, seconds, e, optimise) for e in ("python", "auto")}
        (pp, rp, _), (pa, ra, ea) = rows["python"], rows["auto"]
        label = scenario + (" --optimise" if optimise else "")
        print(
            f"{label}: robot node {rp:6.0f} us/step (python) {ra:6.0f} us/step ({ea}), "
            f"ratio {rp / ra:.1f}x; plant {pp:.0f} / {pa:.0f} us/step"
        )
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
