"""The runtime's message layout, transports and inbox (da3c_opt.runtime)."""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime import codec
from da3c_opt.runtime.node import Endpoint, NodeStats
from da3c_opt.runtime.transport import FaultyTransport, LocalHub, LocalTransport, key, matches


@pytest.mark.parametrize("kind", list(codec.PAYLOAD))
def test_round_trip_and_layout(kind):
    rng = np.random.default_rng(1)
    vals = rng.normal(size=codec.PAYLOAD[kind]) * 1e3
    data = codec.encode(kind, 7, 2**32 + 5, 123456789012345, vals)
    # the layout read independently of decode: 20-byte header, then float64s
    assert len(data) == 20 + 8 * codec.PAYLOAD[kind]
    magic, ver, k, sender, seq, t_ns = struct.unpack("<4sBBHIq", data[:20])
    assert (magic, ver, k, sender, seq, t_ns) == (
        b"DA3C",
        1,
        codec.KINDS[kind],
        7,
        5,
        123456789012345,
    )
    assert struct.unpack(f"<{codec.PAYLOAD[kind]}d", data[20:]) == tuple(vals)
    m = codec.decode(data)
    assert isinstance(m, codec.Message)
    assert (m.kind, m.sender, m.seq, m.t_send_ns) == (kind, 7, 5, 123456789012345)
    np.testing.assert_array_equal(m.values, vals)


def _good() -> bytes:
    return codec.encode("state", 0, 1, 2, [0.5] * 7)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda b: b[:10], "short"),
        (lambda b: b"XXXX" + b[4:], "magic"),
        (lambda b: b[:4] + bytes([2]) + b[5:], "version"),
        (lambda b: b[:5] + bytes([12]) + b[6:], "kind"),
        (lambda b: b + b"\x00", "length"),
        (lambda b: b[:-8], "length"),
        (lambda b: b[:-8] + struct.pack("<d", float("nan")), "nan"),
    ],
)
def test_malformed_is_rejected_with_reason(mutate, reason):
    r = codec.decode(mutate(_good()))
    assert isinstance(r, codec.Rejected) and r.reason == reason


@pytest.mark.parametrize("robots", [1, 3, codec.MAX_ROBOTS])
def test_arm_states_length_tells_the_robots(robots):
    n = codec.payload_size("arm_states", robots)
    assert n == 7 + codec.ARM_JOINTS * robots
    vals = np.arange(n, dtype=float)
    data = codec.encode("arm_states", codec.PLANT_ID, 3, 4, vals)
    assert len(data) == 20 + 8 * n
    m = codec.decode(data)
    assert isinstance(m, codec.Message) and m.kind == "arm_states"
    assert m.values == tuple(vals)
    # a length between two robot counts, or one robot too many, is not a message
    for bad in (data[:-8], data + struct.pack("<d", 1.0)):
        r = codec.decode(bad)
        assert isinstance(r, codec.Rejected) and r.reason == "length"
    with pytest.raises(InvalidInputError, match="values"):
        codec.encode("arm_states", 0, 0, 0, [0.0] * (n + 1))
    with pytest.raises(InvalidInputError, match="values"):
        codec.encode("arm_states", 0, 0, 0, [0.0] * codec.payload_size("arm_states", 65))


def test_arm_states_of_another_team_size_are_rejected():
    hub = LocalHub()
    robot = Endpoint(LocalTransport(hub), "e3", "A", 0)
    robot.inbox.sizes["arm_states"] = codec.payload_size("arm_states", 3)
    robot.listen("plant", "state")
    plant = Endpoint(LocalTransport(hub), "e3", "plant", codec.PLANT_ID)
    plant.send("arm_states", [0.0] * codec.payload_size("arm_states", 2))
    plant.send("arm_states", [1.0] * codec.payload_size("arm_states", 3))
    robot.inbox.poll()
    m = robot.inbox.get("arm_states", codec.PLANT_ID)
    assert m is not None and m.values[0] == 1.0 and len(m.values) == 19
    assert robot.stats.rejected == {"length": 1}


@pytest.mark.parametrize("kind", list(codec.MERGED))
def test_merged_message_is_a_force_at_the_plant_and_a_deficiency_at_a_robot(kind):
    """A saturated robot's one message: the plant reads its force (latency filed as force),
    a robot its deficiency (filed as deficiency), with the fields of the separate kinds."""
    force_kind, o = codec.MERGED[kind]
    n = codec.PAYLOAD[kind]
    vals = [0.01 * i for i in range(n)]
    hub = LocalHub()
    plant = Endpoint(LocalTransport(hub), "e2", "plant", codec.PLANT_ID)
    robot = Endpoint(LocalTransport(hub), "e2", "B", 1)
    sender = Endpoint(LocalTransport(hub), "e2", "A", 0)
    for ep in (plant, robot):
        ep.listen("*", "deficiency")
    sender.send(kind, vals)
    plant.inbox.poll()
    robot.inbox.poll()
    m = plant.inbox.get(force_kind, 0)
    assert m is not None and m.values[: codec.PAYLOAD[force_kind]] == tuple(vals[:o])
    assert plant.inbox.take_deficiency() == [] and set(plant.stats.latency) == {force_kind}
    (d,) = robot.inbox.take_deficiency()
    t, wrench, dF = codec.deficiency_parts(d)
    assert (t, wrench, dF) == (vals[0], tuple(vals[o : o + 3]), tuple(vals[7:9]))
    assert set(robot.stats.latency) == {"deficiency"}
    assert sender.stats.by_topic == {"deficiency": [1, 20 + 8 * n]}


def test_deficiency_parts_of_the_plain_kind():
    m = codec.decode(codec.encode("deficiency", 2, 0, 0, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    assert isinstance(m, codec.Message)
    assert codec.deficiency_parts(m) == (1.0, (2.0, 3.0, 4.0), (5.0, 6.0))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_decode_never_raises(data):
    r = codec.decode(data)
    assert isinstance(r, (codec.Message, codec.Rejected))


def test_encode_refuses_bad_arguments():
    with pytest.raises(InvalidInputError, match="kind"):
        codec.encode("pose", 0, 0, 0, [])
    with pytest.raises(InvalidInputError, match="values"):
        codec.encode("state", 0, 0, 0, [1.0])
    with pytest.raises(InvalidInputError, match="sender"):
        codec.encode("state", 70000, 0, 0, [1.0] * 7)


def test_keys():
    assert key("e2", "A", "force") == "da3c/e2/A/force"
    assert matches("da3c/e2/*/force", "da3c/e2/A/force")
    assert not matches("da3c/e2/*/force", "da3c/e2/A/state")
    assert not matches("da3c/e2/*/force", "da3c/e3/A/force")
    for bad in ("a/b", "*", ""):
        with pytest.raises(InvalidInputError, match="node"):
            key("e2", bad, "force")
    with pytest.raises(InvalidInputError, match="topic"):
        key("e2", "A", "pose")


def test_inbox_counts_and_drops_foreign_messages():
    hub = LocalHub()
    a = Endpoint(LocalTransport(hub), "e2", "A", 0)
    b = Endpoint(LocalTransport(hub), "e2", "B", 1)
    a.listen("*", "force")
    b.send("force", [1.0] * 15)
    a.transport.put("da3c/e2/B/force", b"garbage")
    a.transport.put("da3c/e2/B/force", b"DA3C" + bytes([2]) + _good()[5:])  # other version
    a.send("force", [2.0] * 15)  # its own message: ignored
    a.inbox.poll()
    m = a.inbox.get("force", 1)
    assert m is not None and m.values[0] == 1.0
    assert a.inbox.get("force", 0) is None
    assert a.stats.rejected == {"short": 1, "version": 1}
    assert len(a.stats.latency["force"]) == 1
    assert b.stats.by_topic == {"force": [1, 20 + 15 * 8]}


def test_local_transport_delivers_to_matching_subscribers_only():
    hub = LocalHub()
    got: list[tuple[str, bytes]] = []
    t1, t2 = LocalTransport(hub), LocalTransport(hub)
    t1.subscribe("da3c/e2/*/deficiency", lambda k, d: got.append((k, d)))
    t2.put("da3c/e2/B/deficiency", b"x")
    t2.put("da3c/e2/B/force", b"y")
    assert got == [("da3c/e2/B/deficiency", b"x")]
    t1.close()
    t2.put("da3c/e2/B/deficiency", b"z")
    assert len(got) == 1


def test_faulty_transport_drop_rate():
    hub = LocalHub()
    got: list[bytes] = []
    LocalTransport(hub).subscribe("k/*", lambda k, d: got.append(d))
    ft = FaultyTransport(LocalTransport(hub), drop=0.3, seed=4)
    n = 4000
    for i in range(n):
        ft.put("k/a", bytes([i % 256]))
    assert len(got) + ft.dropped == n
    # binomial(n, 0.3): within 5 standard deviations
    assert abs(ft.dropped - 0.3 * n) < 5 * np.sqrt(n * 0.3 * 0.7)


def test_faulty_transport_delay_keeps_messages_back():
    hub = LocalHub()
    got = threading.Event()
    LocalTransport(hub).subscribe("k/*", lambda k, d: got.set())
    ft = FaultyTransport(LocalTransport(hub), delay=2.0)
    t_put = time.monotonic()
    ft.put("k/a", b"x")
    assert not got.is_set()
    assert got.wait(30.0)
    assert time.monotonic() - t_put >= 2.0  # sent at its due time, never before
    ft.close()
    with pytest.raises(InvalidInputError, match="net_drop"):
        FaultyTransport(LocalTransport(hub), drop=1.0)
    with pytest.raises(InvalidInputError, match="net_delay"):
        FaultyTransport(LocalTransport(hub), delay=-1.0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for(pred, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not pred() and time.monotonic() < end:
        time.sleep(0.01)


def test_zenoh_loopback_pub_sub():
    pytest.importorskip("zenoh")
    from da3c_opt.runtime.zenoh_transport import ZenohTransport

    ep = f"tcp/127.0.0.1:{_free_port()}"
    a = ZenohTransport(listen=[ep])
    b = ZenohTransport(listen=[f"tcp/127.0.0.1:{_free_port()}"], connect=[ep])
    try:
        stats = NodeStats()
        got: list[tuple[str, bytes]] = []
        a.subscribe("da3c/e2/*/state", lambda k, d: got.append((k, d)))
        data = codec.encode("state", codec.PLANT_ID, 0, time.time_ns(), [1.0] * 7)
        own = codec.encode("state", 3, 0, time.time_ns(), [2.0] * 7)
        end = time.monotonic() + 30.0
        while not got and time.monotonic() < end:  # until the sessions have met
            a.put("da3c/e2/A/state", own)  # its own publications never come back
            b.put("da3c/e2/plant/state", data)
            time.sleep(0.05)
        a.put("da3c/e2/A/state", own)
        b.put("da3c/e2/plant/state", data)
        _wait_for(lambda: len(got) >= 2, 30.0)
        assert got[0] == ("da3c/e2/plant/state", data)
        assert all(d == data for _, d in got), "a session received its own message"
        assert stats.rejected == {}
    finally:
        a.close()
        b.close()


def test_zenoh_refuses_bad_endpoints():
    pytest.importorskip("zenoh")
    from da3c_opt.runtime.zenoh_transport import ZenohTransport

    with pytest.raises(InvalidInputError, match="listen"):
        ZenohTransport(listen=["http://127.0.0.1:80"])
    with pytest.raises(InvalidInputError, match="connect"):
        ZenohTransport(listen=[f"tcp/127.0.0.1:{_free_port()}"], connect=["tcp/x:99999"])


def test_quiet_gc_freezes_and_counts_what_the_loop_left():
    """In a node's own process (the main thread): the collector is off during the loop, the
    setup's objects frozen, and the cycles the loop left are counted at the end; in a thread
    sharing the interpreter nothing changes."""
    import gc

    from da3c_opt.runtime.node import quiet_gc

    assert gc.isenabled()
    stats = NodeStats()
    with quiet_gc(stats):
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        for _ in range(10):  # ten cycles of two lists each, unreachable at once
            a: list = []
            b = [a]
            a.append(b)
        del a, b
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert stats.gc_collected is not None and stats.gc_collected >= 20
    seen: list = []

    def in_thread() -> None:
        s = NodeStats()
        with quiet_gc(s):
            seen.append(gc.isenabled())
        seen.append(s.gc_collected)

    t = threading.Thread(target=in_thread)
    t.start()
    t.join()
    assert seen == [True, None]
