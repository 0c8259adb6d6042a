"""A :class:`~da3c_opt.robots.RobotModel`'s URDF loaded into PyBullet: one source of truth.

The same URDF file pinocchio reads is loaded here with ``URDF_USE_INERTIA_FROM_FILE``; joint,
linear and angular damping are zeroed, the default velocity motors are disabled once (so that a
torque sent with ``TORQUE_CONTROL`` is the only actuation, and lasts one step), and links the
URDF gives no ``<inertial>`` get zero mass (PyBullet would otherwise invent 1 kg and a unit
inertia; pinocchio reads them as massless). ``tests/test_pybullet_agreement.py`` proves that the
mass matrix, the gravity torque and the end-effector Jacobian agree with pinocchio to 1e-8.

Frames: pinocchio's model lives in the robot's base frame; here the base is placed in the world
at ``base_position`` with a rotation ``base_yaw`` about z. :meth:`PyBulletRobot.to_world` /
:meth:`to_base` convert positions, :attr:`base_rotation` rotates vectors (forces, velocities).
PyBullet's link state is reported at the link's *centre of mass* frame (``getLinkState`` [0]);
the end-effector point here is the URDF link origin (``getLinkState`` [4], the same point as
pinocchio's frame). Checked on pybullet 3.2.7 (``tests/test_pybullet_agreement.py`` would fail
otherwise): ``calculateJacobian``'s ``localPosition`` is measured from the URDF link origin (not
the COM: passing the COM offset gives a 1.7 cm lever-arm error on the iiwa), and its result is
expressed in the robot's *base* frame, so :meth:`PyBulletRobot.pybullet_jacobian` rotates it
to the world.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_vector
from da3c_opt.bullet.world import import_pybullet, stdout_to_stderr
from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.robots.model import RobotModel


@dataclass(frozen=True)
class JointState:
    """Joint state read back from PyBullet.

    Attributes:
        q: (n,) positions [rad] / [m].
        dq: (n,) velocities [rad/s] / [m/s].
        tau: (n,) torques the motors applied in the last step [N·m] / [N].
    """

    q: FloatArray
    dq: FloatArray
    tau: FloatArray


def _links_without_inertial(urdf_text: str) -> set[str]:
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise InvalidInputError("urdf", f"well-formed URDF XML ({exc})") from None
    return {str(link.get("name")) for link in root.findall("link") if link.find("inertial") is None}


def _yaw_rotation(yaw: float) -> FloatArray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class PyBulletRobot:
    """One robot in a PyBullet client, matching its pinocchio :class:`RobotModel`.

    Args:
        client: PyBullet physics client id.
        robot: the robot's model (its ``urdf_path`` is loaded).
        base_position: (3,) world position of the robot's base (URDF root) [m].
        base_yaw: rotation of the base about the world z axis [rad].
        collision_shapes: load the URDF's collision geometry (default). ``False`` loads the
            robot without any (``URDF_IGNORE_COLLISION_SHAPES``: masses and inertias still come
            from the file, so the dynamics are the same), for a robot that touches nothing —
            the E5 robots, coupled to the object by a spring-damper — and saves the physics
            step the links' bounding-box updates.
    """

    def __init__(
        self,
        client: int,
        robot: RobotModel,
        base_position: Any = (0.0, 0.0, 0.0),
        base_yaw: float = 0.0,
        collision_shapes: bool = True,
    ) -> None:
        p = import_pybullet()
        self._p = p
        self.client = int(client)
        self._tau_max_list: list[float] | None = None
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", "a RobotModel", robot)
        if robot.urdf_path is None:
            raise InvalidInputError("robot", "a RobotModel read from a URDF file (urdf_path set)")
        self.robot = robot
        self.base_position = as_vector(base_position, "base_position", 3)
        self.base_yaw = float(base_yaw)
        if not np.isfinite(self.base_yaw):
            raise InvalidInputError("base_yaw", "a finite angle [rad]", base_yaw)
        self.base_rotation = _yaw_rotation(self.base_yaw)
        quat = p.getQuaternionFromEuler([0.0, 0.0, self.base_yaw])
        try:
            with stdout_to_stderr():
                body = p.loadURDF(
                    str(robot.urdf_path),
                    basePosition=self.base_position.tolist(),
                    baseOrientation=quat,
                    useFixedBase=True,
                    flags=p.URDF_USE_INERTIA_FROM_FILE
                    | (0 if collision_shapes else p.URDF_IGNORE_COLLISION_SHAPES),
                    physicsClientId=self.client,
                )
            self.body = int(body)
        except Exception as exc:  # pybullet raises bare pybullet.error
            raise InvalidInputError(
                "urdf", f"a URDF PyBullet can load, {str(robot.urdf_path)!r} failed ({exc})"
            ) from None
        nj = p.getNumJoints(self.body, physicsClientId=self.client)
        by_joint: dict[str, int] = {}
        by_link: dict[str, int] = {}
        movable: list[int] = []
        for j in range(nj):
            info = p.getJointInfo(self.body, j, physicsClientId=self.client)
            by_joint[info[1].decode()] = j
            by_link[info[12].decode()] = j
            if info[2] != p.JOINT_FIXED:
                movable.append(j)
        names = robot.joint_names
        missing = [nm for nm in names if nm not in by_joint]
        if missing or len(movable) != robot.n:
            raise InvalidInputError(
                "robot", f"the same movable joints in PyBullet and pinocchio (missing {missing})"
            )
        self.joint_indices = [by_joint[nm] for nm in names]
        ee = robot.ee_frame
        if ee in by_link:
            self.ee_link = by_link[ee]
        elif ee in by_joint:
            self.ee_link = by_joint[ee]
        else:
            raise UnknownNameError("ee_frame", ee, sorted(by_link))
        # massless links: the URDF gives no inertial, pinocchio reads zero, PyBullet invents 1 kg
        for link in _links_without_inertial(robot.urdf_text):
            if link in by_link:
                p.changeDynamics(
                    self.body,
                    by_link[link],
                    mass=0.0,
                    localInertiaDiagonal=[0.0, 0.0, 0.0],
                    physicsClientId=self.client,
                )
        for li in range(-1, nj):
            p.changeDynamics(
                self.body,
                li,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=self.client,
            )
        # disable the default velocity motors once (they would act as joint friction)
        p.setJointMotorControlArray(
            self.body,
            self.joint_indices,
            p.VELOCITY_CONTROL,
            forces=[0.0] * robot.n,
            physicsClientId=self.client,
        )

    # ------------------------------------------------------------------ frames
    @property
    def n(self) -> int:
        """Number of joints."""
        return self.robot.n

    def to_world(self, x_base: Any) -> FloatArray:
        """A position (3,) in the robot's base frame → world [m]."""
        return np.asarray(self.base_position + self.base_rotation @ np.asarray(x_base, dtype=float))

    def to_base(self, x_world: Any) -> FloatArray:
        """A world position (3,) → the robot's base frame [m]."""
        return np.asarray(
            self.base_rotation.T @ (np.asarray(x_world, dtype=float) - self.base_position)
        )

    # ------------------------------------------------------------------ state
    def _check_q(self, q: Any, name: str = "q") -> FloatArray:
        return as_vector(q, name, self.n)

    def reset(self, q: Any, dq: Any = None) -> None:
        """Teleport the joints to q (and velocities dq, default 0)."""
        qv = self._check_q(q)
        dqv = np.zeros(self.n) if dq is None else self._check_q(dq, "dq")
        for j, qi, vi in zip(self.joint_indices, qv, dqv, strict=True):
            self._p.resetJointState(self.body, j, float(qi), float(vi), physicsClientId=self.client)

    def state(self) -> JointState:
        """Joint positions, velocities and last applied torques read back from PyBullet."""
        st = self._p.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        return JointState(
            q=np.array([s[0] for s in st], dtype=float),
            dq=np.array([s[1] for s in st], dtype=float),
            tau=np.array([s[3] for s in st], dtype=float),
        )

    def read_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q, q̇, τ_applied), each (n,): :meth:`state` without the :class:`JointState` record
        (one ``getJointStates`` call; for a simulator's 500 Hz loop)."""
        st = self._p.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        q, dq, _reaction, tau = zip(*st, strict=True)
        a = np.array((q, dq, tau), dtype=float)
        return a[0], a[1], a[2]  # contiguous rows of one fresh (3, n) array

    def joint_tuples(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """(q, q̇, τ_applied) as n-tuples of floats: :meth:`read_state` without the arrays
        (one ``getJointStates`` call; for a loop that copies them into its own vector)."""
        st = self._p.getJointStates(self.body, self.joint_indices, self.client)
        q, dq, _reaction, tau = zip(*st, strict=True)
        return q, dq, tau

    def ee_point_velocity(self) -> tuple[float, float, float, float, float, float]:
        """World position and velocity of the end-effector point as six floats
        (x, y, z [m], vx, vy, vz [m/s]): :meth:`ee_world` without arrays, one ``getLinkState``
        call (for the coupling's 500 Hz loop; the same arithmetic)."""
        ls = self._ee_link_state()
        px, py, pz = ls[4]  # URDF link frame origin
        cx, cy, cz = ls[0]  # link COM
        dx, dy, dz = px - cx, py - cy, pz - cz  # COM -> origin
        vx, vy, vz = ls[6]
        wx, wy, wz = ls[7]
        return (
            px,
            py,
            pz,
            vx + wy * dz - wz * dy,
            vy + wz * dx - wx * dz,
            vz + wx * dy - wy * dx,
        )

    def _ee_link_state(self) -> Any:
        """``getLinkState`` of the end-effector link with velocity and forward kinematics."""
        # positional: (body, link, computeLinkVelocity, computeForwardKinematics, client)
        return self._p.getLinkState(self.body, self.ee_link, 1, 1, self.client)

    def ee_world(self) -> tuple[FloatArray, FloatArray]:
        """World position (3,) [m] and velocity (3,) [m/s] of the end-effector point."""
        ls = self._ee_link_state()
        pos = np.array(ls[4], dtype=float)  # URDF link frame origin
        d = pos - np.array(ls[0], dtype=float)  # COM -> origin
        w = ls[7]
        v = np.array(
            [
                ls[6][0] + w[1] * d[2] - w[2] * d[1],
                ls[6][1] + w[2] * d[0] - w[0] * d[2],
                ls[6][2] + w[0] * d[1] - w[1] * d[0],
            ]
        )
        return pos, v

    # ------------------------------------------------------------------ actuation
    def apply_torques(self, tau: Any) -> None:
        """Send joint torques (n,) [N·m] for the next step (``TORQUE_CONTROL``)."""
        self._apply_torques(as_vector(tau, "tau", self.n))

    def _apply_torques(self, tau: FloatArray) -> None:
        """The kernel of :meth:`apply_torques` for a finite (n,) float64 array (a simulator
        loop that built tau itself calls it directly)."""
        self._p.setJointMotorControlArray(
            self.body,
            self.joint_indices,
            self._p.TORQUE_CONTROL,
            forces=tau.tolist(),
            physicsClientId=self.client,
        )

    def position_control(
        self,
        q: Any,
        dq: Any,
        max_force: Any = None,
        position_gain: float = 0.3,
        velocity_gain: float = 1.0,
    ) -> None:
        """PyBullet's joint position/velocity servo towards (q, dq), each joint's effort bounded
        by ``max_force`` (default the robot's τmax)."""
        qv = self._check_q(q)
        dqv = self._check_q(dq, "dq")
        forces = None if max_force is None else as_vector(max_force, "max_force", self.n).tolist()
        self._position_control(qv, dqv, forces, position_gain, velocity_gain)

    def _position_control(
        self,
        qv: FloatArray,
        dqv: FloatArray,
        forces: list[float] | None = None,
        position_gain: float = 0.3,
        velocity_gain: float = 1.0,
    ) -> None:
        """The kernel of :meth:`position_control` for finite (n,) float64 q, dq and the
        effort bounds as a list (None: the robot's τmax)."""
        if forces is None:
            if self._tau_max_list is None:
                self._tau_max_list = np.asarray(self.robot.tau_max, dtype=float).tolist()
            forces = self._tau_max_list
        self._p.setJointMotorControlArray(
            self.body,
            self.joint_indices,
            self._p.POSITION_CONTROL,
            targetPositions=qv.tolist(),
            targetVelocities=dqv.tolist(),
            forces=forces,
            positionGains=[position_gain] * self.n,
            velocityGains=[velocity_gain] * self.n,
            physicsClientId=self.client,
        )

    def apply_ee_force(self, force: Any, position: Any = None) -> None:
        """Apply an external world force (3,) [N] at the end-effector point (its current world
        position, or ``position`` when the caller has just read it) for one step."""
        pos = self.ee_world()[0] if position is None else np.asarray(position, dtype=float)
        self._p.applyExternalForce(
            self.body,
            self.ee_link,
            forceObj=[float(x) for x in force],
            posObj=pos.tolist(),
            flags=self._p.WORLD_FRAME,
            physicsClientId=self.client,
        )

    def disable_collisions(self) -> None:
        """Remove every link of this robot from collision detection (the robots touch the
        object only through the spring-damper coupling)."""
        for link in range(-1, self._p.getNumJoints(self.body, physicsClientId=self.client)):
            self._p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=self.client)

    # ------------------------------------------------------------------ rendering proxies
    def has_visuals(self) -> bool:
        """True when the URDF gives this robot visual geometry (the package's Panda has none)."""
        return bool(self._p.getVisualShapeData(self.body, physicsClientId=self.client))

    def _frame_points(self) -> list[FloatArray]:
        pts = [
            np.array(
                self._p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
            )
        ]
        for j in range(self._p.getNumJoints(self.body, physicsClientId=self.client)):
            ls = self._p.getLinkState(
                self.body, j, computeForwardKinematics=1, physicsClientId=self.client
            )
            pts.append(np.array(ls[4], dtype=float))
        return pts

    def add_proxy_visuals(self, radius: float = 0.04) -> None:
        """For rendering only: separate massless, collision-free capsule bodies drawn between
        consecutive link frames (the robot's own bodies, kinematics and inertias are untouched).
        Call :meth:`update_proxy_visuals` before each rendered frame."""
        p, c = self._p, self.client
        pts = self._frame_points()
        self._proxies: list[tuple[int, int, int]] = []
        for a in range(len(pts) - 1):
            length = float(np.linalg.norm(pts[a + 1] - pts[a]))
            if length < 1e-3:
                continue
            vis = p.createVisualShape(
                p.GEOM_CAPSULE,
                radius=radius,
                length=length,
                rgbaColor=(0.92, 0.92, 0.95, 1.0),
                physicsClientId=c,
            )
            body = p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=-1,
                baseVisualShapeIndex=vis,
                basePosition=pts[a].tolist(),
                physicsClientId=c,
            )
            self._proxies.append((int(body), a, a + 1))
        self.update_proxy_visuals()

    def update_proxy_visuals(self) -> None:
        """Move the rendering proxies onto the current link frames."""
        proxies = getattr(self, "_proxies", [])
        if not proxies:
            return
        p, c = self._p, self.client
        pts = self._frame_points()
        for body, a, b in proxies:
            d = pts[b] - pts[a]
            z = d / max(float(np.linalg.norm(d)), 1e-12)
            axis = np.cross([0.0, 0.0, 1.0], z)
            s = float(np.linalg.norm(axis))
            angle = float(np.arctan2(s, z[2]))
            if s < 1e-12:
                axis = np.array([1.0, 0.0, 0.0])
            quat = (
                p.getQuaternionFromAxisAngle((axis / max(s, 1e-12)).tolist(), angle)
                if s > 1e-12
                else (p.getQuaternionFromEuler([np.pi if z[2] < 0 else 0.0, 0.0, 0.0]))
            )
            p.resetBasePositionAndOrientation(
                body, (0.5 * (pts[a] + pts[b])).tolist(), quat, physicsClientId=c
            )

    # ------------------------------------------------------------------ PyBullet's own dynamics
    def pybullet_mass_matrix(self, q: Any) -> FloatArray:
        """PyBullet's joint-space inertia matrix (n, n) at q (``calculateMassMatrix``)."""
        qv = self._check_q(q)
        H = self._p.calculateMassMatrix(self.body, qv.tolist(), physicsClientId=self.client)
        return np.array(H, dtype=float)

    def pybullet_inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> FloatArray:
        """PyBullet's inverse dynamics τ (n,) (``calculateInverseDynamics``), world gravity."""
        qv, dqv, ddqv = self._check_q(q), self._check_q(dq, "dq"), self._check_q(ddq, "ddq")
        tau = self._p.calculateInverseDynamics(
            self.body, qv.tolist(), dqv.tolist(), ddqv.tolist(), physicsClientId=self.client
        )
        return np.array(tau, dtype=float)

    def pybullet_jacobian(self, q: Any) -> FloatArray:
        """PyBullet's end-effector Jacobian (6, n), rows (v, ω), at the URDF origin of the
        end-effector link, rotated from PyBullet's base frame to the world."""
        qv = self._check_q(q)
        zeros = [0.0] * self.n
        jt, jr = self._p.calculateJacobian(
            self.body,
            self.ee_link,
            [0.0, 0.0, 0.0],  # measured from the URDF link origin (see module docstring)
            qv.tolist(),
            zeros,
            zeros,
            physicsClientId=self.client,
        )
        R = self.base_rotation
        return np.vstack([R @ np.array(jt, dtype=float), R @ np.array(jr, dtype=float)])
