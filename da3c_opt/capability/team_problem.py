"""Team capability problems as TOML files: several robots grasping one object.

Format (see ``docs/team_capability.md``)::

    name = "three_planar_arms"            # optional, default: the file stem
    description = "..."                   # optional
    planar = true                         # (fx, fy, mz); false: (fx, fy, fz, mx, my, mz)
    direction = [1.0, 0.0, 0.0]           # object-wrench direction, 3 (planar) or 6 values
    object_position = [0.0, 0.0]          # optional: object centre [m] (for grasps from the bases)

    [[robot]]                             # one table per robot: the keys of a capability problem
    robot = "planar4_a"                   #   (robot | urdf + ee_frame, q, dq, ddq, rows,
    q = [0.9, -0.9, -0.7, -0.6]           #    tau_max, tau_min) ...
    grasp = [0.1, 0.0]                    # ... and r_k: object centre -> grasp point [m] (world),
    # base = [0.5, -0.3]                  #     or the robot's base position [m] (world): then
                                          #     r_k = base + ee_position(q) − object_position

Planar robots use task rows x, y (force (2,), G_k (3, 2)); spatial ones x, y, z (G_k (6, 3)) or
all six rows (a wrench, G_k (6, 6)) — ``grasp_wrench_map``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import ScenarioError
from da3c_opt.problems import ROBOT_KEYS, RobotState, _numbers, _string, parse_robot_state

_TOP = {"name", "description", "planar", "direction", "object_position", "robot"}
_MEMBER = ROBOT_KEYS | {"grasp", "base"}


@dataclass(frozen=True)
class TeamProblem:
    """A validated team problem.

    Attributes:
        name, description, source: as in the file.
        planar: planar (d = 3) or spatial (d = 6) object wrench.
        direction: (d,) object-wrench direction.
        members: per robot, its :class:`~da3c_opt.problems.RobotState` and grasp vector r_k [m].
    """

    name: str
    description: str
    source: str | None
    planar: bool
    direction: tuple[float, ...]
    members: tuple[tuple[RobotState, tuple[float, ...]], ...]

    def build(self) -> list[tuple[Any, FloatArray]]:
        """The (force polytope, G_k) pairs of :func:`~da3c_opt.capability.team.team_members`."""
        from da3c_opt.control.object_model import grasp_wrench_map
        from da3c_opt.geometry import force_polytope

        out = []
        for st, r in self.members:
            model = st.model if st.tau_max is None else st.model.with_tau_max(st.tau_max)
            rows = st.rows if st.rows is not None else model.task_rows
            J = model.task_jacobian(np.asarray(st.q), rows)
            bias = model.bias_torque(np.asarray(st.q), np.asarray(st.dq), np.asarray(st.ddq))
            P = force_polytope(J, model.tau_max, bias, st.tau_min)
            G = grasp_wrench_map(np.asarray(r), self.planar, wrench=len(rows) == 6)
            out.append((P, G))
        return out


def _grasp(
    raw: dict[str, Any], st: RobotState, planar: bool, obj: tuple[float, ...] | None, where: str
) -> tuple[float, ...]:
    k = 2 if planar else 3
    rows = st.rows if st.rows is not None else st.model.task_rows
    want = (2,) if planar else (3, 6)
    if len(rows) not in want:
        raise ScenarioError(
            f"{where}: rows",
            f"{' or '.join(map(str, want))} task rows for a "
            f"{'planar' if planar else 'spatial'} team, got {len(rows)}",
            list(rows),
        )
    if ("grasp" in raw) == ("base" in raw):
        raise ScenarioError(f"{where}: grasp", "exactly one of 'grasp' or 'base'", None)
    if "grasp" in raw:
        g = _numbers(raw, "grasp", where)
        if len(g) != k:
            raise ScenarioError(f"{where}: grasp", f"{k} values, got {len(g)}", list(g))
        return g
    base = _numbers(raw, "base", where)
    if len(base) != k:
        raise ScenarioError(f"{where}: base", f"{k} values, got {len(base)}", list(base))
    if obj is None:
        raise ScenarioError(f"{where}: base", "a top-level object_position with 'base'", None)
    ee = st.model.ee_position(np.asarray(st.q))[:k]
    return tuple(float(b + e - o) for b, e, o in zip(base, ee, obj, strict=True))


def parse_team(
    raw: dict[str, Any], where: str = "<team>", base_dir: Path | None = None
) -> TeamProblem:
    """Validate a parsed TOML table into a :class:`TeamProblem` (messages name file and field).

    Raises:
        ScenarioError, UnknownNameError.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(where, "a TOML table", raw)
    unknown = sorted(set(raw) - _TOP)
    if unknown:
        raise ScenarioError(f"{where}: {unknown[0]}", f"a known key (one of {sorted(_TOP)})")
    planar = raw.get("planar", True)
    if not isinstance(planar, bool):
        raise ScenarioError(f"{where}: planar", "true or false", planar)
    if "direction" not in raw:
        raise ScenarioError(f"{where}: direction", "this required key to be present")
    direction = _numbers(raw, "direction", where)
    d = 3 if planar else 6
    if len(direction) != d or math.sqrt(sum(x * x for x in direction)) <= 1e-12:
        raise ScenarioError(f"{where}: direction", f"{d} values, not all zero", list(direction))
    obj = None
    if "object_position" in raw:
        obj = _numbers(raw, "object_position", where)
        if len(obj) != (2 if planar else 3):
            raise ScenarioError(f"{where}: object_position", f"{2 if planar else 3} values")
    robots = raw.get("robot")
    if not isinstance(robots, list) or not robots or not all(isinstance(r, dict) for r in robots):
        raise ScenarioError(f"{where}: robot", "one or more [[robot]] tables")
    members = []
    for i, r in enumerate(robots):
        w = f"{where}: robot[{i}]"
        bad = sorted(set(r) - _MEMBER)
        if bad:
            raise ScenarioError(f"{w}.{bad[0]}", f"a known key (one of {sorted(_MEMBER)})")
        st = parse_robot_state(r, w, base_dir)
        members.append((st, _grasp(r, st, planar, obj, w)))
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{where}: description", "a string", description)
    default = Path(where).stem if where.endswith(".toml") else where
    name = _string(raw, "name", where) if "name" in raw else default
    return TeamProblem(name, description, where, planar, direction, tuple(members))


def load_team(path: str | Path) -> TeamProblem:
    """Read a team problem file.

    Raises:
        ScenarioError: missing, unreadable, not TOML, or malformed (file and field named).
    """
    from da3c_opt.problems import tomllib

    p = Path(path).expanduser()
    if not p.is_file():
        raise ScenarioError(str(p), "an existing team problem file", str(p))
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(p), f"a readable UTF-8 text file ({exc})") from None
    return parse_team(raw, str(p), p.resolve().parent)


__all__ = ["TeamProblem", "load_team", "parse_team"]
