"""A node's per-step path (da3c_opt.runtime.roles) against the controller stepped the validated
way and against the in-process run: same outputs to 1e-12 on the messages that cross the local
transport."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from da3c_opt.control import DeficiencyMessage, Observation
from da3c_opt.runtime import codec
from da3c_opt.runtime.node import Endpoint
from da3c_opt.runtime.roles import ControllerRole, force_values
from da3c_opt.runtime.transport import LocalHub, LocalTransport
from da3c_opt.team.loop import TeamHooks, run
from da3c_opt.team.scenario import load_scenario
from da3c_opt.team.setup import build_setup

STEPS = 300


def _inputs(k: int) -> tuple[list[float], list[float]]:
    """The object velocity of step k [m/s, m/s, rad/s] and a peer's deficiency message
    (K_fᵀ ΔF (3), ΔF (2)) that keep the controller saturated part of the time."""
    t = 0.002 * k
    xo = [0.3 * np.sin(3.0 * t), -0.2 * np.cos(2.0 * t), 0.05 * np.sin(t)]
    dF = [0.3 * np.sin(5.0 * t), -0.2]
    return xo, [dF[0], dF[1], 0.05 * dF[0], *dF]


def _gains(role: ControllerRole) -> tuple[np.ndarray, np.ndarray]:
    """(K_f, W_φ) of the node's controller, of whichever step it runs."""
    if role.fast is None:
        return role.ctrl.K_f, role.ctrl.W_phi
    return role.fast.K_f, role.fast.theta[9:]


@pytest.mark.parametrize("engine", ["python", "auto"])
def test_node_step_equals_the_validated_controller_step(engine):
    sc = load_scenario("e2")
    dur = STEPS * sc.dt
    hub = LocalHub()
    role = ControllerRole(sc, dur, 0, engine=engine)
    assert (role.fast is None) == (engine == "python")
    ep = Endpoint(LocalTransport(hub), sc.name, "A", 0)
    ep.listen("plant", "state")
    ep.listen("*", "deficiency")
    plant = Endpoint(LocalTransport(hub), sc.name, "plant", codec.PLANT_ID)
    peer = Endpoint(LocalTransport(hub), sc.name, "B", 1)
    probe = Endpoint(LocalTransport(hub), sc.name, "probe", 9)
    probe.listen("A", "force")
    probe.listen("A", "deficiency")  # saturated: the force merged with the deficiency
    # the reference: a controller of the same setup, stepped with validated observations
    ref_setup = build_setup(sc, "aware", duration=dur)
    ctrl = ref_setup.controllers[0]
    saturated = 0
    for k in range(STEPS):
        t = k * sc.dt
        xo, dmsg = _inputs(k)
        plant.send("state", [t, 0.0, 0.0, 0.0, *xo])
        sent = k % 3 == 0
        if sent:
            peer.send("deficiency", [t, *dmsg])
        ep.inbox.poll()
        role.step(ep, k)
        msgs = (DeficiencyMessage("B", t, np.array(dmsg[3:]), np.array(dmsg[:3])),) if sent else ()
        obs = Observation(
            t=t,
            xdot_o=np.array(xo),
            F_ref=ref_setup.ref.F_ref[k],
            F_max=ref_setup.F_lim0[0],
            messages=msgs,
        )
        out = ctrl.step(obs, sc.dt)
        probe.inbox.poll()
        m = probe.inbox.get("force", 0)
        assert m is not None and m.values[0] == t
        v = np.array(m.values)
        want = np.concatenate(
            [out.F_nominal, out.F_bar, out.F_applied, out.deficiency, out.xdot_ref]
        )
        np.testing.assert_allclose(v[1:12], want, rtol=0, atol=1e-12)
        assert int(v[14]) == (3 if out.message is not None else 2)
        saturated += out.message is not None
    K_f, W_phi = _gains(role)
    np.testing.assert_allclose(K_f, ctrl.K_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(W_phi, ctrl.W_phi, rtol=0, atol=1e-12)
    assert 0 < saturated < STEPS  # both branches of the saturation ran


class _Outputs(TeamHooks):
    """Every robot's control output of every step of an in-process run."""

    def __init__(self) -> None:
        self.outs: dict[tuple[int, int], Any] = {}

    def after_robot(self, k, j, out, force_set):
        self.outs[(k, j)] = out


@pytest.mark.parametrize(
    "scenario, optimise, r, engine",
    [
        ("e2", False, 0, "auto"),
        ("e2", False, 0, "python"),
        ("e3", False, 0, "auto"),
        ("e3", True, 0, "auto"),
        ("e3", False, 2, "auto"),
        ("e3", False, 2, "python"),
    ],
)
def test_robot_node_replays_the_in_process_run(scenario, optimise, r, engine):
    """Robot r's node, given at each step the object state (and, with arms, every arm's joints)
    of the in-process run and the deficiency messages the others sent there, sends the forces,
    limits and torques of that run: the node runs the same controller and arm as ``da3c sim``
    (and reads its own arm's joints from the plant's snapshot)."""
    sc = load_scenario(scenario)
    steps = 100
    dur = (steps - 1) * sc.dt
    hooks = _Outputs()
    ref = run(build_setup(sc, "aware", duration=dur, optimise=optimise), [hooks])
    hub = LocalHub()
    name = "ABC"[r]
    role = ControllerRole(sc, dur, r, optimise=optimise, engine=engine)
    ep = Endpoint(LocalTransport(hub), sc.name, name, r)
    for node, topic in (("plant", "state"), ("*", "deficiency")):
        ep.listen(node, topic)
    plant = Endpoint(LocalTransport(hub), sc.name, "plant", codec.PLANT_ID)
    peers = [Endpoint(LocalTransport(hub), sc.name, n, j) for j, n in enumerate("ABC")]
    probe = Endpoint(LocalTransport(hub), sc.name, "probe", 9)
    probe.listen(name, "force")
    probe.listen(name, "deficiency")
    arms = sc.arms is not None
    for k in range(steps):
        t = k * sc.dt
        snap = [t, *ref.pose[k], *ref.xdot[k]]
        if arms:
            plant.send("arm_states", [*snap, *ref.q[k].ravel()])  # every arm's q
        else:
            plant.send("state", snap)
        for j in {0, 1, 2} - {r}:
            o = hooks.outs[(k, j)]
            if o.message is not None:  # the peers' merged step messages, as their nodes send
                v = force_values(t, o, ref.F_max[k, j].tolist(), 3.0)
                if arms:
                    v += [0.0] * (2 * codec.ARM_JOINTS)
                kind = "force_arm_deficiency" if arms else "force_deficiency"
                peers[j].send(kind, [*v, *o.deficiency_wrench])
        ep.inbox.poll()
        role.step(ep, k)
        probe.inbox.poll()
        m = probe.inbox.get("force_arm" if arms else "force", r)
        assert m is not None and m.values[0] == t
        v = np.array(m.values)
        np.testing.assert_allclose(v[5:7], ref.F_applied[k, r], rtol=0, atol=1e-12)
        np.testing.assert_allclose(v[9:12], ref.xdot_ref[k, r], rtol=0, atol=1e-12)
        np.testing.assert_allclose(v[12:14], ref.F_max[k, r], rtol=0, atol=1e-12)
        if arms:
            np.testing.assert_allclose(v[19:23], ref.tau[k, r], rtol=0, atol=1e-12)
    assert np.abs(ref.F_applied[:, r]).max() > 0.0


def test_own_arm_holds_its_command_between_snapshots():
    """A snapshot already used gives the same sample (no new measurement); after missed
    snapshots q̈ is q̇'s change over the time since the previous one."""
    from da3c_opt.runtime.own_arm import OwnArm

    sc = load_scenario("e3")
    setup = build_setup(sc, "aware", duration=0.1)
    dt = sc.dt
    arm = OwnArm(setup, 0)
    pose, xdot = setup.plant.pose.copy(), setup.xdot0.copy()
    q = setup.arms.q[0].copy()
    s0 = arm.at(None, 0.0, pose, xdot, dt)
    arm.advance(dt)
    q1 = q + s0.dq * dt
    s1 = arm.at(q1, dt, pose + dt * xdot, xdot, dt)
    arm.advance(dt)
    assert arm.at(q1, dt, pose + dt * xdot, xdot, dt) is s1
    arm.advance(dt)
    np.testing.assert_allclose(s1.ddq, (s1.dq - s0.dq) / dt, rtol=1e-12, atol=1e-12)
    q5 = q1 + 4 * dt * s1.dq
    s5 = arm.at(q5, 5 * dt, pose + 5 * dt * xdot, xdot, dt)
    np.testing.assert_allclose(s5.ddq, (s5.dq - s1.dq) / (4 * dt), rtol=1e-9, atol=1e-12)


def test_a_faulted_controller_records_it_and_stops():
    """An arm whose capability has no solution (InfeasibleError): the step records a fault
    event, sends nothing and returns False; the paced loop then ends without counting it."""
    from da3c_opt.errors import InfeasibleError
    from da3c_opt.runtime.node import paced_loop

    sc = load_scenario("e3")
    role = ControllerRole(sc, 0.1, 1)
    hub = LocalHub()
    ep = Endpoint(LocalTransport(hub), sc.name, "B", 1)
    assert role.step(ep, 0) is True and ep.stats.sent == 1

    def infeasible(*args, **kwargs):
        raise InfeasibleError("bias", "the bias already exceeds the torque limits")

    role.arm.at = infeasible  # type: ignore[method-assign]
    steps: list[int] = []

    def step(k: int) -> bool:
        steps.append(k)
        return role.step(ep, k)

    paced_loop(ep, time.monotonic(), sc.dt, 1, 20, step)
    assert steps == [1] and ep.stats.steps == 0 and ep.stats.sent == 1
    (ev,) = role.events
    assert ev["kind"] == "fault" and ev["node"] == "B" and "InfeasibleError" in ev["why"]
