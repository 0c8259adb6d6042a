"""Desired references of the team experiments: the reference input F_t*(t) and desired velocity.

Two kinds (``[reference]`` of a scenario file):

* ``"force"`` (E2): F_t*(t) = a · sin(ω t + φ) is given; the desired velocity ẋ_d is the nominal
  reference model ``eqn:reference_model`` ẍ* = A* ẋ* + B* (F_t* − N_cg) driven by it, evaluated
  in closed form (the planar model is diagonal and linear, N_cg = 0).
* ``"circle"`` (E3, E4): the desired velocity is given, v = r ϖ (−sin ϖt, cos ϖt), ω_z = 0, and
  F_t* is the input that makes the nominal reference model produce it exactly:
  F_t* = B*⁻¹ (ẍ_d − A* ẋ_d) + N_cg = M* ẍ_d + D* ẋ_d (planar: N_cg = 0).

For the planar object A* = −M*⁻¹ D*, B* = M*⁻¹ with M* = diag(m*, m*, I*) and
D* = diag(µ_l*, µ_l*, µ_r*).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.team.scenario import PhysicalParams, ReferenceSpec


@dataclass(frozen=True)
class DesiredReference:
    """The desired (unmodified) reference of one experiment, sampled on the simulation grid.

    Attributes:
        t: (N,) [s] sample times k·dt, k = 0 … N−1.
        F_ref: (N, 3) [N, N, N m] reference input F_t*.
        xdot_des: (N, 3) [m/s, m/s, rad/s] desired object velocity.
        pos_des: (N, 3) [m, m, rad] desired object pose (integral of xdot_des from the start pose).
    """

    t: FloatArray
    F_ref: FloatArray
    xdot_des: FloatArray
    pos_des: FloatArray


def _nominal_mats(nominal: PhysicalParams) -> tuple[FloatArray, FloatArray]:
    M = np.array([nominal.mass, nominal.mass, nominal.inertia])
    D = np.array([nominal.mu_l, nominal.mu_l, nominal.mu_r])
    return M, D


def force_input(spec: ReferenceSpec, t: FloatArray) -> FloatArray:
    """F_t*(t) (N, 3) of a ``"force"`` reference."""
    tt = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
    return spec.amplitude[None, :] * np.sin(spec.omega[None, :] * tt + spec.phase[None, :])


def circle_velocity(
    spec: ReferenceSpec, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pose offset (N, 3) [m], velocity (N, 3) [m/s] and acceleration (N, 3) [m/s²] on the circle.

    v_x = −r ϖ sin ϖt, v_y = r ϖ cos ϖt, ω = 0; the pose starts at the origin
    (x = r (cos ϖt − 1), y = r sin ϖt).
    """
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    r, w = spec.radius, spec.rate
    z = np.zeros_like(tt)
    pos = np.stack([r * (np.cos(w * tt) - 1.0), r * np.sin(w * tt), z], axis=1)
    vel = np.stack([-r * w * np.sin(w * tt), r * w * np.cos(w * tt), z], axis=1)
    acc = np.stack([-r * w * w * np.cos(w * tt), -r * w * w * np.sin(w * tt), z], axis=1)
    return pos, vel, acc


def desired_reference(
    spec: ReferenceSpec, nominal: PhysicalParams, dt: float, n_steps: int, xdot0: FloatArray
) -> DesiredReference:
    """Sample the desired reference on t_k = k dt, k = 0 … n_steps − 1.

    Args:
        spec: the scenario's reference.
        nominal: the controllers' nominal object (A*, B* of ``eqn:reference_model``).
        dt: [s] step.
        n_steps: number of samples N.
        xdot0: (3,) initial desired velocity for a ``"force"`` reference (ignored for a circle).
    """
    t = np.arange(n_steps, dtype=np.float64) * dt
    M, D = _nominal_mats(nominal)
    if spec.kind == "circle":
        pos, vel, acc = circle_velocity(spec, t)
        F_ref = M[None, :] * acc + D[None, :] * vel
        return DesiredReference(t=t, F_ref=F_ref, xdot_des=vel, pos_des=pos)
    F_ref = force_input(spec, t)
    # exact solution of v' = −α v + β a sin(ωt + φ) per axis (α = D/M, β = 1/M):
    # v = v_p + (v0 − v_p(0)) e^{−αt},  v_p = β a (α sin(ωt+φ) − ω cos(ωt+φ)) / (α² + ω²)
    alpha, beta = D / M, 1.0 / M
    a, w, ph = spec.amplitude, spec.omega, spec.phase
    tt = t[:, None]
    den = alpha**2 + w**2
    den = np.where(den > 0.0, den, 1.0)
    s, c = np.sin(w * tt + ph), np.cos(w * tt + ph)
    vp = beta * a * (alpha * s - w * c) / den
    vp0 = beta * a * (alpha * np.sin(ph) - w * np.cos(ph)) / den
    xd = vp + (np.asarray(xdot0, dtype=float) - vp0) * np.exp(-alpha * tt)
    # α = 0 (no friction) on an axis: v = v0 + β a (cos φ − cos(ωt+φ)) / ω (or β a sin φ t)
    for j in np.flatnonzero(alpha == 0.0):
        if w[j] != 0.0:
            xd[:, j] = xdot0[j] + beta[j] * a[j] * (np.cos(ph[j]) - c[:, j]) / w[j]
        else:
            xd[:, j] = xdot0[j] + beta[j] * a[j] * np.sin(ph[j]) * t
    pos = np.zeros((n_steps, 3))
    pos[1:] = np.cumsum(0.5 * dt * (xd[1:] + xd[:-1]), axis=0)
    return DesiredReference(t=t, F_ref=F_ref, xdot_des=xd, pos_des=pos)
