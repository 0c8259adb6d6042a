"""The payloads of the E5 kinds of the runtime's message layout (:mod:`da3c_opt.runtime.codec`):
the PyBullet team's joint state (plant → robot) and joint command (robot → plant).

Same 20-byte header and schema version as every message; two kind codes, each with a fixed
payload of float64 (joint vectors zero-padded to :data:`NMAX` joints)::

    joint_state (16, plant → one robot, key da3c/<team>/<robot>/joints)   24 + 3 NMAX = 60 floats
        t, robot index j, n, F_meas (3) [N], object position (3) [m], rotation (9, row-major),
        velocity (3) [m/s], ω (3) [rad/s], q (NMAX) [rad | m], q̇ (NMAX), τ_applied (NMAX) [N·m]
    command     (17, robot → plant, key da3c/<team>/<robot>/command)  4 + 2 NMAX + 13 = 41 floats
        t, slot of the joints message it answers, flags, n, a (NMAX), b (NMAX),
        F_desired (2), F_nominal (2), F_kmax (2), ΔF (2) [N], torque ratio, ẋ_o* (3),
        joint error

``flags``: bit 0 a deficiency message was published, bit 1 the robot is on, bit 2 position mode,
bit 3 the robot's node was restarted (it asks to re-grasp).
``a``, ``b``: τ (torque mode; b unused) or q_cmd, q̇_cmd (position mode, the admittance robot).
The rest of the command is the robot's log row of that step (what ``da3c demo`` logs per
robot), so the plant, which logs every step, holds the whole run.

The ``joints`` topic carries the plant's snapshot for the key's robot alone (E3's plant sends
one ``arm_states`` snapshot of the whole team on ``plant/state`` instead); the kind tells the
payload.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError
from da3c_opt.runtime import codec

#: joints per robot the layout carries (the E5 robots have 7, 7 and 9)
NMAX = codec.E5_JOINTS
JOINTS, COMMAND = "joint_state", "command"

#: flags of the command
SENT, ON, POSITION, REJOINED = 1, 2, 4, 8


@dataclass(frozen=True)
class JointsMsg:
    """A decoded joints message (module docstring); tuples of floats, arrays of (n,)."""

    t: float
    index: int
    F_meas: FloatArray
    position: tuple[float, ...]
    rotation: tuple[float, ...]
    velocity: tuple[float, ...]
    omega: tuple[float, ...]
    q: FloatArray
    dq: FloatArray
    tau: FloatArray


def _pad(v: FloatArray) -> list[float]:
    return [*v.tolist(), *([0.0] * (NMAX - v.size))]


def check_joints(n: int, label: str) -> None:
    """Refuse a robot with more joints than the layout carries (InvalidInputError)."""
    if n > NMAX:
        raise InvalidInputError("robots", f"robots of at most {NMAX} joints ({label} has {n})", n)


def joints_values(
    t: float, j: int, F_meas: FloatArray, obj: Any, js: tuple[FloatArray, FloatArray, FloatArray]
) -> list[float]:
    """The payload of robot j's joints message: time t [s], the measured coupling force
    F_meas (3,), the object's :class:`~da3c_opt.bullet.world.ObjectFloats` ``obj`` and the
    joint state ``js`` = (q, q̇, τ_applied), each (n,)."""
    q, dq, tau = js
    return [
        t,
        float(j),
        float(q.size),
        *F_meas.tolist(),
        *obj.position,
        *obj.rotation,
        *obj.velocity,
        *obj.omega,
        *_pad(q),
        *_pad(dq),
        *_pad(tau),
    ]


def parse_joints(v: tuple[float, ...]) -> JointsMsg:
    """A joint_state payload (module docstring, the decoded message's values) back into its
    fields."""
    n = int(v[2])
    b = 24
    return JointsMsg(
        t=v[0],
        index=int(v[1]),
        F_meas=np.array(v[3:6]),
        position=v[6:9],
        rotation=v[9:18],
        velocity=v[18:21],
        omega=v[21:24],
        q=np.array(v[b : b + n]),
        dq=np.array(v[b + NMAX : b + NMAX + n]),
        tau=np.array(v[b + 2 * NMAX : b + 2 * NMAX + n]),
    )


#: slices of the command payload after a, b
_LOG = 4 + 2 * NMAX
LOG_FIELDS = (
    ("F_desired", slice(_LOG, _LOG + 2)),
    ("F_nominal", slice(_LOG + 2, _LOG + 4)),
    ("F_kmax", slice(_LOG + 4, _LOG + 6)),
    ("deficiency", slice(_LOG + 6, _LOG + 8)),
    ("torque_ratio", _LOG + 8),
    ("xdot_ref", slice(_LOG + 9, _LOG + 12)),
    ("joint_error", _LOG + 12),
)


def command_values(
    t: float, k_state: int, flags: int, a: FloatArray, b: FloatArray | None, log: dict[str, Any]
) -> list[float]:
    """The payload of a command (module docstring); ``log``: the robot's log row {field:
    value} of :data:`LOG_FIELDS`."""
    bb = np.zeros(a.size) if b is None else b
    out = [t, float(k_state), float(flags), float(a.size), *_pad(a), *_pad(bb)]
    for name, _ in LOG_FIELDS:
        x = np.atleast_1d(np.asarray(log[name], dtype=float))
        out.extend(x.tolist())
    return out


def command_parts(v: tuple[float, ...]) -> tuple[int, int, FloatArray, FloatArray]:
    """(slot answered, flags, a (n,), b (n,)) of a command payload (the decoded values)."""
    n = int(v[3])
    return int(v[1]), int(v[2]), np.array(v[4 : 4 + n]), np.array(v[4 + NMAX : 4 + NMAX + n])


__all__ = [
    "COMMAND",
    "JOINTS",
    "LOG_FIELDS",
    "NMAX",
    "ON",
    "POSITION",
    "REJOINED",
    "SENT",
    "JointsMsg",
    "check_joints",
    "command_parts",
    "command_values",
    "joints_values",
    "parse_joints",
]
