"""Robot–object coupling: a spring-damper between an end effector and its grasp point (E5).

    F = k (x_ee − x_g) + c (v_ee − v_g)        (force the end effector exerts on the object)

with k = 5000 N/m and c = 500 N·s/m (paper Sec. V-C). F is applied to the object at the grasp
point and −F to the robot at its end-effector point, both with ``applyExternalForce`` in the
world frame, so the force each robot exerts is *measured* (it is whatever the spring and damper
transmit), never assumed equal to the command. The coupling is translational only (a ball joint:
the object cannot transmit torque to the end effector), as in the paper's point-contact model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_vector
from da3c_opt.bullet.robot import PyBulletRobot
from da3c_opt.bullet.world import ObjectState, PyBulletWorld
from da3c_opt.errors import InvalidInputError

PAPER_STIFFNESS = 5000.0  # [N/m]
PAPER_DAMPING = 500.0  # [N·s/m]


@dataclass(frozen=True)
class CouplingForce:
    """One step of one coupling (world frame).

    Attributes:
        force: (3,) force the end effector exerts on the object [N].
        grasp_position: (3,) grasp point in the world [m].
        ee_position: (3,) end-effector point in the world [m].
        stretch: (3,) x_ee − x_g [m].
    """

    force: FloatArray
    grasp_position: FloatArray
    ee_position: FloatArray
    stretch: FloatArray


class SpringDamperCoupling:
    """Spring-damper between ``robot``'s end effector and the point ``grasp`` of the object.

    Args:
        world: the :class:`PyBulletWorld` holding the object.
        robot: the :class:`PyBulletRobot`.
        grasp: (3,) grasp point in the object's frame [m]; must lie inside or on the box.
        stiffness: k [N/m]; damping: c [N·s/m].
        enabled: a disabled coupling transmits nothing (a robot switched off lets go).

    Raises:
        InvalidInputError: ``grasp`` outside the object, non-positive stiffness.
    """

    def __init__(
        self,
        world: PyBulletWorld,
        robot: PyBulletRobot,
        grasp: Any,
        stiffness: float = PAPER_STIFFNESS,
        damping: float = PAPER_DAMPING,
        enabled: bool = True,
    ) -> None:
        g = as_vector(grasp, "grasp", 3)
        if not world.contains_local_point(g):
            half = 0.5 * np.asarray(world.config.object_size)
            raise InvalidInputError(
                "grasp",
                f"a point inside the object box |x| <= {half.tolist()} m (object frame)",
                grasp,
            )
        self.world = world
        self.robot = robot
        self.grasp = g
        self.stiffness = as_positive_scalar(stiffness, "stiffness")
        self.damping = as_positive_scalar(damping, "damping", allow_zero=True)
        self.enabled = bool(enabled)

    def compute(self, obj: ObjectState) -> CouplingForce:
        """The coupling force for the current object and robot states (nothing applied)."""
        xg = obj.world_point(self.grasp)
        vg = obj.point_velocity(self.grasp)
        xe, ve = self.robot.ee_world()
        d = xe - xg
        if self.enabled:
            F = self.stiffness * d + self.damping * (ve - vg)
        else:
            F = np.zeros(3)
        return CouplingForce(force=F, grasp_position=xg, ee_position=xe, stretch=d)

    def apply_at(self, grasp_position: Any, grasp_velocity: Any) -> FloatArray:
        """:meth:`apply` for a caller that already has the grasp point's world position [m]
        and velocity [m/s] of this step (3 floats each): reads the end effector
        once, applies F on the object and −F on the end effector, returns F (3,) [N]
        (zeros when disabled, nothing applied). The same arithmetic as :meth:`compute`, in
        plain floats, without the :class:`CouplingForce` record (a simulator's 500 Hz loop)."""
        if not self.enabled:
            return np.zeros(3)
        return np.array(self._apply_at(grasp_position, grasp_velocity))

    def _apply_at(self, grasp_position: Any, grasp_velocity: Any) -> list[float]:
        """The kernel of :meth:`apply_at` for an enabled coupling: F as 3 floats [N]."""
        xe, ye, ze, vxe, vye, vze = self.robot.ee_point_velocity()
        xg, yg, zg = grasp_position
        vxg, vyg, vzg = grasp_velocity
        k, c = self.stiffness, self.damping
        F = [
            k * (xe - xg) + c * (vxe - vxg),
            k * (ye - yg) + c * (vye - vyg),
            k * (ze - zg) + c * (vze - vzg),
        ]
        p, cl = self.world.pybullet, self.world.client
        # positional: (body, link, forceObj, posObj, flags, client)
        p.applyExternalForce(self.world.object_id, -1, F, [xg, yg, zg], p.WORLD_FRAME, cl)
        p.applyExternalForce(
            self.robot.body,
            self.robot.ee_link,
            [-F[0], -F[1], -F[2]],
            [xe, ye, ze],
            p.WORLD_FRAME,
            cl,
        )
        return F

    def apply(self, obj: ObjectState) -> CouplingForce:
        """Compute the coupling force and apply it (F on the object, −F on the robot) for the
        next step."""
        cf = self.compute(obj)
        if self.enabled:
            self.world.apply_object_force(cf.force, cf.grasp_position)
            self.robot.apply_ee_force(-cf.force, cf.ee_position)
        return cf
