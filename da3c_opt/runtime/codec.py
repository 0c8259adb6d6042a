"""The fixed binary layout of the runtime's messages (little-endian ``struct``).

Every message is a 20-byte header followed by a payload of fixed size per kind::

    magic  4s  b"DA3C"
    version B  SCHEMA_VERSION
    kind    B  1 state, 2 force, 3 deficiency, 4 heartbeat, 5 force_arm, 7 force_deficiency,
               8 force_arm_deficiency, 9 arm_states, 16 joint_state, 17 command (E5)
    sender  H  the sender's index in the team (0..K-1; the plant is PLANT_ID)
    seq     I  the sender's sequence number of this kind (wraps at 2**32)
    t_send  q  send time, time.time_ns() of the sender [ns] (wall clock: one clock per machine)
    payload n float64, n = PAYLOAD[kind]

Payloads (float64 each; t is the run time of the sample [s]):

- state (plant → all): t, pose (3) [m, m, rad], ẋ_o (3) [m/s, m/s, rad/s]  — 7
- force (robot → plant): t, F_nominal, F_bar, F_applied, ΔF (2 each) [N], ẋ_o* (3),
  F_max (2) [N], flags (bit 0: deficiency published, bit 1: robot on)  — 15
- deficiency (robot → robots): t, K_fkᵀ ΔF_k (3), ΔF_k (2) (``eqn:modified reference model``)  — 6
- heartbeat (every node): t, steps, deadline misses  — 3
- force_arm (robot with an arm → plant, on the ``force`` topic): the 15 of force, then the
  arm's joint-velocity command q̇ (ARM_JOINTS) [rad/s] and joint torques τ = bias + Jᵀ F_applied
  (ARM_JOINTS) [N m]  — 23
- force_deficiency, force_arm_deficiency (a saturated robot → plant and robots, on the
  ``deficiency`` topic): the robot's one message of its step, the 15 of force (the 23 of
  force_arm), then K_fkᵀ ΔF_k (3) at :data:`MERGED`; its ΔF_k is the force's ΔF field
  (:data:`FORCE_DF`)  — 18, 26
- arm_states (plant → all robots with arms, on the ``state`` topic): the 7 of state, then
  the arm joints q (ARM_JOINTS) [rad] of robot 0, 1, ... K−1, one snapshot of the same slot
  — 7 + ARM_JOINTS K: the one kind whose length varies (K = 1 .. MAX_ROBOTS, told by it)
- joint_state (the PyBullet plant → one robot, on that robot's ``joints`` topic) and command
  (robot → plant, on its ``command`` topic): E5's measured joint state and joint command, joint
  vectors zero-padded to E5_JOINTS (:mod:`da3c_opt.runtime.codec_e5`)  — 24 + 3 E5_JOINTS, 41

:func:`decode` never raises: bytes that are not a message of this schema come back as a
:class:`Rejected` reason (``"short"``, ``"magic"``, ``"version"``, ``"kind"``, ``"length"``,
``"nan"``), which the nodes count and drop.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from math import isfinite
from typing import Any

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError

MAGIC = b"DA3C"
SCHEMA_VERSION = 1
#: sender id of the plant node
PLANT_ID = 0xFFFF
HEADER = struct.Struct("<4sBBHIq")
KINDS = {
    "state": 1,
    "force": 2,
    "deficiency": 3,
    "heartbeat": 4,
    "force_arm": 5,
    "force_deficiency": 7,
    "force_arm_deficiency": 8,
    "arm_states": 9,
    "joint_state": 16,
    "command": 17,
}
KIND_NAMES = {v: k for k, v in KINDS.items()}
#: joints of the arms of the force_arm and arm_states messages (the planar arms of E3)
ARM_JOINTS = 4
#: joints per robot of the joint_state and command messages (the E5 robots have 7, 7 and 9)
E5_JOINTS = 12
#: robots an arm_states message carries at most
MAX_ROBOTS = 64
#: float64 values of each kind's payload (arm_states: of one robot, :func:`payload_size`)
PAYLOAD = {
    "state": 7,
    "force": 15,
    "deficiency": 6,
    "heartbeat": 3,
    "force_arm": 15 + 2 * ARM_JOINTS,
    "force_deficiency": 15 + 3,
    "force_arm_deficiency": 15 + 2 * ARM_JOINTS + 3,
    "arm_states": 7 + ARM_JOINTS,
    "joint_state": 24 + 3 * E5_JOINTS,
    "command": 4 + 2 * E5_JOINTS + 13,
}
#: the kinds of variable length: the floats each robot adds
PER_ROBOT = {"arm_states": ARM_JOINTS}
#: a merged kind: (the force kind it carries, offset of its K_fkᵀ ΔF_k (3))
MERGED = {
    "force_deficiency": ("force", 15),
    "force_arm_deficiency": ("force_arm", 15 + 2 * ARM_JOINTS),
}
#: offset of ΔF_k (2) in the force payload
FORCE_DF = 7
#: the topic each kind is published on
TOPIC = {
    "state": "state",
    "force": "force",
    "deficiency": "deficiency",
    "heartbeat": "heartbeat",
    "force_arm": "force",
    "force_deficiency": "deficiency",
    "force_arm_deficiency": "deficiency",
    "arm_states": "state",
    "joint_state": "joints",
    "command": "command",
}
#: the whole message of each kind (header and payload), precompiled
_WHOLE = {k: struct.Struct(f"<4sBBHIq{n}d") for k, n in PAYLOAD.items()}
#: by kind byte: (name, payload struct, message size)
_BY_CODE = {KINDS[k]: (k, struct.Struct(f"<{n}d"), HEADER.size + 8 * n) for k, n in PAYLOAD.items()}
#: (kind byte, message size) -> payload struct, for every valid size of the variable kinds
_VARIABLE = {
    (KINDS[k], HEADER.size + 8 * (PAYLOAD[k] + per * m)): struct.Struct(f"<{PAYLOAD[k] + per * m}d")
    for k, per in PER_ROBOT.items()
    for m in range(MAX_ROBOTS)
}


def payload_size(kind: str, robots: int = 1) -> int:
    """Floats of a ``kind`` payload (arm_states: carrying ``robots`` arms, 1 .. MAX_ROBOTS)."""
    return PAYLOAD[kind] + PER_ROBOT.get(kind, 0) * (robots - 1)


@dataclass(frozen=True, slots=True)
class Message:
    """A decoded message: kind name, sender index, sequence number, send time [ns], values
    (finite floats, PAYLOAD[kind] of them)."""

    kind: str
    sender: int
    seq: int
    t_send_ns: int
    values: tuple[float, ...]

    @property
    def t(self) -> float:
        """The run time of the sample [s] (first payload value)."""
        return self.values[0]


@dataclass(frozen=True)
class Rejected:
    """Bytes that are not a message of this schema; ``reason`` names the check that failed."""

    reason: str


def deficiency_parts(m: Message) -> tuple[float, tuple[float, ...], tuple[float, ...]]:
    """(t [s], K_fkᵀ ΔF_k (3), ΔF_k (2) [N]) of a deficiency or merged message."""
    v = m.values
    merged = MERGED.get(m.kind)
    if merged is None:
        return v[0], v[1:4], v[4:6]
    o = merged[1]
    return v[0], v[o : o + 3], v[FORCE_DF : FORCE_DF + 2]


class Encoder:
    """The messages of one kind from one sender, with the layout precompiled (the nodes'
    per-step path: the values are the node's own, so only their count is checked, by
    ``struct``)."""

    def __init__(self, kind: str, sender: int) -> None:
        if kind not in KINDS:
            raise InvalidInputError("kind", f"one of {tuple(KINDS)}", kind)
        if isinstance(sender, bool) or not 0 <= int(sender) <= 0xFFFF:
            raise InvalidInputError("sender", "an id in [0, 65535]", sender)
        self.kind, self.n = kind, PAYLOAD[kind]
        self._pack = _WHOLE[kind].pack
        self._head = (MAGIC, SCHEMA_VERSION, KINDS[kind], int(sender))
        self._sized: dict[int, Any] | None = {} if kind in PER_ROBOT else None

    def pack(self, seq: int, t_send_ns: int, values: tuple[float, ...] | list[float]) -> bytes:
        """The bytes of one message with these PAYLOAD[kind] float ``values`` (a variable kind:
        :func:`payload_size` of its robots)."""
        if self._sized is None:
            return self._pack(*self._head, seq & 0xFFFFFFFF, t_send_ns, *values)
        pack = self._sized.get(len(values))
        if pack is None:
            pack = self._sized[len(values)] = struct.Struct(f"<4sBBHIq{len(values)}d").pack
        return pack(*self._head, seq & 0xFFFFFFFF, t_send_ns, *values)


def encode(
    kind: str, sender: int, seq: int, t_send_ns: int, values: FloatArray | list[float]
) -> bytes:
    """The bytes of one message (module docstring); ``values`` has PAYLOAD[kind] floats
    (a variable kind: :func:`payload_size` of 1 .. MAX_ROBOTS robots)."""
    enc = Encoder(kind, sender)
    v = [float(x) for x in values]
    per = PER_ROBOT.get(kind, 0)
    extra = len(v) - enc.n
    if not (extra == 0 or (per and 0 < extra < per * MAX_ROBOTS and extra % per == 0)):
        raise InvalidInputError("values", f"{enc.n} floats for {kind}", len(v))
    return enc.pack(seq, t_send_ns, v)


def decode(data: bytes) -> Message | Rejected:
    """The message in ``data``, or why it is not one (never raises)."""
    if len(data) < HEADER.size:
        return Rejected("short")
    magic, version, kind, sender, seq, t_ns = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        return Rejected("magic")
    if version != SCHEMA_VERSION:
        return Rejected("version")
    entry = _BY_CODE.get(kind)
    if entry is None:
        return Rejected("kind")
    name, body, size = entry
    if len(data) != size:
        sized = _VARIABLE.get((kind, len(data)))
        if sized is None:
            return Rejected("length")
        body = sized
    values = body.unpack_from(data, HEADER.size)
    if not all(map(isfinite, values)):
        return Rejected("nan")
    return Message(name, sender, seq, t_ns, values)


__all__ = [
    "ARM_JOINTS",
    "E5_JOINTS",
    "FORCE_DF",
    "HEADER",
    "KINDS",
    "MAGIC",
    "MAX_ROBOTS",
    "MERGED",
    "PAYLOAD",
    "PER_ROBOT",
    "PLANT_ID",
    "SCHEMA_VERSION",
    "TOPIC",
    "Encoder",
    "Message",
    "Rejected",
    "decode",
    "deficiency_parts",
    "encode",
    "payload_size",
]
