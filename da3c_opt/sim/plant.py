"""The true planar object of the team simulator (the plant the controllers never see).

State: pose p = (x, y, θ) [m, m, rad] and velocity ẋ_o = (v_x, v_y, ω_z) [m/s, m/s, rad/s].
Dynamics ``eqn:target_dynamic_equation`` on a horizontal plane (gravity balanced, ω × Iω = 0):

    m v̇ = Σ_k f_k − µ_l v,    I ω̇ = Σ_k (R(θ) r_k) × f_k − µ_r ω,

with the robots' forces f_k (world frame) held constant over a step (zero-order hold, as a
500 Hz controller applies them) and the grasp points r_k fixed in the object frame, rotating with
θ. One step is the classic RK4 on (p, ẋ_o).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_vector


@dataclass(frozen=True)
class PlantParams:
    """True object parameters: mass [kg], inertia [kg m^2], µ_l [N s/m], µ_r [N m s/rad]."""

    mass: float
    inertia: float
    mu_l: float
    mu_r: float


class PlanarObjectPlant:
    """The true object; mutable (events change its parameters during a run)."""

    def __init__(
        self,
        params: PlantParams,
        grasp_points: FloatArray,  # (K, 2) [m] in the object frame
        pose0: FloatArray | None = None,  # (3,) [m, m, rad]
        xdot0: FloatArray | None = None,  # (3,) [m/s, m/s, rad/s]
    ) -> None:
        self.params = params
        self.grasp = as_array(grasp_points, "grasp_points", ndim=2, shape=(None, 2))
        self.pose = np.zeros(3) if pose0 is None else as_vector(pose0, "pose0", 3).copy()
        self.xdot = np.zeros(3) if xdot0 is None else as_vector(xdot0, "xdot0", 3).copy()

    def set_param(self, name: str, value: float) -> None:
        """Change one true parameter (``mass``, ``inertia``, ``mu_l``, ``mu_r``)."""
        v = as_positive_scalar(value, name, allow_zero=name in ("mu_l", "mu_r"))
        p = self.params
        self.params = PlantParams(
            mass=v if name == "mass" else p.mass,
            inertia=v if name == "inertia" else p.inertia,
            mu_l=v if name == "mu_l" else p.mu_l,
            mu_r=v if name == "mu_r" else p.mu_r,
        )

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
        """Advance pose and velocity by ``dt`` [s] under the forces (K, 2) [N] (RK4)."""
        f = np.asarray(forces, dtype=float)
        fsum0, fsum1 = float(f[:, 0].sum()), float(f[:, 1].sum())
        g = self.grasp
        p = self.params

        def deriv(pose: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
            c, s = np.cos(pose[2]), np.sin(pose[2])
            rx = c * g[:, 0] - s * g[:, 1]
            ry = s * g[:, 0] + c * g[:, 1]
            tau = float(np.sum(rx * f[:, 1] - ry * f[:, 0]))
            a = np.array(
                [
                    (fsum0 - p.mu_l * v[0]) / p.mass,
                    (fsum1 - p.mu_l * v[1]) / p.mass,
                    (tau - p.mu_r * v[2]) / p.inertia,
                ]
            )
            return v, a

        x0, v0 = self.pose, self.xdot
        k1x, k1v = deriv(x0, v0)
        k2x, k2v = deriv(x0 + 0.5 * dt * k1x, v0 + 0.5 * dt * k1v)
        k3x, k3v = deriv(x0 + 0.5 * dt * k2x, v0 + 0.5 * dt * k2v)
        k4x, k4v = deriv(x0 + dt * k3x, v0 + dt * k3v)
        self.pose = x0 + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        self.xdot = v0 + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
