"""Rigid object carried by the team: parameters, dynamics and grasp maps.

Implements the object's equation of motion ``eqn:target_dynamic_equation``

    [m_o v̇_o ; I_o ω̇_o + ω_o × (I_o ω_o)] = F_t + F_f + G_o,
    F_f = [−µ_l v_o ; −µ_r ω_o],   G_o = [m_o g ; 0],

for a spatial object (state ẋ_o = [v_o, ω_o], d = 6) and for a planar one moving on a horizontal
plane (state ẋ_o = [v_x, v_y, ω_z], d = 3, gravity balanced by the plane and ω × Iω = 0).

The wrench F_t on the object is the sum of the robots' forces mapped by the grasp matrix of
``eqn:pre vel constraint between target and arms``: G_pk = [[E3, 0], [r_k^×, E3]] maps a robot
wrench at the grasp point to the object wrench at its centre of mass (ẋ_k = G_pkᵀ ẋ_o).
:func:`grasp_wrench_map` returns the columns of G_pk that the robot can actuate: planar
(fx, fy) → (fx, fy, τz); spatial force (fx, fy, fz) → (f, r × f); spatial wrench → all six.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_spd, as_vector
from da3c_opt.errors import InvalidInputError


def skew(r: Any) -> FloatArray:
    """The cross-product matrix r^× (3, 3) with r^× a = r × a."""
    x, y, z = (float(v) for v in r)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a: Any, b: Any) -> FloatArray:
    """a × b for two (3,) vectors (plain float arithmetic; np.cross is ~20× slower here)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


@dataclass(frozen=True)
class ObjectParams:
    """Inertial and friction parameters of the carried object (true or nominal).

    Attributes:
        mass: m_o [kg], > 0.
        inertia: I_o [kg·m²]: a positive scalar (planar: the z inertia; spatial: I·E3) or an SPD
            (3, 3) matrix (spatial only; a planar problem uses its [2, 2] entry).
        mu_l: linear viscous friction µ_l [N·s/m], >= 0 (> 0 for a Hurwitz reference model).
        mu_r: rotational viscous friction µ_r [N·m·s/rad], >= 0.
        gravity: g (3,) [m/s²], default (0, 0, −9.81); ignored by planar problems.
    """

    mass: float
    inertia: Any
    mu_l: float
    mu_r: float
    gravity: Any = field(default=(0.0, 0.0, -9.81))

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", as_positive_scalar(self.mass, "mass"))
        if np.ndim(self.inertia) == 0:
            object.__setattr__(self, "inertia", as_positive_scalar(self.inertia, "inertia"))
        else:
            object.__setattr__(self, "inertia", as_spd(self.inertia, "inertia", 3))
        object.__setattr__(self, "mu_l", as_positive_scalar(self.mu_l, "mu_l", allow_zero=True))
        object.__setattr__(self, "mu_r", as_positive_scalar(self.mu_r, "mu_r", allow_zero=True))
        object.__setattr__(self, "gravity", as_vector(self.gravity, "gravity", 3))

    @property
    def inertia_matrix(self) -> FloatArray:
        """I_o as a (3, 3) matrix [kg·m²]."""
        if isinstance(self.inertia, float):
            return self.inertia * np.eye(3)
        return np.array(self.inertia, dtype=float)

    @property
    def inertia_z(self) -> float:
        """The z-axis inertia [kg·m²] used by planar problems."""
        if isinstance(self.inertia, float):
            return self.inertia
        return float(self.inertia[2, 2])

    def scaled(self, factor: float) -> ObjectParams:
        """Mass, inertia and both friction coefficients multiplied by ``factor`` (e.g. 0.8)."""
        f = as_positive_scalar(factor, "factor")
        return ObjectParams(
            mass=self.mass * f,
            inertia=self.inertia * f,
            mu_l=self.mu_l * f,
            mu_r=self.mu_r * f,
            gravity=self.gravity,
        )


def state_dim(planar: bool) -> int:
    """d: 3 for a planar object (v_x, v_y, ω_z), 6 for a spatial one (v, ω)."""
    return 3 if planar else 6


def generalized_mass(params: ObjectParams, planar: bool) -> FloatArray:
    """M_o (d, d): diag(m, m, I_z) planar, blockdiag(m E3, I_o) spatial."""
    if planar:
        return np.diag([params.mass, params.mass, params.inertia_z])
    M = np.zeros((6, 6))
    M[:3, :3] = params.mass * np.eye(3)
    M[3:, 3:] = params.inertia_matrix
    return M


def friction_matrix(params: ObjectParams, planar: bool) -> FloatArray:
    """D (d, d) with F_f = −D ẋ_o: diag(µ_l, µ_l, µ_r) planar, diag(µ_l E3, µ_r E3) spatial."""
    if planar:
        return np.diag([params.mu_l, params.mu_l, params.mu_r])
    return np.diag([params.mu_l] * 3 + [params.mu_r] * 3)


def _check_params(params: Any) -> None:
    if not isinstance(params, ObjectParams):
        raise InvalidInputError("params", "an ObjectParams", params)


def _check_state(xdot: Any, name: str, d: int) -> FloatArray:
    return as_vector(xdot, name, d)


def planar_object_accel(params: ObjectParams, xdot: Any, wrench: Any) -> FloatArray:
    """ẍ_o (3,) = [v̇_x, v̇_y, ω̇_z] of a planar object (``eqn:target_dynamic_equation``).

    Args:
        params: the object's (true) parameters.
        xdot: (3,) [m/s, m/s, rad/s] current velocity.
        wrench: (3,) [N, N, N·m] total external wrench (f_x, f_y, τ_z) from the robots.
    """
    _check_params(params)
    v = _check_state(xdot, "xdot", 3)
    w = _check_state(wrench, "wrench", 3)
    return np.array(
        [
            (w[0] - params.mu_l * v[0]) / params.mass,
            (w[1] - params.mu_l * v[1]) / params.mass,
            (w[2] - params.mu_r * v[2]) / params.inertia_z,
        ]
    )


def spatial_object_accel(params: ObjectParams, xdot: Any, wrench: Any) -> FloatArray:
    """ẍ_o (6,) = [v̇, ω̇] of a spatial object with gravity (``eqn:target_dynamic_equation``).

    Args:
        xdot: (6,) [m/s, rad/s] = [v_o, ω_o] in the world frame.
        wrench: (6,) [N, N·m] total external wrench about the centre of mass.
    """
    _check_params(params)
    x = _check_state(xdot, "xdot", 6)
    w = _check_state(wrench, "wrench", 6)
    v, om = x[:3], x[3:]
    inertia = params.inertia_matrix
    lin = (w[:3] - params.mu_l * v) / params.mass + params.gravity
    ang = np.linalg.solve(inertia, w[3:] - params.mu_r * om - cross3(om, inertia @ om))
    return np.concatenate([lin, ang])


def object_accel(params: ObjectParams, xdot: Any, wrench: Any, planar: bool) -> FloatArray:
    """Dispatch to :func:`planar_object_accel` or :func:`spatial_object_accel`."""
    if planar:
        return planar_object_accel(params, xdot, wrench)
    return spatial_object_accel(params, xdot, wrench)


def planar_rk4_step(
    state: Sequence[Any],
    wrench: tuple[Any, Any, Any, Any],
    coefficients: tuple[Any, Any, Any, Any],
    dt: Any,
    cos: Callable[[Any], Any],
    sin: Callable[[Any], Any],
) -> list[Any]:
    """One RK4 step of the planar object under forces held over the step
    (``eqn:target_dynamic_equation``, d = 3), generic over the number type (floats for the
    numeric plant, CasADi expressions for the generated team step, with their ``cos``/``sin``).

    Args:
        state: (x, y, θ, v_x, v_y, ω) [m, m, rad, m/s, m/s, rad/s].
        wrench: (Σf_x, Σf_y, a1, a2) with the moment of the world-fixed forces at grasp points
            rotating with θ being τ(θ) = cos θ · a1 − sin θ · a2 [N, N, N·m, N·m].
        coefficients: (1/m [1/kg], 1/I [1/(kg·m²)], µ_l [N·s/m], µ_r [N·m·s/rad]).
        dt: the step [s].

    Returns:
        The state after dt, in the order of ``state``.
    """
    px, py, th, vx, vy, om = state
    fsx, fsy, a1, a2 = wrench
    inv_m, inv_i, mu_l, mu_r = coefficients
    h = 0.5 * dt
    ax1, ay1 = (fsx - mu_l * vx) * inv_m, (fsy - mu_l * vy) * inv_m
    aw1 = (cos(th) * a1 - sin(th) * a2 - mu_r * om) * inv_i
    vx2, vy2, w2, th2 = vx + h * ax1, vy + h * ay1, om + h * aw1, th + h * om
    ax2, ay2 = (fsx - mu_l * vx2) * inv_m, (fsy - mu_l * vy2) * inv_m
    aw2 = (cos(th2) * a1 - sin(th2) * a2 - mu_r * w2) * inv_i
    vx3, vy3, w3, th3 = vx + h * ax2, vy + h * ay2, om + h * aw2, th + h * w2
    ax3, ay3 = (fsx - mu_l * vx3) * inv_m, (fsy - mu_l * vy3) * inv_m
    aw3 = (cos(th3) * a1 - sin(th3) * a2 - mu_r * w3) * inv_i
    vx4, vy4, w4, th4 = vx + dt * ax3, vy + dt * ay3, om + dt * aw3, th + dt * w3
    ax4, ay4 = (fsx - mu_l * vx4) * inv_m, (fsy - mu_l * vy4) * inv_m
    aw4 = (cos(th4) * a1 - sin(th4) * a2 - mu_r * w4) * inv_i
    s6 = dt / 6.0
    return [
        px + s6 * (vx + 2 * vx2 + 2 * vx3 + vx4),
        py + s6 * (vy + 2 * vy2 + 2 * vy3 + vy4),
        th + s6 * (om + 2 * w2 + 2 * w3 + w4),
        vx + s6 * (ax1 + 2 * ax2 + 2 * ax3 + ax4),
        vy + s6 * (ay1 + 2 * ay2 + 2 * ay3 + ay4),
        om + s6 * (aw1 + 2 * aw2 + 2 * aw3 + aw4),
    ]


def grasp_point(r_k: Any, name: str = "grasp") -> tuple[FloatArray, bool]:
    """Validate a grasp point r_k [m] (2,) planar or (3,) spatial; returns (r_k, planar)."""
    r = as_array(r_k, name, ndim=1)
    if r.shape[0] not in (2, 3):
        raise InvalidInputError(name, f"a (2,) planar or (3,) spatial grasp point, got {r.shape}")
    return r, r.shape[0] == 2


def grasp_wrench_map(r_k: Any, planar: bool, wrench: bool = False) -> FloatArray:
    """G_k (d, f): object wrench at the centre of mass produced by robot k's force at r_k.

    The actuated columns of the grasp matrix G_pk (``eqn:pre vel constraint between target and
    arms``).

    Args:
        r_k: (2,) planar or (3,) spatial, vector from the object's centre of mass to the grasp
            point [m] (world frame).
        planar: True → (3, 2) map [[1, 0], [0, 1], [−r_y, r_x]];
            False → (6, 3) [[E3], [r^×]] (or (6, 6) [[E3, 0], [r^×, E3]] with ``wrench``).
        wrench: spatial only: the robot applies a full wrench (f = 6) instead of a force (f = 3).
    """
    r = as_array(r_k, "r_k", ndim=1)
    if planar:
        if r.shape != (2,):
            raise InvalidInputError("r_k", f"a (2,) planar grasp point, got {r.shape}", r_k)
        return np.array([[1.0, 0.0], [0.0, 1.0], [-r[1], r[0]]])
    if r.shape != (3,):
        raise InvalidInputError("r_k", f"a (3,) spatial grasp point, got {r.shape}", r_k)
    G = np.zeros((6, 6 if wrench else 3))
    G[:3, :3] = np.eye(3)
    G[3:, :3] = skew(r)
    if wrench:
        G[3:, 3:] = np.eye(3)
    return G


def input_matrix(params: ObjectParams, r_k: Any, planar: bool, wrench: bool = False) -> FloatArray:
    """B_k (d, f) = M_o⁻¹ G_k of ``eqn:actual_model`` for the given parameters.

    With the true parameters this is the unknown B_k; with nominal ones it is the estimate each
    controller uses in its adaptive law.
    """
    M = generalized_mass(params, planar)
    return np.asarray(np.linalg.solve(M, grasp_wrench_map(r_k, planar, wrench)), dtype=float)


def nonlinear_term(params: ObjectParams, xdot: Any, planar: bool) -> FloatArray:
    """N_cg (d,) = [−m g ; ω × (I ω)] of ``eqn:reference_model`` (planar: zeros(3))."""
    if planar:
        return np.zeros(3)
    x = as_vector(xdot, "xdot", 6)
    om = x[3:]
    inertia = params.inertia_matrix
    return np.concatenate([-params.mass * params.gravity, cross3(om, inertia @ om)])


__all__ = [
    "ObjectParams",
    "cross3",
    "friction_matrix",
    "generalized_mass",
    "grasp_point",
    "grasp_wrench_map",
    "input_matrix",
    "nonlinear_term",
    "object_accel",
    "planar_object_accel",
    "skew",
    "spatial_object_accel",
    "state_dim",
]
