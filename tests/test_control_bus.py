"""Communication bus: loss, delay, counters, encoding; no messages while nobody saturates."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    CommunicationBus,
    DeficiencyMessage,
    ObjectParams,
    Observation,
    grasp_wrench_map,
    planar_object_accel,
)
from da3c_opt.errors import InvalidInputError


def msg(sender: str, t: float, k: float = 1.0) -> DeficiencyMessage:
    return DeficiencyMessage(
        sender=sender, t=t, deficiency=np.array([k, -k]), wrench=np.array([k, 2 * k, 3 * k])
    )


def test_encode_decode_roundtrip_and_bytes():
    m = msg("robot_B", 1.25, 0.5)
    data = m.encode()
    back = DeficiencyMessage.decode(data)
    assert back.sender == m.sender and back.t == m.t
    np.testing.assert_array_equal(back.deficiency, m.deficiency)
    np.testing.assert_array_equal(back.wrench, m.wrench)
    # 1 + 7 name bytes + 8 (t) + 2 (d, f) + 5 float64
    assert len(data) == 1 + 7 + 8 + 2 + 5 * 8
    bus = CommunicationBus(receivers=["A", "robot_B"])
    bus.publish(m)
    bus.publish(msg("A", 1.25))
    assert bus.messages == 2
    assert bus.bytes == len(data) + len(msg("A", 1.25).encode())


def test_broadcast_not_to_sender_and_once_each():
    bus = CommunicationBus(receivers="ABC")
    bus.publish(msg("A", 0.0))
    assert bus.deliver(0.0, "A") == ()
    got_b = bus.deliver(0.0, "B")
    assert len(got_b) == 1 and got_b[0].sender == "A"
    assert bus.deliver(1.0, "B") == ()  # delivered once
    assert len(bus.deliver(0.0, "C")) == 1
    assert bus.delivered == 2


def test_delay_is_honoured_exactly():
    d = 0.05
    bus = CommunicationBus(delay=d, receivers="AB")
    bus.publish(msg("A", 0.1))
    assert bus.deliver(0.1, "B") == ()
    assert bus.deliver(0.1 + d - 1e-6, "B") == ()
    got = bus.deliver(0.1 + d, "B")
    assert len(got) == 1 and got[0].t == 0.1
    # on a 500 Hz clock, a message published at step i arrives at step i + 25, never earlier
    dt = 0.002
    bus = CommunicationBus(delay=d, receivers="AB")
    arrival = {}
    for i in range(200):
        t = i * dt
        if i < 100:
            bus.publish(msg("A", t, float(i)))
        for m in bus.deliver(t, "B"):
            arrival[int(m.deficiency[0])] = i
    assert arrival == {i: i + 25 for i in range(100)}


def test_drop_probability_statistics_and_seed():
    p, n = 0.3, 5000
    bus = CommunicationBus(drop_probability=p, seed=7, receivers="AB", dt=0.002)
    for i in range(n):
        bus.publish(msg("A", i * 0.002))
    got = len(bus.deliver(1e9, "B"))
    sd = np.sqrt(n * p * (1 - p))
    assert abs((n - got) - n * p) < 4 * sd
    assert bus.dropped == n - got and bus.messages == n
    # the same seed drops the same messages
    a = CommunicationBus(drop_probability=0.5, seed=3, receivers="AB", dt=1.0)
    b = CommunicationBus(drop_probability=0.5, seed=3, receivers="AB", dt=1.0)
    for i in range(300):
        a.publish(msg("A", float(i), float(i)))
        b.publish(msg("A", float(i), float(i)))
    ta = [m.t for m in a.deliver(1e9, "B")]
    tb = [m.t for m in b.deliver(1e9, "B")]
    assert ta == tb and 0 < len(ta) < 300


def test_loss_draws_are_per_step_link_whoever_publishes():
    """The fate of a message depends only on its step and link: U_i[s, r] < p, with U_i the
    i-th (n, n) block of the seeded stream (drawn every step, published or not)."""
    p, dt, n_steps = 0.5, 0.002, 400
    U = np.random.default_rng(11).random((n_steps, 3, 3))
    every = CommunicationBus(drop_probability=p, seed=11, receivers="ABC", dt=dt)
    some = CommunicationBus(drop_probability=p, seed=11, receivers="ABC", dt=dt)
    fate_every, fate_some = {}, {}
    for i in range(n_steps):
        t = i * dt
        for s in "ABC":
            every.publish(msg(s, t, float(i)))
            if (i * 7 + ord(s)) % 5 == 0:  # another bus: only a few messages
                some.publish(msg(s, t, float(i)))
        for bus, fate in ((every, fate_every), (some, fate_some)):
            for r in "ABC":
                for m in bus.deliver(t, r):
                    fate[(int(m.deficiency[0]), m.sender, r)] = True
    idx = {"A": 0, "B": 1, "C": 2}
    for i, s, r in fate_some:
        assert fate_every.get((i, s, r))
    for i in range(n_steps):
        for s in "ABC":
            for r in "ABC":
                if r != s:
                    assert fate_every.get((i, s, r), False) == (U[i, idx[s], idx[r]] >= p)
    # an engine reading the draws itself gets the same stream
    fresh = CommunicationBus(drop_probability=p, seed=11, receivers="ABC", dt=dt)
    np.testing.assert_array_equal(fresh.link_draws(n_steps), U)
    # no step index without dt; publication times out of step order
    with pytest.raises(InvalidInputError) as info:
        CommunicationBus(drop_probability=p, receivers="AB").publish(msg("A", 0.0))
    assert info.value.argument == "dt"
    with pytest.raises(InvalidInputError) as info:
        every.publish(msg("A", 0.0))
    assert info.value.argument == "msg.t"


def test_bad_bus_arguments():
    with pytest.raises(InvalidInputError) as info:
        CommunicationBus(drop_probability=1.0)
    assert info.value.argument == "drop_probability"
    with pytest.raises(InvalidInputError) as info:
        CommunicationBus(delay=-0.1)
    assert info.value.argument == "delay"
    with pytest.raises(InvalidInputError):
        CommunicationBus().publish("hello")  # type: ignore[arg-type]


def run_team(f_max: float, steps: int = 1500, dt: float = 0.002):
    """Short planar team run (E2-like); returns the bus and whether anyone saturated."""
    true = ObjectParams(20.0, 20.0, 0.2, 0.2)
    nominal = true.scaled(0.8)
    grasps = {"A": [0.5, 0.0], "B": [-0.25, 0.4], "C": [-0.25, -0.4]}
    ctrls = [AdaptiveController(k, r, nominal, AdaptiveConfig(), 3) for k, r in grasps.items()]
    bus = CommunicationBus(receivers=grasps)
    x = np.zeros(3)
    saturated_steps = 0
    for i in range(steps):
        t = i * dt
        F_ref = np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])
        wrench = np.zeros(3)
        for c in ctrls:
            obs = Observation(t, x, F_ref, bus.deliver(t, c.name), F_max=np.full(2, f_max))
            out = c.step(obs, dt)
            if out.message is not None:
                assert out.saturated and out.message.sender == c.name
                np.testing.assert_array_equal(out.message.deficiency, out.deficiency)
                bus.publish(out.message)
            else:
                assert not out.saturated
            saturated_steps += out.saturated
            wrench += grasp_wrench_map(grasps[c.name], True) @ out.F_applied
        x = x + dt * planar_object_accel(true, x, wrench)
    return bus, saturated_steps


def test_no_messages_while_no_robot_saturates():
    bus, sat = run_team(f_max=100.0)
    assert sat == 0 and bus.messages == 0 and bus.bytes == 0
    bus, sat = run_team(f_max=1.0)
    assert sat > 0 and bus.messages == sat
