"""The PyBullet team as runtime nodes (da3c_opt.runtime.roles_e5): a robot node computes what the
in-process stack computes, the joints/command layout, a local run, a kill, bad input."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.errors import InvalidInputError  # noqa: E402
from da3c_opt.experiments.e5_config import E5Config  # noqa: E402
from da3c_opt.runtime import codec, codec_e5  # noqa: E402
from da3c_opt.runtime.supervisor import TeamSpec  # noqa: E402
from da3c_opt.runtime.transport import TOPICS  # noqa: E402


def _lockstep(cfg: E5Config, T: int):
    """Run the in-process E5 loop for T steps and, at every step, a robot node's stack
    (:class:`RobotE5Role`) on the same measured state, sent through the codec as the plant
    sends it, with the deficiency messages the in-process bus delivered to that robot.
    Yields (step, label, in-process command, node command) per robot and step."""
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus
    from da3c_opt.experiments.e5 import nominal_reference, reference_inputs
    from da3c_opt.runtime.roles_e5 import RobotE5Role

    dt = cfg.world.dt
    labels = [s.label for s in cfg.robots]
    bus = CommunicationBus(0.0, 0.0, 0, receivers=labels, dt=dt)
    _, F_refs = reference_inputs(
        nominal_reference(cfg), np.arange(T) * dt, cfg.circle_radius, cfg.circle_period
    )
    with PyBulletWorld(cfg.world) as world:
        members = [RobotStack(s, cfg, world, bus, len(labels)) for s in cfg.robots]
        roles = [RobotE5Role(cfg, j) for j in range(len(labels))]
        for m, r in zip(members, roles, strict=True):
            m.attach_log(T)
            # the node's stack starts where the plant's arm is (its own IK, its own start)
            np.testing.assert_array_equal(r.stack.q0, m.pb.state().q)
        sent: dict[str, list] = {lab: [] for lab in labels}
        got: dict[str, tuple] = {}
        for m in members:
            deliver = m.bus.deliver

            def capture(t, rec, deliver=deliver):
                got[rec] = deliver(t, rec)
                return got[rec]

            m.bus = SimpleNamespace(publish=bus.publish, deliver=capture)
            cmds: list = []
            m.pb_cmds = cmds
            ta, pc = m.pb._apply_torques, m.pb._position_control

            def torque(tau, c=cmds, f=ta):
                c.append(np.r_[tau, tau * 0])
                f(tau)

            def position(q, dq, *a, c=cmds, f=pc):
                c.append(np.r_[q, dq])
                f(q, dq, *a)

            m.pb._apply_torques, m.pb._position_control = torque, position
        for r in roles:
            r.bus.publish = lambda msg, r=r: sent[r.stack.spec.label].append(msg)
        for i in range(T):
            t = i * dt
            obj = world.object_floats()
            xo = np.array((obj.velocity[0], obj.velocity[1], obj.omega[2]))
            wire = []
            for j, m in enumerate(members):
                v = codec_e5.joints_values(t, j, m.F_meas, obj, m.pb.read_state())
                msg = codec.decode(codec.encode(codec_e5.JOINTS, codec.PLANT_ID, i, 0, v))
                wire.append(codec_e5.parse_joints(msg.values))
            for m in members:
                m.step(i, t, obj, xo, F_refs[i])
            for m in members:
                m.finish(t)
            for j, (m, r) in enumerate(zip(members, roles, strict=True)):
                r.bus.deliver = lambda t, rec, lab=m.spec.label: got[lab]
                _, _, a, b = codec_e5.command_parts(np.array(r.compute(i, wire[j], i)))
                yield i, m.spec.label, m.pb_cmds[-1], np.r_[a, b]
            for m in members:
                m.couple(i, obj)
            world._apply_viscous(obj.position, obj.velocity, obj.omega)
            world.step()


def test_robot_node_step_equals_the_in_process_stack():
    # 120 steps: the capability (every 10) and the null-space tracking (every 50) updates
    # included; a tight δ so that the robots saturate and exchange deficiency messages
    cfg = E5Config(duration=0.24)
    n = 0
    for _, _, ref, node in _lockstep(cfg, 120):
        np.testing.assert_allclose(node, ref, rtol=0, atol=1e-9)
        n += 1
    assert n == 360


class _AtRest:
    """An object at rest, as a joints message carries it (pose, rotation, twist)."""

    position, rotation = (0.0, 0.0, 0.45), (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    velocity = omega = (0.0, 0.0, 0.0)


def _joints_publisher(latest: dict):
    """publish(seq, slot): robot 0's joints message (q = q̇ = τ = 0, the object at rest) of
    plant slot ``slot``, decoded into ``latest`` as the node's inbox would hold it."""
    q = np.zeros(7)

    def publish(seq: int, slot: int) -> None:
        v = codec_e5.joints_values(slot * 0.002, 0, np.zeros(3), _AtRest, (q, q, q))
        latest[codec_e5.JOINTS] = codec.decode(codec.encode(codec_e5.JOINTS, 0, seq, 0, v))

    return publish


def test_robot_node_steps_every_slot_once_on_the_newest_sample():
    """A slot without a new joints message does nothing; a new sample k_s makes the stack step
    through every slot up to k_s on it; an old sample is never stepped on."""
    from da3c_opt.runtime.roles_e5 import RobotE5Role

    role = RobotE5Role(E5Config(duration=0.1), 0, predict=False)
    stepped: list[tuple[int, float]] = []

    def compute(i, js, k_s):
        stepped.append((i, js.t))
        return [float(i)] * codec.PAYLOAD["command"]

    role.compute = compute
    latest: dict = {}
    sent: list = []
    ep = SimpleNamespace(
        inbox=SimpleNamespace(get=lambda kind, sender: latest.get(kind)),
        send=lambda topic, v: sent.append(v[0]),
    )
    publish = _joints_publisher(latest)

    role.step(ep, 0)  # nothing measured yet
    publish(0, 0)
    for k in range(3):  # one new sample, three slots
        role.step(ep, k)
    publish(1, 3)  # samples 1 and 2 never arrived: slots 1, 2, 3 on sample 3
    role.step(ep, 3)
    publish(2, 2)  # an older sample arriving late
    role.step(ep, 4)
    assert stepped == [(0, 0.0), (1, 0.006), (2, 0.006), (3, 0.006)]
    assert sent == [0.0, 3.0]  # one command per new sample: its last step's
    assert role.counts() == {"stale_slots": 3, "held_steps": 2, "ahead_samples": 0, "events": []}


def test_a_predicting_node_steps_up_to_the_slot_its_command_acts_at():
    """With the lag compensation, a new sample k_s at own slot k makes the stack step through
    the slots up to k_a = k_s + command_age(message) (default 1), each slot i > k_s on the sample
    predicted from k_s to i; the command is computed for k_a (its t) and says it answers k_s;
    a sample whose k_a the stack has passed steps nothing."""
    from da3c_opt.runtime.roles_e5 import RobotE5Role, command_age

    role = RobotE5Role(E5Config(duration=0.1), 0)
    asked: list[tuple[int, int]] = []
    role.predictor = SimpleNamespace(
        predict=lambda js, k_s, i: asked.append((k_s, i)) or js, record=lambda k, tau: None
    )
    stepped: list[int] = []

    def compute(i, js, k_s):
        stepped.append(i)
        return [i * 0.002, float(k_s)] + [0.0] * (codec.PAYLOAD["command"] - 2)

    role.compute = compute
    latest: dict = {}
    sent: list = []
    ep = SimpleNamespace(
        inbox=SimpleNamespace(get=lambda kind, sender: latest.get(kind)),
        send=lambda topic, v: sent.append((round(v[0] / 0.002), v[1])),
    )
    late = SimpleNamespace(t_send_ns=int((time.time() - 0.0071) * 1e9))
    assert command_age(late, 0.002) == 4  # 7.1 ms after the send: 3 slots passed, + 1
    assert command_age(SimpleNamespace(t_send_ns=time.time_ns() + 10**6), 0.002) == 1
    publish = _joints_publisher(latest)

    publish(0, 0)
    role.step(ep, 0)  # on time: slots 0 and 1
    publish(1, 1)
    role.command_age = lambda m: 3  # the node is late: its command acts at 4
    role.step(ep, 3)
    publish(2, 2)
    role.command_age = lambda m: 1  # a slot already passed
    role.step(ep, 4)
    assert stepped == [0, 1, 2, 3, 4]
    assert asked == [(0, 0), (0, 1), (1, 2), (1, 3), (1, 4)]
    assert sent == [(1, 0.0), (4, 1.0)]
    assert role.counts()["ahead_samples"] == 1


def test_joints_and_command_layout():
    q, dq, tau = np.arange(7.0), -np.arange(7.0), np.full(7, 0.5)

    class Obj:
        position, rotation = (1.0, 2.0, 3.0), tuple(range(9))
        velocity, omega = (0.1, 0.2, 0.3), (0.4, 0.5, 0.6)

    v = codec_e5.joints_values(0.25, 2, np.array([1.0, -1.0, 0.5]), Obj, (q, dq, tau))
    data = codec.encode(codec_e5.JOINTS, codec.PLANT_ID, 3, 0, v)
    assert len(data) == codec.HEADER.size + 8 * (24 + 3 * codec_e5.NMAX)
    js = codec_e5.parse_joints(codec.decode(data).values)
    assert (js.t, js.index, js.position, js.omega) == (0.25, 2, Obj.position, Obj.omega)
    assert js.rotation == tuple(float(x) for x in range(9))
    for a, b in ((js.q, q), (js.dq, dq), (js.tau, tau), (js.F_meas, [1.0, -1.0, 0.5])):
        np.testing.assert_array_equal(a, b)
    log = {
        name: 7.0 if isinstance(sl, int) else np.full(sl.stop - sl.start, 7.0)
        for name, sl in codec_e5.LOG_FIELDS
    }
    c = codec_e5.command_values(0.5, 9, codec_e5.ON | codec_e5.POSITION, q, dq, log)
    k, flags, a, b = codec_e5.command_parts(np.array(c))
    assert (k, flags) == (9, codec_e5.ON | codec_e5.POSITION)
    np.testing.assert_array_equal(a, q)
    np.testing.assert_array_equal(b, dq)
    np.testing.assert_array_equal(np.array(c)[codec_e5.LOG_FIELDS[-1][1]], 7.0)
    # one codec for every team: codes unique, each kind on a topic of the transport
    assert len(set(codec.KINDS.values())) == len(codec.KINDS) == len(codec.KIND_NAMES)
    assert set(codec.TOPIC.values()) <= set(TOPICS) and codec.TOPIC.keys() == codec.KINDS.keys()


E5_TOML = Path(__file__).resolve().parents[1] / "da3c_opt" / "scenarios" / "e5.toml"


@pytest.fixture
def lag_tolerant(tmp_path) -> str:
    """E5 with the ``robust`` adaptation law (gain box, leak after late messages) instead of
    the paper's: with the paper's law a 2-slot command lag diverges, while the box keeps the
    gains bounded at 4 slots (the lag table of docs/decentralized.md). The nodes of a loaded
    test machine lag by several slots."""
    sc = tmp_path / "e5_lag_tolerant.toml"
    text = E5_TOML.read_text()
    assert "\n[controller]" in text and "adaptation" not in text
    sc.write_text(text.replace("\n[controller]", '\n[controller]\nadaptation = "robust"', 1))
    return str(sc)


def _check_run(result, info, transport: str, N: int, bounded: bool = True) -> None:
    """What every run of ``da3c team e5`` must satisfy, whatever the load: the demo format,
    finite (and, if ``bounded``, bounded) logs, each robot on from its first command until the
    plant takes it off (a starved node on a loaded machine may be: peer_lost, fault) and off
    for good after that (or, if none of its commands arrived in time, never on and never taken
    off), forces within the limits, the modified reference the mean of the active copies,
    commands never answering a future sample, no malformed message, the message count."""
    from da3c_opt.runtime.team_e5 import summarise_e5

    assert result.t.shape == (N,) and result.finite()
    assert {n: len(r) for n, r in info["records"].items()} == dict.fromkeys("ABC", 1) | {"plant": 1}
    if bounded:
        assert np.abs(result.velocity).max() < 1.0  # the task moves at 0.05 m/s
    lost = {e["node"]: e["t"] for e in info["events"] if e["kind"] == "peer_lost"}
    assert {e["kind"] for e in info["events"]} <= {"peer_lost", "fault"}, info["events"]
    for r in result.robots:
        on = r.active > 0
        if not on.any():  # no command of it arrived in time (a starved node): held, not lost
            assert r.label not in lost, r.label
            assert (r.F_desired == 0.0).all() and (r.xdot_ref == 0.0).all(), r.label
            continue
        k0 = int(np.argmax(on))
        t_off = lost.get(r.label, np.inf)
        np.testing.assert_array_equal(on, (result.t >= result.t[k0]) & (result.t < t_off))
        assert (r.F_measured[result.t > t_off] == 0.0).all()
        if t_off > result.t[k0] + 0.05:
            assert np.abs(r.F_measured[k0 + 5 :]).max() > 0.0  # the coupling transmits
        assert (np.abs(r.F_desired) <= r.f_max + 1e-9).all()
    # the modified reference is the mean of the active robots' copies
    on = np.stack([r.active > 0 for r in result.robots], 1)
    full = on.all(1)
    mean = np.mean([r.xdot_ref for r in result.robots], axis=0)
    np.testing.assert_allclose(result.xdot_ref[full], mean[full], atol=1e-12)
    # a command never answers a state from the future
    assert info["ages"].size > 0 and info["ages"].min() >= 0
    out = summarise_e5(transport, result, info, None)
    assert out["controllers"]["runtime"].keys() >= {"robots", "mean_abs_error", "messages"}
    assert out["command_age_steps"]["count"] == info["ages"].size
    for name, node in out["nodes"].items():
        assert not any(node["rejected"].values()), (name, node["rejected"])
    sent = sum(
        r[0]["by_topic"].get("deficiency", [0])[0]
        for n, r in info["records"].items()
        if n != "plant"
    )
    assert out["controllers"]["runtime"]["messages"] == sent


def test_local_run_has_the_demo_format(lag_tolerant):
    """The four nodes as threads of this process for 0.5 s: the run is complete and consistent
    (:func:`_check_run`). Not its boundedness: the threads share one interpreter, and with the
    suite's other worker busy they fall tens of slots behind (all robots taken off at 0.3 s,
    the object at 2.3 m/s in one CI run); the lockstep tests below run the same nodes without
    clocks and check that the object stays slow."""
    from da3c_opt.runtime.team_e5 import run_team_e5

    result, info = run_team_e5(TeamSpec(lag_tolerant, 0.5, transport="local"))
    _check_run(result, info, "local", 250, bounded=False)


def test_zenoh_short_run_on_loopback(lag_tolerant):
    """Four processes on 127.0.0.1 (multicast scouting off), E5 with the robust law for 2 s:
    the run is complete and consistent (:func:`_check_run`); no timing asserted. Boundedness
    is not asserted: when the machine is busy (the test suite's other worker) the nodes run
    late and the object has been seen at 40 m/s (docs/decentralized.md, E5 over zenoh)."""
    pytest.importorskip("zenoh")
    from da3c_opt.runtime.team_e5 import run_team_e5

    spec = TeamSpec(lag_tolerant, 2.0, transport="zenoh", host="127.0.0.1")
    result, info = run_team_e5(spec)
    _check_run(result, info, "zenoh", 1000, bounded=False)
    pids = {info["records"][n][0]["pid"] for n in ("plant", "A", "B", "C")}
    assert len(pids) == 4  # one process per node


def test_a_dead_robot_is_released_and_its_arm_holds(monkeypatch):
    """The plant and the three robot nodes on one local hub, stepped in turn (no clocks: the
    plant's slot-age rule alone finds the dead robot). B's node dies after slot 249: its last
    command answers sample 249, so the plant takes B off at slot 249 + LOST_SLOTS + 1, releases
    it and holds its arm; A and C carry on."""
    from da3c_opt.runtime.roles_e5 import LOST_SLOTS

    events, arrays, _, _, q = _hub_lockstep(monkeypatch, None, 0.8)
    q_B = q[1]
    k_off = 249 + LOST_SLOTS + 1
    assert events == [{"t": k_off * 0.002, "kind": "peer_lost", "node": "B", "by": "plant"}]
    # the nodes on time: the object moves at the task's pace (0.05 m/s), before and after
    assert np.abs(arrays["velocity"]).max() < 0.1  # 0.06 here; 0.13 with 1.5x the torques
    on_B = arrays["B_active"] > 0
    assert on_B[1:k_off].all() and not on_B[k_off:].any()  # slot 0: no command yet
    assert (arrays["B_F_measured"][k_off + 1 :] == 0.0).all()  # released
    assert np.abs(arrays["B_F_measured"][k_off - 20 : k_off]).max() > 0.1  # it was pulling
    # B's arm holds the pose it had when it was taken off: the release excites the lightly
    # damped hold (E5's k_v = 0.2) into a swing of 0.12 rad in these 0.2 s; without the hold
    # the arm falls (0.75 rad in the same time)
    assert np.abs(q_B[k_off:] - q_B[k_off]).max() < 0.25
    for lab in "AC":
        assert (arrays[f"{lab}_active"][1:] > 0).all()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "da3c_opt", "team", "e5", "--duration", "0.5", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize(
    "kw, option",
    [
        ({"transport": "carrier-pigeon"}, "--transport"),
        ({"kills": {"C": 0.2}, "restarts": {"C": 0.1}}, "--restart"),
        ({"kills": {"A": 0.2, "B": 0.3}}, "--kill"),
        ({"kills": {"Z": 0.2}}, "--kill"),
        ({"optimise": True}, "--optimise"),
    ],
)
def test_bad_plans(kw, option):
    from da3c_opt.runtime.team_e5 import run_team_e5

    with pytest.raises(InvalidInputError, match=option):
        run_team_e5(TeamSpec("e5", 0.5, **kw))


def test_bad_input_one_line_nothing_left(tmp_path):
    from test_runtime_team import _marker_procs, _wait

    sc = tmp_path / "bad_probe_e5.toml"
    sc.write_text(E5_TOML.read_text())
    r = _cli("--scenario", str(sc), "--no-reference", "--kill", "C@0.2", "--restart", "C@0.1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--restart" in lines[0], r.stderr
    assert _wait(lambda: not _marker_procs(str(sc)), 10.0)


def _hub_lockstep(monkeypatch, k_back: int | None, T: float):
    """The plant and three robot nodes on one local hub, stepped in turn (no clocks: the
    plant's slot-age rule alone finds a dead robot): B's node dies after slot 249 (0.5 s; taken
    off at slot 300); if ``k_back`` is given, a restarted B node (``rejoin``, a new endpoint
    with B's id) steps from slot ``k_back`` on. Returns (plant events, plant arrays, the new B
    role or None, the configuration, the plant's joint positions per robot)."""
    from da3c_opt.runtime import node
    from da3c_opt.runtime.node import Endpoint
    from da3c_opt.runtime.roles_e5 import TEAM, PlantE5Role, RobotE5Role
    from da3c_opt.runtime.transport import LocalHub, LocalTransport

    monkeypatch.setattr(node, "PEER_TIMEOUT", 1e9)  # no wall-clock timeout in this test
    cfg = E5Config(duration=T)
    hub = LocalHub()
    plant = PlantE5Role(cfg)
    new_B = None
    try:
        ep_p = Endpoint(LocalTransport(hub), TEAM, "plant", codec.PLANT_ID)
        plant.listen(ep_p)
        robots = []
        for j, s in enumerate(cfg.robots):
            r = RobotE5Role(cfg, j)
            ep = Endpoint(LocalTransport(hub), TEAM, s.label, j)
            r.listen(ep)
            robots.append([r, ep])
        for k in range(plant.N):
            if k == k_back:
                new_B = RobotE5Role(cfg, 1, rejoin=True)
                ep = Endpoint(LocalTransport(hub), TEAM, "B", 1)
                new_B.listen(ep)
                robots[1] = [new_B, ep]
            ep_p.inbox.poll()
            plant.step(ep_p, k)
            for j, (r, ep) in enumerate(robots):
                if j != 1 or k < 250 or (k_back is not None and k >= k_back):
                    ep.inbox.poll()
                    r.step(ep, k)
        q = [np.array(qj, copy=True) for qj in plant.q]
        return plant.events, plant.arrays(), new_B, cfg, q
    finally:
        plant.close()


def test_a_restarted_robot_regrasps_within_the_tolerance(monkeypatch):
    """B restarted 5 slots after it was taken off: its gripper is within f_max / K = 2 mm of its
    grasp point, so the plant re-attaches the coupling; B is on again and pulls, its new stack
    started from the measured arm (initial gains)."""
    from da3c_opt.runtime.team_e5 import check_regrasp

    events, arrays, role, cfg, _ = _hub_lockstep(monkeypatch, 305, 0.8)
    kinds = [(e["kind"], e["node"]) for e in events]
    assert kinds == [("peer_lost", "B"), ("peer_rejoined", "B")], events
    back = events[1]
    assert back["gap_m"] < cfg.robots[1].f_max / cfg.stiffness
    k_back = round(back["t"] / 0.002)
    on = arrays["B_active"] > 0
    assert not on[301:k_back].any() and on[k_back:].all()
    assert np.abs(arrays["B_F_measured"][k_back + 10 :]).max() > 0.1  # it pulls again
    # its stack started where the arm was (without re-initialising: 0.07 rad, towards q0)
    assert arrays["B_joint_error"][k_back] < 1e-3
    assert np.isfinite(arrays["B_F_desired"]).all()
    spec = TeamSpec("e5", 0.8, kills={"B": 0.5}, restarts={"B": 0.6})
    check_regrasp(spec, cfg, events)  # no error


def test_a_restarted_robot_too_far_from_its_grasp_is_refused(monkeypatch):
    """B restarted 0.3 s after it was taken off: the object has moved on (~15 mm), the plant
    refuses the re-grasp once, B stays released, and the run is refused naming --restart."""
    from da3c_opt.runtime.team_e5 import check_regrasp

    events, arrays, _, cfg, _ = _hub_lockstep(monkeypatch, 450, 1.0)
    kinds = [(e["kind"], e["node"]) for e in events]
    assert kinds == [("peer_lost", "B"), ("regrasp_refused", "B")], events
    assert events[1]["gap_m"] > 2 * cfg.robots[1].f_max / cfg.stiffness
    assert not (arrays["B_active"][301:] > 0).any()
    assert (arrays["B_F_measured"][302:] == 0.0).all()
    spec = TeamSpec("e5", 1.0, kills={"B": 0.5}, restarts={"B": 0.9})
    with pytest.raises(InvalidInputError, match="--restart.*mm"):
        check_regrasp(spec, cfg, events)
