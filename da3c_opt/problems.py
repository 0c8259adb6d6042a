"""Capability problems as TOML files: a robot, its state (q, q̇, q̈) and a task direction.

A problem file describes one instance of the directional capability of ``eq:maximum_force``:

    max α  s.t.  |H(q) q̈ + C(q, q̇) q̇ + G(q) + J(q)ᵀ (α d)| <= tau_max,   α >= 0

(``eqn:dynamics_constraint``, ``eqn:direction_constraint``). :func:`load` reads and validates a
file into a frozen :class:`CapabilityProblem`; :meth:`CapabilityProblem.build` evaluates the robot
model and returns the numbers every backend needs (:class:`CapabilityInputs`).

File format (see ``docs/problems.md``)::

    name = "iiwa14_reach"                 # optional, default: the file stem
    description = "..."                   # optional
    robot = "iiwa14"                      # a built-in robot (da3c_opt.robots.builtin_names()),
                                          # or "erd:<name>" / "pybullet:<path>" (optional
                                          # ee_frame) ...
    # urdf = "my_arm.urdf"                # ... or a URDF (relative to this file) with
    # ee_frame = "tool0"                  #     its end-effector frame
    q = [0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0]       # [rad] / [m], n values
    dq = [...]                            # [rad/s], optional (default 0)
    ddq = [...]                           # [rad/s²], optional (default 0)
    direction = [0.0, 0.0, -1.0]          # task direction, len(rows) values, non-zero
    rows = [0, 1, 2]                      # optional rows of the 6×n J (default robot.task_rows)
    tau_max = [...]                       # optional torque-limit override [N·m], n values
    tau_min = [...]                       # optional lower limits [N·m] (default −tau_max)
    two_sided = false                     # optional (default false: same-sense reading)

Built-in problems ship inside the package (``da3c_opt/data/problems``); the top-level
``problems/`` folder of the repository holds identical user-facing copies.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import Da3cError, ScenarioError, UnknownNameError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: directory of the problem files shipped with the package
DATA_DIR = Path(__file__).resolve().parent / "data" / "problems"

_ALLOWED = {
    "name",
    "description",
    "robot",
    "urdf",
    "ee_frame",
    "q",
    "dq",
    "ddq",
    "direction",
    "rows",
    "tau_max",
    "tau_min",
    "two_sided",
}
#: keys of the robot-and-state part of a problem (shared with the team format)
ROBOT_KEYS = {"robot", "urdf", "ee_frame", "q", "dq", "ddq", "rows", "tau_max", "tau_min"}


@dataclass(frozen=True)
class CapabilityInputs:
    """The numbers of one directional-capability problem, evaluated at the problem's state.

    Attributes:
        J: (m, n) task Jacobian (the problem's rows of the world-aligned 6×n Jacobian).
        tau_max: (n,) torque limits [N·m].
        bias: (n,) dynamics bias H q̈ + C q̇ + G [N·m].
        direction: (m,) task direction as written in the file (not normalised).
        two_sided: whether the force may point against ``direction``.
        tau_min: (n,) lower torque limits [N·m], or ``None`` for −tau_max.
    """

    J: FloatArray
    tau_max: FloatArray
    bias: FloatArray
    direction: FloatArray
    two_sided: bool
    tau_min: FloatArray | None = None


@dataclass(frozen=True)
class CapabilityProblem:
    """One capability problem (a validated problem file).

    Attributes:
        name: problem name.
        robot: built-in robot name, or ``None`` when ``urdf`` is given.
        urdf: path of a URDF file (absolute), or ``None`` for a built-in robot.
        ee_frame: end-effector frame of the URDF robot (``None`` for built-ins).
        q: (n,) joint positions [rad] / [m].
        dq: (n,) joint velocities [rad/s] / [m/s].
        ddq: (n,) joint accelerations [rad/s²] / [m/s²].
        direction: (m,) task direction (non-zero; normalised by the solvers).
        rows: task rows of the 6×n Jacobian, or ``None`` for the robot's default ``task_rows``.
        tau_max: (n,) torque-limit override [N·m], or ``None`` for the robot's own limits.
        two_sided: allow the force against the direction too (default ``False``).
        description: free text.
        tau_min: (n,) lower torque limits [N·m], or ``None`` for −tau_max.
        source: the file the problem was read from (``None`` when built in code).
    """

    name: str
    robot: str | None
    urdf: str | None
    ee_frame: str | None
    q: tuple[float, ...]
    dq: tuple[float, ...]
    ddq: tuple[float, ...]
    direction: tuple[float, ...]
    rows: tuple[int, ...] | None = None
    tau_max: tuple[float, ...] | None = None
    two_sided: bool = False
    description: str = ""
    source: str | None = None
    tau_min: tuple[float, ...] | None = None

    @property
    def robot_label(self) -> str:
        """The built-in robot name or the URDF path, for display."""
        return self.robot if self.robot is not None else str(self.urdf)

    def robot_model(self) -> Any:
        """The :class:`~da3c_opt.robots.RobotModel` of this problem (with the tau_max override)."""
        return _robot_model(self.robot, self.urdf, self.ee_frame, self.tau_max)

    def task_rows(self) -> tuple[int, ...]:
        """The task rows used (the file's ``rows`` or the robot's default)."""
        if self.rows is not None:
            return self.rows
        return tuple(self.robot_model().task_rows)

    def build(self) -> CapabilityInputs:
        """Evaluate the robot at (q, q̇, q̈): J (rows of ``eqn:dynamics_constraint``), limits, bias.

        Raises:
            ScenarioError: the file's vectors do not fit the robot (lengths, rows vs direction).
        """
        robot = self.robot_model()
        where = self.source or self.name
        n = robot.n
        for field_name in ("q", "dq", "ddq"):
            v = getattr(self, field_name)
            if len(v) != n:
                raise ScenarioError(
                    f"{where}: {field_name}",
                    f"{n} values for robot {self.robot_label!r} (n = {n}), got {len(v)}",
                    list(v),
                )
        if self.tau_max is not None and len(self.tau_max) != n:
            raise ScenarioError(
                f"{where}: tau_max", f"{n} values, got {len(self.tau_max)}", list(self.tau_max)
            )
        rows = self.rows if self.rows is not None else tuple(robot.task_rows)
        if len(self.direction) != len(rows):
            raise ScenarioError(
                f"{where}: direction",
                f"{len(rows)} values (one per task row {list(rows)}), got {len(self.direction)}",
                list(self.direction),
            )
        J = robot.task_jacobian(np.asarray(self.q), rows)
        bias = robot.bias_torque(np.asarray(self.q), np.asarray(self.dq), np.asarray(self.ddq))
        return CapabilityInputs(
            J=np.asarray(J, dtype=float),
            tau_max=np.asarray(robot.tau_max, dtype=float).copy(),
            bias=np.asarray(bias, dtype=float),
            direction=np.asarray(self.direction, dtype=float),
            two_sided=self.two_sided,
            tau_min=None if self.tau_min is None else np.asarray(self.tau_min, dtype=float),
        )

    def solve(self, backend: str = "closed_form", solver: str | None = None) -> Any:
        """Directional maximum force (``eq:maximum_force``) of this problem.

        Returns:
            :class:`~da3c_opt.capability.CapabilityResult` (force [N], magnitude [N] ...).
        """
        from da3c_opt.capability import max_force_along

        x = self.build()
        return max_force_along(
            x.J,
            x.tau_max,
            x.direction,
            x.bias,
            backend=backend,
            solver=solver,
            tau_min=x.tau_min,
            two_sided=x.two_sided,
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary of the problem's fields."""
        return {
            "name": self.name,
            "robot": self.robot,
            "urdf": self.urdf,
            "ee_frame": self.ee_frame,
            "q": list(self.q),
            "dq": list(self.dq),
            "ddq": list(self.ddq),
            "direction": list(self.direction),
            "rows": None if self.rows is None else list(self.rows),
            "tau_max": None if self.tau_max is None else list(self.tau_max),
            "tau_min": None if self.tau_min is None else list(self.tau_min),
            "two_sided": self.two_sided,
            "description": self.description,
            "source": self.source,
        }


@cache
def _robot_model(
    robot: str | None, urdf: str | None, ee_frame: str | None, tau_max: tuple[float, ...] | None
) -> Any:
    from da3c_opt.robots import RobotModel
    from da3c_opt.robots import load as load_robot

    if robot is not None:
        model = load_robot(robot, ee_frame) if ":" in robot else load_robot(robot)
    else:
        assert urdf is not None and ee_frame is not None
        model = RobotModel.from_urdf(urdf, ee_frame)
    if tau_max is not None:
        if len(tau_max) != model.n:
            raise ScenarioError("tau_max", f"{model.n} values, got {len(tau_max)}", list(tau_max))
        model = model.with_tau_max(np.asarray(tau_max, dtype=float))
    return model


# ---------------------------------------------------------------------------- parsing helpers
def _numbers(raw: dict[str, Any], key: str, where: str) -> tuple[float, ...]:
    value = raw[key]
    if not isinstance(value, list) or not value:
        raise ScenarioError(f"{where}: {key}", "a non-empty array of numbers", value)
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{where}: {key}[{i}]", "a number", v)
        try:
            x = float(v)
        except OverflowError:  # a TOML integer beyond the float range
            raise ScenarioError(
                f"{where}: {key}[{i}]", "a number within the float range", v
            ) from None
        if not math.isfinite(x):
            raise ScenarioError(f"{where}: {key}[{i}]", "a finite number", v)
        out.append(x)
    return tuple(out)


def _string(raw: dict[str, Any], key: str, where: str) -> str:
    value = raw[key]
    if not isinstance(value, str) or not value.strip():
        raise ScenarioError(f"{where}: {key}", "a non-empty string", value)
    return value


@dataclass(frozen=True)
class RobotState:
    """The robot-and-state part of a problem table (see :func:`parse_robot_state`)."""

    robot: str | None
    urdf: str | None
    ee_frame: str | None
    model: Any
    q: tuple[float, ...]
    dq: tuple[float, ...]
    ddq: tuple[float, ...]
    rows: tuple[int, ...] | None
    tau_max: tuple[float, ...] | None
    tau_min: tuple[float, ...] | None


def _parse_robot(
    raw: dict[str, Any], where: str, base_dir: Path | None
) -> tuple[str | None, str | None, str | None]:
    if ("robot" in raw) == ("urdf" in raw):
        raise ScenarioError(
            f"{where}: robot", "exactly one of 'robot' (a built-in name) or 'urdf' (a file)", None
        )
    if "robot" in raw:
        from da3c_opt.robots import builtin_names

        robot = _string(raw, "robot", where)
        if robot.startswith(("erd:", "pybullet:")):  # an installed collection's URDF
            frame = _string(raw, "ee_frame", where) if "ee_frame" in raw else None
            return robot, None, frame
        if robot not in builtin_names():
            raise UnknownNameError(f"{where}: robot", robot, builtin_names())
        if "ee_frame" in raw:
            raise ScenarioError(
                f"{where}: ee_frame", "no ee_frame for a built-in robot (only with 'urdf')", None
            )
        return robot, None, None
    urdf_s = _string(raw, "urdf", where)
    if "ee_frame" not in raw:
        raise ScenarioError(f"{where}: ee_frame", "an end-effector frame with 'urdf'", None)
    ee_frame = _string(raw, "ee_frame", where)
    p = Path(urdf_s).expanduser()
    if not p.is_absolute():
        p = (base_dir or Path.cwd()) / p
    if not p.is_file():
        raise ScenarioError(f"{where}: urdf", f"an existing URDF file, got {str(p)!r}", urdf_s)
    return None, str(p.resolve()), ee_frame


def _parse_rows(raw: dict[str, Any], where: str) -> tuple[int, ...] | None:
    if "rows" not in raw:
        return None
    r = raw["rows"]
    if (
        not isinstance(r, list)
        or not r
        or any(isinstance(i, bool) or not isinstance(i, int) for i in r)
    ):
        raise ScenarioError(f"{where}: rows", "a non-empty array of integers in 0..5", r)
    if len(set(r)) != len(r) or any(i < 0 or i > 5 for i in r):
        raise ScenarioError(f"{where}: rows", "distinct row indices in 0..5", r)
    return tuple(int(i) for i in r)


def parse_robot_state(
    raw: dict[str, Any], where: str = "<problem>", base_dir: Path | None = None
) -> RobotState:
    """Validate the robot and state keys (:data:`ROBOT_KEYS`) of a problem table.

    Raises:
        ScenarioError: missing or malformed keys, lengths that do not fit the robot.
        UnknownNameError: an unknown built-in robot.
    """
    if "q" not in raw:
        raise ScenarioError(f"{where}: q", "this required key to be present", None)
    robot, urdf, ee_frame = _parse_robot(raw, where, base_dir)
    # the robot decides n: load it first, so that lengths are checked against it
    try:
        model = _robot_model(robot, urdf, ee_frame, None)
    except UnknownNameError as exc:
        raise UnknownNameError(f"{where}: {exc.argument}", str(exc.value), exc.known) from None
    except Da3cError as exc:
        field = "robot" if robot else "urdf"
        raise ScenarioError(f"{where}: {field}", f"a loadable robot ({exc})") from None
    n = int(model.n)
    label = robot if robot is not None else str(urdf)

    def vector(key: str, default: float | None = None) -> tuple[float, ...] | None:
        if key not in raw:
            return None if default is None else (default,) * n
        v = _numbers(raw, key, where)
        if len(v) != n:
            raise ScenarioError(
                f"{where}: {key}", f"{n} values for robot {label!r} (n = {n}), got {len(v)}", v
            )
        return v

    tau_max = vector("tau_max")
    if tau_max is not None and any(t <= 0 for t in tau_max):
        raise ScenarioError(f"{where}: tau_max", "strictly positive limits [N·m]", tau_max)
    tau_min = vector("tau_min")
    if tau_min is not None:
        hi = tau_max if tau_max is not None else tuple(float(t) for t in model.tau_max)
        if any(lo >= h for lo, h in zip(tau_min, hi, strict=True)):
            raise ScenarioError(f"{where}: tau_min", "tau_min < tau_max on every joint", tau_min)
    q, dq, ddq = vector("q"), vector("dq", 0.0), vector("ddq", 0.0)
    assert q is not None and dq is not None and ddq is not None
    return RobotState(
        robot, urdf, ee_frame, model, q, dq, ddq, _parse_rows(raw, where), tau_max, tau_min
    )


def parse(
    raw: dict[str, Any], where: str = "<problem>", base_dir: Path | None = None
) -> CapabilityProblem:
    """Validate a parsed TOML table into a :class:`CapabilityProblem`.

    Args:
        raw: the table (as returned by ``tomllib``).
        where: file name used in error messages.
        base_dir: directory relative ``urdf`` paths are resolved against (default: cwd).

    Raises:
        ScenarioError: unknown or missing keys, wrong types, wrong lengths (message names the
            file and the field).
        UnknownNameError: an unknown built-in robot.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(where, "a TOML table", raw)
    unknown = sorted(set(raw) - _ALLOWED)
    if unknown:
        raise ScenarioError(
            f"{where}: {unknown[0]}", f"a known key (one of {sorted(_ALLOWED)})", unknown[0]
        )
    for key in ("q", "direction"):
        if key not in raw:
            raise ScenarioError(f"{where}: {key}", "this required key to be present", None)
    st = parse_robot_state(raw, where, base_dir)
    direction = _numbers(raw, "direction", where)
    if math.sqrt(sum(x * x for x in direction)) <= 1e-12:
        raise ScenarioError(f"{where}: direction", "a non-zero direction", list(direction))
    rows = st.rows if st.rows is not None else tuple(st.model.task_rows)
    if len(direction) != len(rows):
        which = (
            "one per row of 'rows'"
            if st.rows is not None
            else (f"the robot's task rows {list(rows)}")
        )
        raise ScenarioError(
            f"{where}: direction",
            f"{len(rows)} values ({which}), got {len(direction)}",
            list(direction),
        )
    two_sided = raw.get("two_sided", False)
    if not isinstance(two_sided, bool):
        raise ScenarioError(f"{where}: two_sided", "true or false", two_sided)
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{where}: description", "a string", description)
    default_name = Path(where).stem if where.endswith(".toml") else where
    name = _string(raw, "name", where) if "name" in raw else default_name
    return CapabilityProblem(
        name=name,
        robot=st.robot,
        urdf=st.urdf,
        ee_frame=st.ee_frame,
        q=st.q,
        dq=st.dq,
        ddq=st.ddq,
        direction=direction,
        rows=st.rows,
        tau_max=st.tau_max,
        two_sided=two_sided,
        description=description,
        source=where,
        tau_min=st.tau_min,
    )


def load(source: str | Path) -> CapabilityProblem:
    """Read a problem: a path to a TOML file, or the name of a built-in problem.

    A string that names an existing file, ends with ``.toml`` or contains a path separator is
    read as a path; any other string is looked up among :func:`builtin_problems`.

    Raises:
        ScenarioError: the file is missing, is not valid TOML, or is malformed (the message
            names the file and the field).
        UnknownNameError: an unknown built-in problem or robot name.
    """
    if isinstance(source, str) and not _looks_like_path(source):
        names = builtin_problems()
        if source not in names:
            raise UnknownNameError("problem", source, names)
        path = DATA_DIR / f"{source}.toml"
    elif isinstance(source, (str, Path)):
        path = Path(source).expanduser()
    else:
        raise ScenarioError("problem", "a file path or a built-in problem name", source)
    where = str(path)
    if not path.is_file():
        raise ScenarioError(where, "an existing problem file", where)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ScenarioError(where, f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(where, f"a readable UTF-8 text file ({exc})") from None
    return parse(raw, where=where, base_dir=path.resolve().parent)


def _looks_like_path(s: str) -> bool:
    return s.endswith(".toml") or "/" in s or "\\" in s or Path(s).is_file()


def builtin_problems() -> list[str]:
    """Names of the problems shipped with the package (sorted)."""
    return sorted(p.stem for p in DATA_DIR.glob("*.toml"))


def builtin_problem_path(name: str) -> Path:
    """Path of the shipped file of built-in problem ``name``."""
    if name not in builtin_problems():
        raise UnknownNameError("problem", name, builtin_problems())
    return DATA_DIR / f"{name}.toml"


__all__ = [
    "DATA_DIR",
    "CapabilityInputs",
    "CapabilityProblem",
    "builtin_problem_path",
    "builtin_problems",
    "ROBOT_KEYS",
    "RobotState",
    "load",
    "parse",
    "parse_robot_state",
]
