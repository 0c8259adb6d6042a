"""Robots from installed URDF collections: ``erd:<name>`` and ``pybullet:<path>``.

- ``erd:<name>``: a URDF of example-robot-data (6.x installs no Python module; its files live
  under ``<prefix>/share/example-robot-data/robots/<robot>_description/{robots,urdf}/``, the cmeel
  prefix of the environment). ``<name>`` is the file stem (``erd:kinova``, ``erd:ur5_robot``,
  ``erd:panda``) or ``<description>/<stem>`` when a stem is ambiguous.
- ``pybullet:<path>``: a URDF inside ``pybullet_data.getDataPath()``
  (``pybullet:kuka_iiwa/model.urdf``); paths that leave that directory are refused.

Only the URDF text is read (pinocchio parses it); meshes are not needed.
The end-effector frame defaults to :func:`default_ee_frame`.
"""

from __future__ import annotations

import difflib
import sys
from functools import cache
from pathlib import Path
from typing import Any

from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.robots.model import RobotModel


def erd_root() -> Path | None:
    """``share/example-robot-data/robots`` of the environment, or ``None`` when not installed."""
    for base in [Path(sys.prefix), *(Path(p) for p in sys.path if p)]:
        for cand in (
            base / "share" / "example-robot-data" / "robots",
            base / "cmeel.prefix" / "share" / "example-robot-data" / "robots",
        ):
            if cand.is_dir():
                return cand
    return None


@cache
def erd_urdfs() -> dict[str, Path]:
    """Every example-robot-data URDF by name: its stem, and ``<description>/<stem>``."""
    root = erd_root()
    out: dict[str, Path] = {}
    if root is None:
        return out
    stems: dict[str, list[Path]] = {}
    for f in sorted(root.glob("*/*/*.urdf")):
        out[f"{f.parent.parent.name}/{f.stem}"] = f
        stems.setdefault(f.stem, []).append(f)
    for stem, files in stems.items():
        if len(files) == 1:
            out[stem] = files[0]
    return out


def erd_path(name: str) -> Path:
    """The URDF file of ``erd:<name>``.

    Raises:
        UnknownNameError: not installed, or no such URDF (the closest names are listed first).
    """
    files = erd_urdfs()
    if name not in files:
        close = difflib.get_close_matches(name, list(files), n=8, cutoff=0.3)
        raise UnknownNameError("robot", f"erd:{name}", close or sorted(files))
    return files[name]


def pybullet_path(rel: str) -> Path:
    """The URDF ``rel`` inside pybullet_data (never outside it).

    Raises:
        InvalidInputError: pybullet_data missing, a path leaving its directory, or no such file.
    """
    try:
        import pybullet_data
    except ImportError:  # pragma: no cover - pybullet is a dependency
        raise InvalidInputError("robot", "pybullet_data installed for 'pybullet:' robots") from None
    root = Path(pybullet_data.getDataPath()).resolve()
    p = (root / rel).resolve()
    if not p.is_relative_to(root) or p.suffix != ".urdf":
        raise InvalidInputError("robot", f"a .urdf path inside pybullet_data, got {rel!r}", rel)
    if not p.is_file():
        known = sorted(str(f.relative_to(root)) for f in root.rglob("*.urdf"))
        close = difflib.get_close_matches(rel, known, n=8, cutoff=0.3)
        raise UnknownNameError("robot", f"pybullet:{rel}", close or known)
    return p


#: frame-name endings taken as the end effector, in order of preference
EE_HINTS = ("end_effector", "_tcp", "tool0", "_ee", "link_eef")


def default_ee_frame(model: Any) -> str:
    """The end-effector frame: the first frame whose name ends with one of :data:`EE_HINTS`,
    else the last-defined frame on the deepest joint of the tree (a serial arm's last link)."""
    import pinocchio as pin

    # link (body) frames first: a joint frame of the same name ending sits at the same place
    frames = sorted(model.frames, key=lambda f: f.type != pin.FrameType.BODY)
    names_all = [str(f.name) for f in frames]
    for hint in EE_HINTS:
        hits = [n for n in names_all if n.endswith(hint)]
        if hits:
            return hits[0]
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    best = max(depth)
    names = [str(f.name) for f in model.frames if depth[f.parentJoint] == best]
    return names[-1] if names else str(model.frames[len(model.frames) - 1].name)


def load_external(
    spec: str, ee_frame: str | None = None, tau_max: Any = None, base: Any = None
) -> RobotModel:
    """A robot from ``erd:<name>`` or ``pybullet:<path>`` (module doc); ``base``: chosen base
    joints (:meth:`RobotModel.from_urdf`).

    Raises:
        UnknownNameError, InvalidInputError (e.g. URDF effort limits that are not positive:
        pass ``tau_max``).
    """
    kind, _, rest = spec.partition(":")
    path = erd_path(rest) if kind == "erd" else pybullet_path(rest)
    if ee_frame is None:
        import pinocchio as pin

        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises bare RuntimeError / ValueError
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InvalidInputError("urdf", f"a URDF that pinocchio can load ({msg})") from None
        ee_frame = default_ee_frame(model)
    return RobotModel.from_urdf(path, ee_frame, tau_max, name=spec, base=base)


__all__ = [
    "default_ee_frame",
    "erd_path",
    "erd_root",
    "erd_urdfs",
    "load_external",
    "pybullet_path",
]
