"""Built-in robots: ``load(name)``.

- ``planar4_a`` / ``planar4_b`` / ``planar4_c``: 4-DOF planar arms
  (:func:`da3c_opt.robots.planar.planar_arm`), τmax 0.8 / 0.6 / 0.6 N·m on every joint
  (paper Sec. V-A-1).
- ``iiwa14``: pybullet_data ``kuka_iiwa/model.urdf``; τmax 320, 320, 176, 176, 110, 40, 40 N·m
  (LBR iiwa 14 R820 datasheet; the file's 300 N·m is a placeholder), datasheet velocity limits.
- ``panda``: ``robots/urdf/panda_arm.urdf`` (example-robot-data inertias, no fingers);
  τmax 87 ×4, 12 ×3 N·m.
- ``mobile_manipulator``: ``robots/urdf/mobile_manipulator.urdf``; τmax 400, 400, 200 (base x, y
  [N], yaw [N·m]), 150 ×3, 28 ×3 N·m.

Planar arms (our choice, the paper gives no numbers): link lengths 0.3, 0.25, 0.2, 0.15 m,
masses 0.4, 0.3, 0.2, 0.1 kg (uniform rods), joint range ±π, home configuration
(0.9, -0.9, -0.7, -0.6) rad (:data:`PLANAR4_HOME`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import UnknownNameError
from da3c_opt.robots.model import RobotModel
from da3c_opt.robots.planar import planar_arm

URDF_DIR = Path(__file__).resolve().parent / "urdf"

PLANAR4_LENGTHS = (0.3, 0.25, 0.2, 0.15)  # [m]
PLANAR4_MASSES = (0.4, 0.3, 0.2, 0.1)  # [kg]
PLANAR4_HOME = (0.9, -0.9, -0.7, -0.6)  # [rad] elbow-bent, well away from singularity
PLANAR4_TAU = {"planar4_a": 0.8, "planar4_b": 0.6, "planar4_c": 0.6}  # [N·m] every joint

IIWA14_TAU = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)  # [N·m] LBR iiwa 14 R820 datasheet
IIWA14_VMAX = tuple(np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]))  # [rad/s]
IIWA14_HOME = (0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0)  # [rad]
PANDA_TAU = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # [N·m]
PANDA_HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)  # [rad]
MOBILE_HOME = (0.0, 0.0, 0.0, 0.0, -0.8, 1.6, -0.8, -1.5708, 0.0)  # [m, m, rad, rad ...]


def iiwa_urdf_path() -> Path:
    """Path of pybullet_data's ``kuka_iiwa/model.urdf`` (kinematics and inertias of the iiwa)."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"


def panda_urdf_path() -> Path:
    """Path of the package's Panda arm URDF (example-robot-data inertias, no fingers)."""
    return URDF_DIR / "panda_arm.urdf"


def mobile_manipulator_urdf_path() -> Path:
    """Path of the package's mobile manipulator URDF."""
    return URDF_DIR / "mobile_manipulator.urdf"


def _planar(name: str) -> Callable[[], RobotModel]:
    def build() -> RobotModel:
        tau = PLANAR4_TAU[name]
        return planar_arm(
            PLANAR4_LENGTHS, PLANAR4_MASSES, [tau] * 4, name=name, q_home=PLANAR4_HOME
        )

    return build


def _iiwa14() -> RobotModel:
    return RobotModel.from_urdf(
        iiwa_urdf_path(),
        "lbr_iiwa_link_7",
        IIWA14_TAU,
        name="iiwa14",
        q_home=IIWA14_HOME,
        v_max=IIWA14_VMAX,
    )


def _panda() -> RobotModel:
    return RobotModel.from_urdf(
        panda_urdf_path(), "panda_hand_tcp", PANDA_TAU, name="panda", q_home=PANDA_HOME
    )


def _mobile() -> RobotModel:
    return RobotModel.from_urdf(
        mobile_manipulator_urdf_path(), "tool0", name="mobile_manipulator", q_home=MOBILE_HOME
    )


BUILTIN: dict[str, Callable[[], RobotModel]] = {
    "planar4_a": _planar("planar4_a"),
    "planar4_b": _planar("planar4_b"),
    "planar4_c": _planar("planar4_c"),
    "iiwa14": _iiwa14,
    "panda": _panda,
    "mobile_manipulator": _mobile,
}


def builtin_names() -> list[str]:
    """Names accepted by :func:`load`."""
    return list(BUILTIN)


@cache
def _load_cached(name: str) -> RobotModel:
    return BUILTIN[name]()


def load(
    name: str, ee_frame: str | None = None, tau_max: Any = None, base: Any = None
) -> RobotModel:
    """A built-in robot by name (a fresh copy each call; models are parsed once and cached), or
    a URDF of an installed collection: ``"erd:<name>"`` (example-robot-data) or
    ``"pybullet:<path>"`` (pybullet_data), see :mod:`da3c_opt.robots.external`; ``ee_frame``
    ``tau_max`` and ``base`` (a mobile base as chosen joints, :meth:`RobotModel.from_urdf`)
    apply to those only (defaults: the deepest frame, the URDF's effort limits, a fixed base).

    Raises:
        UnknownNameError: for an unknown name (the message lists the known ones).
    """
    if isinstance(name, str) and name.startswith(("erd:", "pybullet:")):
        from da3c_opt.robots.external import load_external

        return load_external(name, ee_frame, tau_max, base)
    if not isinstance(name, str) or name not in BUILTIN:
        raise UnknownNameError("robot", str(name), builtin_names())
    return _load_cached(name).with_tau_max(_load_cached(name).tau_max)
