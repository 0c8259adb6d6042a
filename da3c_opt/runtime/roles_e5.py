"""The PyBullet team (E5, :mod:`da3c_opt.experiments.e5`) as runtime nodes: one plant node (the
physics) and one node per robot (its controller), see docs/decentralized.md.

The split is the one of a real cell. The **plant** is the physics: the PyBullet world with the
object, the arms and the spring-damper couplings; at each 2 ms slot it publishes, on each
robot's ``joints`` topic, a ``joint_state`` message (:mod:`da3c_opt.runtime.codec_e5`) with what
that robot's sensors measure (its joint positions, velocities and applied torques, the force at
its wrist = the coupling force, and the object's pose and twist), applies each robot's latest
joint command, the couplings and the viscous friction, and steps the physics once. A **robot**
node is the robot's controller, the in-process :class:`~da3c_opt.bullet.stack.RobotStack`
(capability, DA3C, computed torque or admittance, the null-space tracking IK) driven through a
:class:`MeasuredArm`. At each of its own 2 ms slots it looks at the latest joints message it has
(never waits). If it is new (the plant's sample of slot k_s), the stack steps through every slot
since its last step up to k_a = k_s + A, the slot its command will act at (A from the message's
send stamp, :func:`command_age`; step i, t = i dt, the reference input F_t*(t)), each slot
i > k_s on the sample predicted to i (:mod:`da3c_opt.runtime.predict_e5`), exchanging deficiency
messages with its peers, and the node publishes the last step's joint command (torques, or
position/velocity targets for the admittance robot) with its log row. A slot without a new
sample does nothing (the plant keeps applying the last command). So the stack's integrators
(reference model, adaptive laws, the desired joint trajectory) see every dt of the run once.
``predict=False``: up to k_s, on the sample itself. (Two rules that fail: stepping at every own
slot on whatever sample is there winds the adaptive gains up on a stale error within 0.2 s with
the paper's γ_x = 6000 when a node runs late; stepping once per sample loses the time of the
samples never seen, and the desired joint trajectory falls behind the arm.)

A robot whose node is lost (no message for :data:`~da3c_opt.runtime.node.PEER_TIMEOUT`), or
whose latest command answers a sample more than :data:`LOST_SLOTS` slots old (its controller
faulted: a stack that raises, e.g. on diverging gains, records a ``fault`` event and commands no
more), is switched off by the plant exactly as ``da3c demo --shutdown`` does: its gripper opens (the
coupling is released) and its drive holds the pose it had when the loss was noticed (computed
torque towards that pose for the arms, the position servo for the admittance robot). Before a
robot's first command arrives the plant holds it at its start configuration, still grasping.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_vector
from da3c_opt.errors import Da3cError
from da3c_opt.experiments.e5_config import E5Config
from da3c_opt.runtime import codec, codec_e5
from da3c_opt.runtime.node import Endpoint
from da3c_opt.runtime.predict_e5 import ArmPredictor, KinematicPredictor

#: the team chunk of the E5 keys
TEAM = "e5"
#: a robot whose latest command answers a sample older than this many plant slots is off
#: (0.1 s at 500 Hz, the heartbeat timeout)
LOST_SLOTS = 50
#: the per-robot time series the plant logs (RobotLog fields), F_measured and active included
ROBOT_FIELDS = tuple(n for n, _ in codec_e5.LOG_FIELDS) + ("F_measured", "active")


def e5_config(scenario: str | None, duration: float) -> E5Config:
    """The E5 configuration of ``scenario`` (``e5`` or None: the built-in one; else a TOML
    path) with ``duration`` [s]."""
    from da3c_opt.experiments.e5_config import load_config

    cfg = E5Config() if scenario in (None, "e5") else load_config(scenario)
    return replace(cfg, duration=float(duration))


def initial_object(world: Any) -> Any:
    """An object with ``object_state()``: the object at rest at its start pose of the
    :class:`~da3c_opt.bullet.world.WorldConfig` ``world`` (what a robot knows before it has
    measured anything; the in-process stack reads the same from the fresh PyBullet world)."""
    from da3c_opt.bullet.world import ObjectState

    x0, y0 = world.object_start
    st = ObjectState(
        position=np.array([float(x0), float(y0), world.object_center_height]),
        yaw=0.0,
        rotation=np.eye(3),
        velocity=np.zeros(3),
        omega=np.zeros(3),
    )

    class _Start:
        @staticmethod
        def object_state() -> ObjectState:
            return st

    return _Start()


class MeasuredArm:
    """A robot's joint interface inside its own node: the :class:`PyBulletRobot` methods the
    stack's loop calls, reading the measured joint state the plant sent (:meth:`measure`) and
    keeping the command the stack gives (:attr:`command`) for the node to publish.

    Args:
        spec: the robot's :class:`~da3c_opt.experiments.e5_config.RobotSpec` (base pose).
        n: its number of joints.
    """

    def __init__(self, spec: Any, n: int) -> None:
        from da3c_opt.bullet.robot import _yaw_rotation

        self.n = n
        self.base_position = as_vector(spec.base_position, "base_position", 3)
        self.base_yaw = float(spec.base_yaw)
        self.base_rotation = _yaw_rotation(self.base_yaw)
        z = np.zeros(n)
        self._js: tuple[FloatArray, FloatArray, FloatArray] = (z, z, z)
        #: ("torque", τ, None) or ("position", q_cmd, q̇_cmd) of the last step, or None
        self.command: tuple[str, FloatArray, FloatArray | None] | None = None

    def to_base(self, x_world: Any) -> FloatArray:
        from da3c_opt.bullet.robot import PyBulletRobot

        return PyBulletRobot.to_base(self, x_world)  # type: ignore[arg-type]

    def measure(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> None:
        """The joint state of this slot (each (n,))."""
        self._js = (q, dq, tau)

    def reset(self, q: Any, dq: Any = None) -> None:
        """The start configuration (the plant places the arm there)."""
        self._js = (np.array(q, dtype=float), np.zeros(self.n), np.zeros(self.n))

    def read_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self._js

    def state(self) -> Any:
        from da3c_opt.bullet.robot import JointState

        q, dq, tau = self._js
        return JointState(q=q, dq=dq, tau=tau)

    def _apply_torques(self, tau: FloatArray) -> None:
        self.command = ("torque", np.array(tau, dtype=float), None)

    def _position_control(self, qv: FloatArray, dqv: FloatArray, *_: Any) -> None:
        self.command = ("position", np.array(qv, dtype=float), np.array(dqv, dtype=float))


class EndpointBus:
    """The stack's bus in a robot node: ``publish`` sends the deficiency message on the
    transport, ``deliver`` returns the peers' messages received since the last call (of peers
    that are alive), as :class:`~da3c_opt.control.bus.DeficiencyMessage`."""

    def __init__(self, labels: list[str], index: int) -> None:
        self.labels, self.index = labels, index
        self.ep: Endpoint | None = None
        self.sent = False

    def publish(self, msg: Any) -> None:
        assert self.ep is not None
        self.ep.send("deficiency", [msg.t, *msg.wrench.tolist(), *msg.deficiency.tolist()])
        self.sent = True

    def deliver(self, t: float, receiver: str) -> tuple[Any, ...]:
        from da3c_opt.control import DeficiencyMessage

        assert self.ep is not None
        inbox, now, K = self.ep.inbox, time.monotonic(), len(self.labels)
        return tuple(
            DeficiencyMessage(
                sender=self.labels[m.sender],
                t=m.t,
                deficiency=np.array(m.values[4:6]),
                wrench=np.array(m.values[1:4]),
            )
            for m in inbox.take_deficiency()
            if 0 <= m.sender < K and m.sender != self.index and inbox.alive(m.sender, now)
        )


class RobotE5Role:
    """Robot ``index``'s controller node (module docstring).

    ``rejoin``: a restarted node (``--restart``): at its first sample the stack is
    re-initialised where the arm is (:meth:`reinitialise`) and its commands carry the
    ``REJOINED`` flag, which asks the plant to re-grasp; else the controller starts from the
    scenario's initial state.
    """

    def __init__(
        self, cfg: E5Config, index: int, predict: bool = True, rejoin: bool = False
    ) -> None:
        from da3c_opt.bullet.stack import RobotStack
        from da3c_opt.experiments.e5 import nominal_reference, reference_inputs
        from da3c_opt.robots import load

        self.cfg, self.j = cfg, index
        self.dt = cfg.world.dt
        self.N = int(round(cfg.duration / self.dt))
        spec = cfg.robots[index]
        n = load(spec.robot).n
        codec_e5.check_joints(n, spec.label)
        self.arm = MeasuredArm(spec, n)
        labels = [s.label for s in cfg.robots]
        self.bus = EndpointBus(labels, index)
        self.stack = RobotStack(
            spec, cfg, initial_object(cfg.world), self.bus, len(labels), arm=self.arm
        )
        self.stack.attach_log(self.N)
        self.last_seq, self.last_k, self.stale, self.held = -1, -1, 0, 0
        #: lag compensation (:mod:`da3c_opt.runtime.predict_e5`); None: step on the raw sample
        self.predictor: Any = None
        if predict:
            self.predictor = (
                ArmPredictor(
                    self.stack.model,
                    self.arm.base_position,
                    self.arm.base_rotation,
                    self.stack.grasp,
                    cfg.stiffness,
                    cfg.damping,
                    self.dt,
                )
                if spec.control == "torque"
                else KinematicPredictor(self.dt)
            )
        self.last_ks, self.ahead = -1, 0
        self.rejoin = bool(rejoin)
        #: the slots after its sample that a command computed now will act at, from the joints
        #: message (the run sets :func:`command_age`; default 1: on time)
        self.command_age: Any = lambda m: 1
        #: the controller's fault, if its stack raised (then it commands no more)
        self.events: list[dict[str, Any]] = []
        t = np.arange(self.N) * self.dt
        _, self.F_refs = reference_inputs(
            nominal_reference(cfg), t, cfg.circle_radius, cfg.circle_period
        )

    def listen(self, ep: Endpoint) -> None:
        """Subscribe: this robot's joints (the plant publishes them on the robot's key),
        every deficiency and heartbeat."""
        self.bus.ep = ep
        ep.listen(ep.node, codec.TOPIC[codec_e5.JOINTS])
        ep.listen("*", "deficiency")
        ep.listen("*", "heartbeat")

    def compute(self, k: int, js: codec_e5.JointsMsg, k_state: int) -> list[float]:
        """Step k of the stack on the measured state ``js`` (of the plant's slot k_state): the
        command payload to publish (:func:`codec_e5.command_values`). :meth:`begin` then
        :meth:`end`."""
        self.begin(k, js)
        return self.end(k, k_state)

    def begin(self, k: int, js: codec_e5.JointsMsg) -> None:
        """The stack's first phase of step k (capability, DA3C output and its deficiency
        message, motion command) on the joints sample ``js``."""
        from da3c_opt.bullet.world import ObjectFloats

        st, t = self.stack, k * self.dt
        self.arm.measure(js.q, js.dq, js.tau)
        st.F_meas = js.F_meas
        obj = ObjectFloats(js.position, js.rotation, js.velocity, js.omega)  # type: ignore[arg-type]
        xdot_o = np.array((js.velocity[0], js.velocity[1], js.omega[2]))
        self.bus.sent = False
        st.step(k, t, obj, xdot_o, self.F_refs[k])

    def end(self, k: int, k_state: int) -> list[float]:
        """The stack's second phase of step k (the peers' messages); the command payload."""
        st, t = self.stack, k * self.dt
        st.finish(t)
        assert self.arm.command is not None
        mode, a, b = self.arm.command
        if self.predictor is not None and mode == "torque":
            self.predictor.record(k, a)
        flags = codec_e5.ON | (codec_e5.SENT if self.bus.sent else 0)
        flags |= codec_e5.POSITION if mode == "position" else 0
        flags |= codec_e5.REJOINED if self.rejoin else 0
        log = {name: st._log[name][k] for name, _ in codec_e5.LOG_FIELDS}
        return codec_e5.command_values(t, k_state, flags, a, b, log)

    def reinitialise(self, js: codec_e5.JointsMsg) -> None:
        """A restarted node at its first sample ``js``: the stack starts where the arm is (the
        desired joint trajectory at the measured q, at rest; the admittance robot's command
        there), the DA3C controller from its initial gains with its reference state at the
        measured object velocity; nothing is restored from the lost incarnation."""
        from da3c_opt.control.admittance import AdmittanceController

        st, n = self.stack, self.stack.model.n
        st.q_d, st.dq_d, st.ddq_d = js.q.copy(), np.zeros(n), np.zeros(n)
        st._dq_null, st._dq_null_target = np.zeros(n), np.zeros(n)
        st._F_kmax = None
        if st.adm is not None:
            st.adm = AdmittanceController(st.model, st.adm.gains, self.dt, js.q)
        st.ctl.reset(xdot0=np.array((js.velocity[0], js.velocity[1], js.omega[2])))

    def sample_for(self, i: int, js: codec_e5.JointsMsg, k_s: int) -> codec_e5.JointsMsg:
        """The sample step i runs on: ``js`` (of slot k_s) for i ≤ k_s, else ``js`` predicted
        (i − k_s) dt ahead (without a predictor: ``js``)."""
        if self.predictor is None:
            return js
        return self.predictor.predict(js, k_s, i)

    def step(self, ep: Endpoint, k: int) -> None:
        """Slot k: if the newest measurement is new (sample k_s), the stack steps through the
        slots since its last step up to the slot k_a = k_s + ``command_age(m)`` its command
        will act at (capped at the run's end), on that sample predicted to each slot (module
        docstring; without a predictor: up to k_s, on the sample), and the last command is
        published. A sample whose k_a the stack has already passed steps nothing (``ahead``)."""
        m = ep.inbox.get(codec_e5.JOINTS, codec.PLANT_ID)
        if m is None or m.seq == self.last_seq:  # nothing new measured: no step, no command
            self.stale += 1
            return
        self.last_seq = m.seq
        js = codec_e5.parse_joints(m.values)
        k_s = min(int(round(js.t / self.dt)), self.N - 1)
        if k_s <= self.last_ks:  # an older sample arriving late
            return
        self.last_ks = k_s
        k_a = k_s if self.predictor is None else min(k_s + self.command_age(m), self.N - 1)
        if k_a <= self.last_k:
            self.ahead += 1
            return
        if self.last_k < 0 and self.rejoin:
            self.reinitialise(js)
        first = max(self.last_k + 1, 0) if self.last_k >= 0 else k_s
        self.held += max(0, min(k_s, k_a) - first)
        for i in range(first, k_a + 1):
            try:
                values = self.compute(i, self.sample_for(i, js, k_s), k_s)
            except Da3cError as exc:  # the controller faults: it commands no more
                why = " ".join(str(exc).split())
                self.events.append(
                    {"t": i * self.dt, "kind": "fault", "node": self.stack.spec.label, "why": why}
                )
                self.last_k = self.N
                return
        self.last_k = k_a
        ep.send(codec_e5.COMMAND, values)

    def counts(self) -> dict[str, Any]:
        """For the record: slots without a new sample, stack steps on a held sample, the
        fault event if any."""
        return {
            "stale_slots": self.stale,
            "held_steps": self.held,
            "ahead_samples": self.ahead,
            "events": self.events,
        }

    def arrays(self) -> dict[str, Any]:
        return {}

    def close(self) -> None:
        pass


class PlantE5Role:
    """The physics node (module docstring): the PyBullet world, the arms (the in-process stacks'
    bodies, couplings and hold), logs in the layout of :class:`E5Result`."""

    def __init__(self, cfg: E5Config) -> None:
        from da3c_opt.bullet.stack import RobotStack
        from da3c_opt.bullet.world import PyBulletWorld

        self.cfg = cfg
        self.dt = cfg.world.dt
        self.N = int(round(cfg.duration / self.dt))
        self.world = PyBulletWorld(cfg.world)
        try:
            K = len(cfg.robots)
            self.members = [RobotStack(s, cfg, self.world, None, K) for s in cfg.robots]
        except BaseException:
            self.world.close()
            raise
        self.world.robots = [m.pb for m in self.members]
        for m in self.members:
            codec_e5.check_joints(m.model.n, m.spec.label)
            m.attach_log(self.N)
        #: each robot's measured joint positions, one row per slot (what a dead arm does)
        self.q = [np.zeros((self.N, m.model.n)) for m in self.members]
        self.pos = np.zeros((self.N, 3))
        self.vel = np.zeros((self.N, 3))
        self.heard = [False] * K
        self.lost = [False] * K
        self.refused = [False] * K
        self.ages: list[int] = []
        #: plant slot − the slot the applied command was computed for (0: it acts when aimed)
        self.aims: list[int] = []
        self.events: list[dict[str, Any]] = []

    def listen(self, ep: Endpoint) -> None:
        ep.listen("*", codec.TOPIC[codec_e5.COMMAND])
        ep.listen("*", "heartbeat")

    def step(self, ep: Endpoint, k: int) -> None:
        if k >= self.N:
            return
        w, t = self.world, k * self.dt
        obj = w.object_floats()
        for j, m in enumerate(self.members):
            js = m.pb.read_state()
            self.q[j][k] = js[0]
            ep.send(codec_e5.JOINTS, codec_e5.joints_values(t, j, m.F_meas, obj, js), m.spec.label)
        self.pos[k] = (obj.position[0], obj.position[1], obj.yaw)
        self.vel[k] = (obj.velocity[0], obj.velocity[1], obj.omega[2])
        now = time.monotonic()
        rows = [self._actuate(ep, k, t, j, m, now, obj) for j, m in enumerate(self.members)]
        for m in self.members:
            m.couple(k, obj)  # the log's active row is still 0: grasp point from obj
        for m, row in zip(self.members, rows, strict=True):
            if row is not None:
                for name, sl in codec_e5.LOG_FIELDS:
                    m._log[name][k] = row[sl]
                m._log["active"][k] = 1.0
        w._apply_viscous(obj.position, obj.velocity, obj.omega)
        w.step()

    def _actuate(
        self, ep: Endpoint, k: int, t: float, j: int, m: Any, now: float, obj: Any
    ) -> FloatArray | None:
        """Apply robot j's latest command (its log row returned), or hold it: before its
        first command at the start pose, after it is lost switched off (module docstring),
        until a restarted node re-grasps (:meth:`_regrasp`)."""
        cmd = ep.inbox.get(codec_e5.COMMAND, j)
        # on: heard within the heartbeat timeout, and commanding: its command answers a sample
        # at most LOST_SLOTS old (a node that heartbeats but no longer commands is off too)
        alive = cmd is not None and ep.inbox.alive(j, now) and k - int(cmd.values[1]) <= LOST_SLOTS
        if self.lost[j] and alive and int(cmd.values[2]) & codec_e5.REJOINED:  # type: ignore[union-attr]
            self._regrasp(t, j, m, obj)
        if self.lost[j] or (self.heard[j] and not alive):
            if not self.lost[j]:
                self.lost[j] = True
                self.events.append(
                    {"t": t, "kind": "peer_lost", "node": m.spec.label, "by": "plant"}
                )
                m.q_d = m.pb.state().q
                m.switch_off()
            m.hold()
            return None
        if cmd is None or not alive:
            if m.ct is not None:
                m.hold()  # computed torque towards q_d = the start configuration
            else:
                m.pb._position_control(m.q0, np.zeros(m.model.n))
            return None
        self.heard[j] = True
        k_state, flags, a, b = codec_e5.command_parts(cmd.values)
        self.ages.append(k - k_state)
        self.aims.append(k - int(round(cmd.values[0] / self.dt)))
        if flags & codec_e5.POSITION:
            m.pb._position_control(a.copy(), b.copy())
        else:
            m.pb._apply_torques(a.copy())
        return np.array(cmd.values)

    def _regrasp(self, t: float, j: int, m: Any, obj: Any) -> None:
        """A restarted robot j asks to re-grasp: its gripper closes again (the coupling is
        re-attached at the arm's held pose) if its end effector is within
        :func:`regrasp_tolerance` of its grasp point on the object, else the plant refuses,
        once (event ``regrasp_refused`` with the gap; the arm keeps holding)."""
        if self.refused[j]:
            return
        p_ee = np.array(m.pb.ee_point_velocity()[:3])
        gap = float(np.linalg.norm(p_ee - np.array(obj.grasp_point(m._g)[0])))
        ev = {"t": t, "node": m.spec.label, "by": "plant", "gap_m": gap}
        if gap > regrasp_tolerance(self.cfg, m.spec):
            self.refused[j] = True
            self.events.append({**ev, "kind": "regrasp_refused"})
            return
        self.lost[j] = False
        m.active = True
        m.coupling.enabled = True
        self.events.append({**ev, "kind": "peer_rejoined"})

    def counts(self) -> dict[str, Any]:
        return {}

    def arrays(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "position": self.pos,
            "velocity": self.vel,
            "events": np.array(json.dumps(self.events)),
            "command_age_steps": np.array(self.ages, dtype=np.int64),
            "command_aim_error_steps": np.array(self.aims, dtype=np.int64),
        }
        for m, q in zip(self.members, self.q, strict=True):
            out[f"{m.spec.label}_q"] = q
            for name in ROBOT_FIELDS:
                out[f"{m.spec.label}_{name}"] = m._log[name]
        return out

    def close(self) -> None:
        self.world.close()


def regrasp_tolerance(cfg: E5Config, spec: Any) -> float:
    """The largest gap [m] between a released end effector and its grasp point at which the
    gripper may close again: f_max / K, so that the coupling's spring (stiffness K) starts
    with at most the robot's force limit (2 mm for E5: 10 N at 5000 N/m)."""
    return float(spec.f_max) / float(cfg.stiffness)


def command_age(m: Any, dt: float) -> int:
    """The age [slots] a command computed now from the joints message ``m`` will have when it
    acts: 1 (the plant's next slot, timing model) plus the slots elapsed since the plant sent
    ``m`` (its header's send time; one clock per machine). A late node predicts further; a
    plant that runs late sends late and catches up, so its lateness is not counted."""
    return 1 + int(max(0.0, time.time() - m.t_send_ns * 1e-9) // dt)


def linger(ep: Endpoint, t_end: float, most: float = 5.0) -> None:
    """After a robot's last slot: heartbeat while the plant still runs (heard within
    :data:`~da3c_opt.runtime.node.PEER_TIMEOUT`), at most ``most`` s, so that a plant behind
    its clock does not take the robot for lost in its last slots (it applies the robot's last
    command there)."""
    from da3c_opt.runtime.node import HEARTBEAT_STEPS

    end = time.monotonic() + most
    pause = HEARTBEAT_STEPS * 0.002
    while True:
        ep.inbox.poll()
        if time.monotonic() >= end or not ep.inbox.alive(codec.PLANT_ID, time.monotonic()):
            return
        ep.send("heartbeat", (t_end, float(ep.stats.steps), float(ep.stats.deadline_misses)))
        time.sleep(pause)


#: whether robot nodes step their stack on the predicted sample up to the slot their command
#: acts at. Off: each late slot costs one more stack step, so on a 2-core machine a node that
#: runs late predicts further, runs later still and ends 5-10 slots behind (E5 5 s over zenoh,
#: paper law, load 1.6: deadline misses 7-96 %, command age p50 9 slots, all robots faulted at
#: 0.3 s; without it: misses 7-9 %, age p50 2 slots, no fault). The predictor is kept for the
#: deterministic lag study (:mod:`da3c_opt.runtime.lag_e5`), where it costs no time.
NODES_PREDICT = False


def run_e5_node(cfg: Any, transport: Any, start: Any, stop: Any = None) -> Path:
    """:func:`da3c_opt.runtime.child.run_node` for an E5 node (``cfg.experiment == "e5"``):
    build the role, wait for the peers, take the run's start T0 = ``start(endpoint)`` (the
    child's ready/go handshake), run the slots, write the record."""
    from da3c_opt.runtime.node import (
        paced_loop,
        prepare_loop,
        quiet_gc,
        stats_record,
        wait_for_peers,
    )

    e5 = e5_config(cfg.scenario, cfg.duration)
    role: Any = (
        PlantE5Role(e5)
        if cfg.index < 0
        else RobotE5Role(e5, cfg.index, predict=NODES_PREDICT, rejoin=cfg.rejoin)
    )
    try:
        own = codec.PLANT_ID if cfg.index < 0 else cfg.index
        ep = Endpoint(transport, TEAM, cfg.name, own)
        role.listen(ep)
        if not wait_for_peers(ep, cfg.peers, cfg.start_timeout):
            raise Da3cError(
                f"node {cfg.name}: peers not heard within {cfg.start_timeout:g} s "
                f"(endpoint unreachable?)"
            )
        T0 = start(ep)
        ep.inbox.clear_latency()
        dt, N = role.dt, role.N
        # a robot's slots lie half a period after the plant's: the sample of plant slot k is
        # there when robot slot k starts, and its command before plant slot k + 1
        t0 = time.monotonic() + (T0 - time.time()) + (0.5 * dt if cfg.index >= 0 else 0.0)
        k0 = max(0, int(np.ceil((time.monotonic() - t0) / dt)))
        if cfg.index >= 0:
            role.command_age = lambda m: command_age(m, dt)
        prepare_loop(cfg.rt_priority)
        cpu0, wall0 = time.process_time(), time.monotonic()
        with quiet_gc(ep.stats):
            paced_loop(ep, t0, dt, k0, N, lambda k: role.step(ep, k), stop)
        if cfg.index >= 0 and not (stop is not None and stop.is_set()):
            linger(ep, N * dt)
        rec = stats_record(ep, dt)
        rec.update(pid=os.getpid(), k0=k0, cpu_s=time.process_time() - cpu0, **role.counts())
        rec["wall_s"] = time.monotonic() - wall0
        arrays: dict[str, Any] = {"record": np.array(json.dumps(rec)), **role.arrays()}
        path = Path(cfg.out) / f"{cfg.name}-{cfg.incarnation}.npz"
        np.savez(path, **arrays)
        return path
    finally:
        role.close()


__all__ = [
    "LOST_SLOTS",
    "ROBOT_FIELDS",
    "TEAM",
    "command_age",
    "EndpointBus",
    "MeasuredArm",
    "PlantE5Role",
    "RobotE5Role",
    "e5_config",
    "initial_object",
    "linger",
    "regrasp_tolerance",
    "run_e5_node",
]
