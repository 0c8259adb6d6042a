"""Robots: kinematics, dynamics and limits from URDF (pinocchio)."""

from da3c_opt.robots.builtin import builtin_names, load
from da3c_opt.robots.model import ROW_NAMES, RobotModel
from da3c_opt.robots.planar import planar_arm, planar_arm_urdf

__all__ = ["ROW_NAMES", "RobotModel", "builtin_names", "load", "planar_arm", "planar_arm_urdf"]
