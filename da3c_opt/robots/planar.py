"""Planar n-link arm builder: URDF text for a chain of revolute joints about z in the x-y plane.

Gravity acts along -z, perpendicular to the plane of motion, so the arm carries no gravity
torque (the paper's planar experiments, Sec. V-A).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from da3c_opt._validate import as_positive_vector, as_vector
from da3c_opt.robots.model import RobotModel


def planar_arm_urdf(
    lengths: Sequence[float],  # [m] link lengths
    masses: Sequence[float],  # [kg] link masses (uniform thin rods)
    name: str = "planar_arm",
    effort: Sequence[float] | None = None,  # [N·m] joint torque limits
    joint_limit: float = np.pi,  # [rad] symmetric position limit of every joint
    velocity: float = 3.0,  # [rad/s] velocity limit of every joint
    radius: float = 0.01,  # [m] rod radius (visual / inertia about the rod axis)
) -> str:
    """URDF text for a planar n-link arm; the end-effector frame ``ee`` sits at the last tip.

    Each link i is a uniform rod of length ``lengths[i]`` and mass ``masses[i]`` along its local
    x axis, centre of mass at half length, inertia izz = m l² / 12.
    """
    L = as_positive_vector(lengths, "lengths")
    M = as_positive_vector(masses, "masses", L.size)
    E = as_positive_vector(effort if effort is not None else np.ones(L.size), "effort", L.size)
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">', '  <link name="base"/>']
    parent = "base"
    offset = 0.0
    for i, (li, mi, ei) in enumerate(zip(L, M, E, strict=True)):
        ixx = 0.5 * mi * radius**2
        iyy = mi * (3 * radius**2 + li**2) / 12.0
        parts.append(
            f'  <link name="link{i + 1}">\n'
            f'    <inertial><origin xyz="{li / 2:.9g} 0 0" rpy="0 0 0"/><mass value="{mi:.9g}"/>'
            f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{iyy:.9g}"/>'
            "</inertial>\n"
            f'    <visual><origin xyz="{li / 2:.9g} 0 0" rpy="0 1.5707963267949 0"/>'
            f'<geometry><cylinder radius="{radius}" length="{li:.9g}"/></geometry></visual>\n'
            "  </link>"
        )
        parts.append(
            f'  <joint name="joint{i + 1}" type="revolute">\n'
            f'    <parent link="{parent}"/><child link="link{i + 1}"/>\n'
            f'    <origin xyz="{offset:.9g} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>\n'
            f'    <limit effort="{ei:.9g}" lower="{-joint_limit:.9g}" upper="{joint_limit:.9g}" '
            f'velocity="{velocity:.9g}"/>\n'
            "  </joint>"
        )
        parent = f"link{i + 1}"
        offset = float(li)
    parts.append('  <link name="ee"/>')
    parts.append(
        f'  <joint name="ee_joint" type="fixed"><parent link="{parent}"/><child link="ee"/>'
        f'<origin xyz="{offset:.9g} 0 0" rpy="0 0 0"/></joint>'
    )
    parts.append("</robot>\n")
    return "\n".join(parts)


def planar_arm(
    lengths: Sequence[float],
    masses: Sequence[float],
    tau_max: Sequence[float],
    name: str = "planar_arm",
    q_home: Sequence[float] | None = None,
) -> RobotModel:
    """A planar arm as a :class:`RobotModel` with task rows (x, y)."""
    tau = as_positive_vector(tau_max, "tau_max", len(as_vector(lengths, "lengths")))
    text = planar_arm_urdf(lengths, masses, name=name, effort=[float(x) for x in tau])
    robot = RobotModel.from_urdf_text(
        text, "ee", tau_max, name=name, task_rows=(0, 1), q_home=q_home
    )
    return robot
