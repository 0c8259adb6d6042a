"""The PyBullet world of experiment E5: ground plane, a surface (table), an object box.

The object's mass and friction are set here, in the physics engine only; the controllers never
see them (they start from their own, wrong, estimates). The world steps at 500 Hz (paper Sec. V)
in ``DIRECT`` mode by default; ``gui=True`` opens the PyBullet window where a display exists.

Friction (departure from the paper, which models viscous friction ``F_f = −µ_l v``,
``eqn:target_dynamic_equation``): PyBullet's contact friction is Coulomb (``lateralFriction``).
We keep a small Coulomb coefficient between object and surface *and* apply the paper's viscous
term ``−µ_l v, −µ_r ω`` as an external force/torque at the object's centre of mass each step
(:meth:`PyBulletWorld.apply_viscous_friction`). Both are unknown to the controllers.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_vector
from da3c_opt.errors import Da3cError, InvalidInputError

INSTALL_HINT = (
    "install it with `pip install pybullet` (or `pip install da3c_opt`, which depends on it)"
)


class PyBulletMissingError(Da3cError, ImportError):
    """PyBullet is not installed; the message says how to install it."""

    def __init__(self, detail: str = "") -> None:
        super().__init__(
            f"pybullet: the PyBullet simulator is not available ({detail}); {INSTALL_HINT}"
        )


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send what C code prints on file descriptor 1 to stderr for the duration of the block.

    PyBullet prints its build banner and URDF warnings with C ``printf`` on stdout; the CLI's
    ``--json`` promises one JSON object on stdout and nothing else."""
    fd, err = 1, 2  # the C library's stdout / stderr, whatever Python's sys.stdout is
    try:
        sys.stdout.flush()
        saved = os.dup(fd)
    except (OSError, ValueError):  # no file descriptor 1 at all
        yield
        return
    try:
        os.dup2(err, fd)
        yield
    finally:
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        os.dup2(saved, fd)
        os.close(saved)


def import_pybullet() -> ModuleType:
    """Import and return :mod:`pybullet`, or raise :class:`PyBulletMissingError` saying how to
    install it."""
    try:
        with stdout_to_stderr():
            import pybullet
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise PyBulletMissingError(str(exc)) from None
    return pybullet


def display_available() -> bool:
    """True when a GUI window can plausibly be opened (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@dataclass(frozen=True)
class WorldConfig:
    """Physical world of E5 (all SI).

    Attributes:
        dt: physics step [s] (default 1/500: the paper's 500 Hz).
        gravity: (3,) [m/s²].
        surface_size: (3,) full extents of the table top box [m].
        surface_height: height of the table's top face above the ground [m].
        object_size: (3,) full extents of the object box [m].
        object_mass: true object mass [kg] (unknown to the controllers).
        object_start: (2,) initial (x, y) of the object's centre [m].
        lateral_friction: Coulomb coefficient between object and surface [-] (PyBullet).
        viscous_linear: the paper's µ_l [N·s/m], applied as −µ_l v.
        viscous_angular: the paper's µ_r [N·m·s/rad], applied as −µ_r ω_z.
        gui: open the PyBullet GUI (needs a display).
    """

    dt: float = 1.0 / 500.0
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    surface_size: tuple[float, float, float] = (1.2, 1.2, 0.05)
    surface_height: float = 0.4
    object_size: tuple[float, float, float] = (0.4, 0.4, 0.1)
    object_mass: float = 4.0
    object_start: tuple[float, float] = (0.0, 0.0)
    lateral_friction: float = 0.05
    viscous_linear: float = 8.0
    viscous_angular: float = 1.0
    gui: bool = False

    def __post_init__(self) -> None:
        as_positive_scalar(self.dt, "dt")
        as_vector(self.gravity, "gravity", 3)
        as_vector(self.object_start, "object_start", 2)
        for nm in ("surface_size", "object_size"):
            v = as_vector(getattr(self, nm), nm, 3)
            if np.any(v <= 0):
                raise InvalidInputError(nm, "positive extents [m]", getattr(self, nm))
        as_positive_scalar(self.surface_height, "surface_height")
        as_positive_scalar(self.object_mass, "object_mass")
        as_positive_scalar(self.lateral_friction, "lateral_friction", allow_zero=True)
        as_positive_scalar(self.viscous_linear, "viscous_linear", allow_zero=True)
        as_positive_scalar(self.viscous_angular, "viscous_angular", allow_zero=True)

    @property
    def object_center_height(self) -> float:
        """Height of the object's centre when resting on the surface [m]."""
        return self.surface_height + 0.5 * self.object_size[2]


@dataclass(frozen=True)
class ObjectState:
    """Measured planar state of the object.

    Attributes:
        position: (3,) centre of mass in the world [m].
        yaw: rotation about z [rad].
        rotation: (3, 3) world rotation.
        velocity: (3,) linear velocity [m/s].
        omega: (3,) angular velocity [rad/s].
    """

    position: FloatArray
    yaw: float
    rotation: FloatArray
    velocity: FloatArray
    omega: FloatArray

    @property
    def planar_velocity(self) -> FloatArray:
        """(vx, vy, ωz): the object state the controllers see, shape (3,)."""
        return np.array([self.velocity[0], self.velocity[1], self.omega[2]])

    def world_point(self, local: Any) -> FloatArray:
        """World position (3,) of a point given in the object's frame [m]."""
        return np.asarray(self.position + self.rotation @ np.asarray(local, dtype=float))

    def point_velocity(self, local: Any) -> FloatArray:
        """World velocity (3,) of a point given in the object's frame [m/s]."""
        r = self.rotation @ np.asarray(local, dtype=float)
        w = self.omega
        return np.array(
            [
                self.velocity[0] + w[1] * r[2] - w[2] * r[1],
                self.velocity[1] + w[2] * r[0] - w[0] * r[2],
                self.velocity[2] + w[0] * r[1] - w[1] * r[0],
            ]
        )


def point_kinematics(
    position: Any, rotation: Any, velocity: Any, omega: Any, local: Any
) -> tuple[tuple[float, ...], ...]:
    """World position p + R g [m] and velocity v + ω × (R g) [m/s] of the point g = ``local``
    of a rigid body, and R g [m], as three 3-tuples of floats.

    Args:
        position, velocity, omega: 3 floats each (world frame) [m], [m/s], [rad/s].
        rotation: the body's rotation matrix, 9 floats row-major.
        local: 3 floats, the point in the body's frame [m].
    """
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation
    g0, g1, g2 = local
    rx = R00 * g0 + R01 * g1 + R02 * g2
    ry = R10 * g0 + R11 * g1 + R12 * g2
    rz = R20 * g0 + R21 * g1 + R22 * g2
    px, py, pz = position
    vx, vy, vz = velocity
    wx, wy, wz = omega
    return (
        (px + rx, py + ry, pz + rz),
        (vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx),
        (rx, ry, rz),
    )


class ObjectFloats(NamedTuple):
    """The measured object state as PyBullet returns it (tuples of floats, world frame).

    Attributes:
        position: (x, y, z) centre of mass [m].
        rotation: the rotation matrix, 9 floats row-major.
        velocity: (vx, vy, vz) [m/s].
        omega: (ωx, ωy, ωz) [rad/s].
    """

    position: tuple[float, float, float]
    rotation: tuple[float, ...]
    velocity: tuple[float, float, float]
    omega: tuple[float, float, float]

    @property
    def yaw(self) -> float:
        """Rotation about z [rad]."""
        return math.atan2(self.rotation[3], self.rotation[0])

    def grasp_point(self, local: tuple[float, float, float]) -> tuple[tuple[float, ...], ...]:
        """:func:`point_kinematics` of the point ``local`` (3 floats, object frame)."""
        return point_kinematics(self.position, self.rotation, self.velocity, self.omega, local)

    def state(self) -> ObjectState:
        """The same state as an :class:`ObjectState` of arrays."""
        return ObjectState(
            position=np.array(self.position, dtype=float),
            yaw=self.yaw,
            rotation=np.array(self.rotation, dtype=float).reshape(3, 3),
            velocity=np.array(self.velocity, dtype=float),
            omega=np.array(self.omega, dtype=float),
        )


@dataclass
class PyBulletWorld:
    """A PyBullet client holding plane, surface and object. Use as a context manager or call
    :meth:`close`.

    Attributes:
        config: the :class:`WorldConfig`.
        client: PyBullet physics client id.
        plane_id, surface_id, object_id: body ids.
    """

    config: WorldConfig = field(default_factory=WorldConfig)
    client: int = -1
    plane_id: int = -1
    surface_id: int = -1
    object_id: int = -1
    #: the PyBulletRobot instances placed in this world (set by the scenario runner)
    robots: list[Any] = field(default_factory=list)
    _p: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        p = import_pybullet()
        self._p = p
        cfg = self.config
        if cfg.gui and not display_available():
            raise InvalidInputError("gui", "a display (DISPLAY / WAYLAND_DISPLAY is not set)", True)
        with stdout_to_stderr():
            self.client = int(p.connect(p.GUI if cfg.gui else p.DIRECT))
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(*cfg.gravity, physicsClientId=c)
        p.setTimeStep(cfg.dt, physicsClientId=c)
        p.setPhysicsEngineParameter(numSubSteps=0, physicsClientId=c)
        # ground plane: a large thin static box (no pybullet_data file needed)
        self.plane_id = self._static_box((10.0, 10.0, 0.02), (0.0, 0.0, -0.01), (0.6, 0.6, 0.6, 1))
        sz = cfg.surface_size
        self.surface_id = self._static_box(
            sz, (0.0, 0.0, cfg.surface_height - 0.5 * sz[2]), (0.55, 0.4, 0.25, 1)
        )
        half = [0.5 * s for s in cfg.object_size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=(0.9, 0.6, 0.1, 1), physicsClientId=c
        )
        start = (cfg.object_start[0], cfg.object_start[1], cfg.object_center_height)
        self.object_id = int(
            p.createMultiBody(
                baseMass=cfg.object_mass,
                baseCollisionShapeIndex=col,
                baseVisualShapeIndex=vis,
                basePosition=start,
                physicsClientId=c,
            )
        )
        for body in (self.surface_id, self.object_id):
            p.changeDynamics(
                body,
                -1,
                lateralFriction=cfg.lateral_friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                linearDamping=0.0,
                angularDamping=0.0,
                physicsClientId=c,
            )

    def _static_box(self, size: Any, center: Any, rgba: tuple[float, float, float, float]) -> int:
        p, c = self._p, self.client
        half = [0.5 * s for s in size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=c)
        return int(
            p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=col,
                baseVisualShapeIndex=vis,
                basePosition=list(center),
                physicsClientId=c,
            )
        )

    # ------------------------------------------------------------------ object
    @property
    def pybullet(self) -> Any:
        """The :mod:`pybullet` module."""
        return self._p

    def object_state(self) -> ObjectState:
        """Measured position, yaw and velocity of the object."""
        return self.object_floats().state()

    def object_floats(self) -> ObjectFloats:
        """:meth:`object_state` as plain floats (two state reads; for a simulator's 500 Hz
        loop)."""
        p, c = self._p, self.client
        pos, orn = p.getBasePositionAndOrientation(self.object_id, physicsClientId=c)
        v, w = p.getBaseVelocity(self.object_id, physicsClientId=c)
        return ObjectFloats(pos, p.getMatrixFromQuaternion(orn), v, w)

    def contains_local_point(self, local: Any, tol: float = 1e-6) -> bool:
        """True when a point given in the object's frame lies inside or on the box."""
        half = 0.5 * np.asarray(self.config.object_size)
        return bool(np.all(np.abs(np.asarray(local, dtype=float)) <= half + tol))

    def apply_object_force(self, force: Any, world_point: Any) -> None:
        """Apply a world force (3,) [N] at a world point (3,) [m] of the object for one step."""
        self._p.applyExternalForce(
            self.object_id,
            -1,
            forceObj=[float(x) for x in force],
            posObj=[float(x) for x in world_point],
            flags=self._p.WORLD_FRAME,
            physicsClientId=self.client,
        )

    def apply_viscous_friction(self, state: ObjectState | None = None) -> FloatArray:
        """Apply the paper's viscous friction −µ_l v (horizontal) and −µ_r ω_z for one step.

        Returns the applied planar wrench (fx, fy, τz) [N, N, N·m]."""
        s = self.object_state() if state is None else state
        pos, v, w = s.position.tolist(), s.velocity.tolist(), s.omega.tolist()
        return np.array(self._apply_viscous(pos, v, w))

    def _apply_viscous(
        self, position: Any, velocity: Any, omega: Any
    ) -> tuple[float, float, float]:
        """The kernel of :meth:`apply_viscous_friction` on 3 floats each of the object's
        position [m], velocity [m/s] and angular velocity [rad/s] (an :class:`ObjectFloats`'
        fields): applies the force and torque, returns (fx, fy, τz)."""
        cfg = self.config
        fx = -cfg.viscous_linear * velocity[0]
        fy = -cfg.viscous_linear * velocity[1]
        tz = -cfg.viscous_angular * omega[2]
        p, c, body = self._p, self.client, self.object_id
        p.applyExternalForce(
            body, -1, [fx, fy, 0.0], list(position), p.WORLD_FRAME, physicsClientId=c
        )
        p.applyExternalTorque(body, -1, [0.0, 0.0, tz], p.WORLD_FRAME, physicsClientId=c)
        return fx, fy, tz

    def step(self) -> None:
        """Advance the physics by one step of ``config.dt``."""
        self._p.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client >= 0:
            try:
                self._p.disconnect(physicsClientId=self.client)
            except Exception:  # already disconnected
                pass
            self.client = -1

    def __enter__(self) -> PyBulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ rendering
    def render(
        self, width: int = 480, height: int = 360, target: Any = (0.0, 0.0, 0.4)
    ) -> FloatArray:
        """An RGB image (height, width, 3) uint8 rendered headless with TinyRenderer."""
        p, c = self._p, self.client
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(target),
            distance=2.4,
            yaw=35.0,
            pitch=-40.0,
            roll=0.0,
            upAxisIndex=2,
            physicsClientId=c,
        )
        proj = p.computeProjectionMatrixFOV(
            fov=50.0, aspect=width / height, nearVal=0.05, farVal=10.0, physicsClientId=c
        )
        img = p.getCameraImage(
            width,
            height,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=c,
        )
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))
        return np.asarray(rgba[:, :, :3])
