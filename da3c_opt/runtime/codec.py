"""The fixed binary layout of the runtime's messages (little-endian ``struct``).

Every message is a 20-byte header followed by a payload of fixed size per kind::

    magic  4s  b"DA3C"
    version B  SCHEMA_VERSION
    kind    B  1 state, 2 force, 3 deficiency, 4 heartbeat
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

:func:`decode` never raises: bytes that are not a message of this schema come back as a
:class:`Rejected` reason (``"short"``, ``"magic"``, ``"version"``, ``"kind"``, ``"length"``,
``"nan"``), which the nodes count and drop.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError

MAGIC = b"DA3C"
SCHEMA_VERSION = 1
#: sender id of the plant node
PLANT_ID = 0xFFFF
HEADER = struct.Struct("<4sBBHIq")
KINDS = {"state": 1, "force": 2, "deficiency": 3, "heartbeat": 4}
KIND_NAMES = {v: k for k, v in KINDS.items()}
#: float64 values of each kind's payload
PAYLOAD = {"state": 7, "force": 15, "deficiency": 6, "heartbeat": 3}
_BODY = {k: struct.Struct(f"<{n}d") for k, n in PAYLOAD.items()}


@dataclass(frozen=True)
class Message:
    """A decoded message: kind name, sender index, sequence number, send time [ns], values."""

    kind: str
    sender: int
    seq: int
    t_send_ns: int
    values: FloatArray

    @property
    def t(self) -> float:
        """The run time of the sample [s] (first payload value)."""
        return float(self.values[0])


@dataclass(frozen=True)
class Rejected:
    """Bytes that are not a message of this schema; ``reason`` names the check that failed."""

    reason: str


def register_kind(name: str, code: int, n: int) -> None:
    """Add a message kind: an experiment's extension of the layout (the same header and schema
    version, a new ``kind`` code, a fixed payload of ``n`` float64). Registering the same kind
    again is a no-op; a name or code already used otherwise raises InvalidInputError."""
    if KINDS.get(name) == code and PAYLOAD.get(name) == n:
        return
    if name in KINDS or code in KIND_NAMES or not 0 < code < 256:
        raise InvalidInputError("kind", "a new kind name and a free code in [1, 255]", (name, code))
    if not 1 <= n <= 255:
        raise InvalidInputError("n", "a payload of 1 to 255 float64", n)
    KINDS[name], KIND_NAMES[code], PAYLOAD[name] = code, name, n
    _BODY[name] = struct.Struct(f"<{n}d")


def encode(
    kind: str, sender: int, seq: int, t_send_ns: int, values: FloatArray | list[float]
) -> bytes:
    """The bytes of one message (module docstring); ``values`` has PAYLOAD[kind] floats."""
    if kind not in KINDS:
        raise InvalidInputError("kind", f"one of {tuple(KINDS)}", kind)
    if not 0 <= int(sender) <= 0xFFFF:
        raise InvalidInputError("sender", "an id in [0, 65535]", sender)
    body = _BODY[kind]
    v = [float(x) for x in values]
    if len(v) != PAYLOAD[kind]:
        raise InvalidInputError("values", f"{PAYLOAD[kind]} floats for {kind}", len(v))
    head = HEADER.pack(MAGIC, SCHEMA_VERSION, KINDS[kind], sender, seq & 0xFFFFFFFF, t_send_ns)
    return head + body.pack(*v)


def decode(data: bytes) -> Message | Rejected:
    """The message in ``data``, or why it is not one (never raises)."""
    if len(data) < HEADER.size:
        return Rejected("short")
    magic, version, kind, sender, seq, t_ns = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        return Rejected("magic")
    if version != SCHEMA_VERSION:
        return Rejected("version")
    name = KIND_NAMES.get(kind)
    if name is None:
        return Rejected("kind")
    body = _BODY[name]
    if len(data) != HEADER.size + body.size:
        return Rejected("length")
    values = np.array(body.unpack_from(data, HEADER.size))
    if not np.isfinite(values).all():
        return Rejected("nan")
    return Message(name, int(sender), int(seq), int(t_ns), values)


__all__ = [
    "HEADER",
    "KINDS",
    "MAGIC",
    "PAYLOAD",
    "PLANT_ID",
    "SCHEMA_VERSION",
    "Message",
    "Rejected",
    "decode",
    "encode",
    "register_kind",
]
