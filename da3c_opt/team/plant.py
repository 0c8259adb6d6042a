"""The true planar object of the team simulator (the plant the controllers never see).

State: pose p = (x, y, θ) [m, m, rad] and velocity ẋ_o = (v_x, v_y, ω_z) [m/s, m/s, rad/s].
Dynamics ``eqn:target_dynamic_equation`` on a horizontal plane (gravity balanced, ω × Iω = 0):

    m v̇ = Σ_k f_k − µ_l v,    I ω̇ = Σ_k (R(θ) r_k) × f_k − µ_r ω,

with the robots' forces f_k (world frame) held constant over a step (zero-order hold, as a
500 Hz controller applies them) and the grasp points r_k fixed in the object frame, rotating with
θ. One step is the classic RK4 on (p, ẋ_o).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_vector
from da3c_opt.control.object_model import planar_rk4_step
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.scenario import ObjectSpec, PhysicalParams


class PlanarObjectPlant:
    """The true object; mutable (events change its parameters during a run)."""

    def __init__(
        self,
        obj: ObjectSpec,  # true object (mass, inertia, friction and its model)
        grasp_points: FloatArray,  # (K, 2) [m] in the object frame
        pose0: FloatArray | None = None,  # (3,) [m, m, rad]
        xdot0: FloatArray | None = None,  # (3,) [m/s, m/s, rad/s]
    ) -> None:
        self.object = obj
        self.params: PhysicalParams = obj.params
        self.grasp = as_array(grasp_points, "grasp_points", ndim=2, shape=(None, 2))
        self.pose = np.zeros(3) if pose0 is None else as_vector(pose0, "pose0", 3).copy()
        self.xdot = np.zeros(3) if xdot0 is None else as_vector(xdot0, "xdot0", 3).copy()

    def set_param(self, name: str, value: float) -> None:
        """Change one true parameter (``mass``, ``inertia``, ``friction``); µ_l and µ_r are
        re-derived (with the "load" friction model they follow the mass and inertia)."""
        if name not in ("mass", "inertia", "friction"):
            raise InvalidInputError("name", "'mass', 'inertia' or 'friction'", name)
        v = as_positive_scalar(value, name)
        self.object = dataclasses.replace(self.object, **{name: v})  # type: ignore[arg-type]
        self.params = self.object.params

    def grasp_world(self, theta: float | None = None) -> FloatArray:
        """(K, 2) [m] grasp offsets R(θ) r_k in the world frame."""
        th = self.pose[2] if theta is None else theta
        c, s = np.cos(th), np.sin(th)
        g = self.grasp
        return np.stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]], axis=1)

    def wrench(self, forces: FloatArray, theta: float | None = None) -> FloatArray:
        """(3,) [N, N, N m] total wrench (Σ f, Σ r × f) of the robots' forces (K, 2) [N]."""
        r = self.grasp_world(theta)
        return np.array(
            [
                forces[:, 0].sum(),
                forces[:, 1].sum(),
                float(np.sum(r[:, 0] * forces[:, 1] - r[:, 1] * forces[:, 0])),
            ]
        )

    def accel(self, xdot: FloatArray, wrench: FloatArray) -> FloatArray:
        """ẍ_o (3,) of ``eqn:target_dynamic_equation`` (planar) for a given wrench."""
        p = self.params
        return np.array(
            [
                (wrench[0] - p.mu_l * xdot[0]) / p.mass,
                (wrench[1] - p.mu_l * xdot[1]) / p.mass,
                (wrench[2] - p.mu_r * xdot[2]) / p.inertia,
            ]
        )

    def step(self, forces: FloatArray, dt: float) -> None:
        """Advance pose and velocity by ``dt`` [s] under the forces (K, 2) [N] (RK4).

        The moment of world-fixed forces at grasp points rotating with θ is
        τ(θ) = cos θ · Σ (r_x f_y − r_y f_x) − sin θ · Σ (r_x f_x + r_y f_y); the RK4 stages are
        evaluated on scalars (this is the simulator's hot path).
        """
        f = np.asarray(forces, dtype=float)
        g = self.grasp
        fx, fy = f[:, 0], f[:, 1]
        fsx, fsy = float(fx.sum()), float(fy.sum())
        a1 = float(np.dot(g[:, 0], fy) - np.dot(g[:, 1], fx))
        a2 = float(np.dot(g[:, 0], fx) + np.dot(g[:, 1], fy))
        p = self.params
        im, ii, ml, mr = 1.0 / p.mass, 1.0 / p.inertia, p.mu_l, p.mu_r
        state = [float(v) for v in self.pose] + [float(v) for v in self.xdot]
        out = planar_rk4_step(state, (fsx, fsy, a1, a2), (im, ii, ml, mr), dt, np.cos, np.sin)
        self.pose = np.array(out[:3])
        self.xdot = np.array(out[3:])
