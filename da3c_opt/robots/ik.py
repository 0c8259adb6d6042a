"""Position inverse kinematics by damped least squares (the one IK routine of the package).

Newton steps q ← q + J⁺ (x* − x(q)) + k (I − J⁺J)(q₀ − q) on the end-effector position rows
``rows`` of the world-aligned Jacobian, J⁺ the damped pseudo-inverse
(:func:`da3c_opt.linalg.damped_pinv`), optionally pulled towards the seed in the null space and
clipped to the joint limits. Used for the arms' initial configurations of E1, the arm teams
(E3, E4, reliability campaigns) and the E5 robots' grasp configurations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.linalg import damped_pinv
from da3c_opt.robots.model import RobotModel


def position_ik(
    robot: RobotModel,
    target: Any,
    seed: Any,
    *,
    rows: Sequence[int] | None = None,
    offset: Any = None,
    damping: float = 1e-3,
    tol: float = 1e-12,
    max_iter: int = 300,
    rest_gain: float = 0.0,
    clip: bool = False,
) -> tuple[FloatArray, float]:
    """A configuration putting the end effector's rows ``rows`` on ``target``, from ``seed``.

    Args:
        robot: the robot.
        target: (m,) target position [m] of the rows ``rows`` (default ``robot.task_rows``),
            in the frame of ``offset`` + the robot's base frame.
        seed: (n,) start configuration [rad]; the solution keeps its elbow pattern.
        rows: position rows (0, 1, 2 = x, y, z) of the end effector.
        offset: (m,) position [m] of the robot's base in the target's frame (default 0).
        damping: λ [m] of the damped pseudo-inverse.
        tol: stop when ‖x* − x(q)‖ < tol [m].
        max_iter: Newton steps at most.
        rest_gain: k >= 0 of the null-space pull towards the seed (0: none).
        clip: clip every iterate to the joint limits.

    Returns:
        (q (n,) [rad], residual ‖x* − x(q)‖ [m]); the caller decides what residual it accepts
        (and names its own argument in the error).
    """
    r = list(robot.rows(rows))
    x0 = 0.0 if offset is None else np.asarray(offset, dtype=float)
    goal = np.asarray(target, dtype=float)
    q = np.array(seed, dtype=float)
    q_rest = q.copy()
    for _ in range(max_iter):
        err = goal - (x0 + robot.ee_position(q)[r])
        if float(np.linalg.norm(err)) < tol:
            break
        J = robot.jacobian(q)[r, :]
        Jp = damped_pinv(J, damping)
        step = Jp @ err
        if rest_gain > 0.0:
            step = step + rest_gain * (np.eye(robot.n) - Jp @ J) @ (q_rest - q)
        q = q + step
        if clip:
            q = np.clip(q, robot.q_lower, robot.q_upper)
    residual = float(np.linalg.norm(goal - (x0 + robot.ee_position(q)[r])))
    return np.asarray(q, dtype=float), residual


__all__ = ["position_ik"]
