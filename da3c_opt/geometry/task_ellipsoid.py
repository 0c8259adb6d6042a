"""The nominal task ellipsoid (paper Sec. III-A, ``eqn:ellipsoid_representation`` …
``eqn:nominal_task_ellipsoid``).

A prolate spheroid {c_e = C c_s : ‖c_s‖ <= 1} with C = R_r R_s, R_s = diag(l_x, l_y, l_z),
l_x = 1 along the desired force F_t and l_y = l_z = c_f l_x, c_f ∈ (0, 1]. R_r rotates the first
axis a_x = e_1 onto F_t (angle-axis, the paper's equation between the two labels):

    u = (F_t × a_x) / ‖F_t × a_x‖,  φ = acos(F_t·a_x / ‖F_t‖),
    R_r = E_3 cos φ + (1 − cos φ) u uᵀ + u^× sin φ.

The matrix of the ellipsoid is M_t = C Cᵀ (``eqn:nominal_task_ellipsoid``), unitless; it equals
c_f² I + (1 − c_f²) d dᵀ with d = F_t / ‖F_t‖, whatever rotation maps a_x to d.

Departures from the paper, and the cases it leaves open:

* Sign of the rotation. With u = F_t × a_x as printed, the right-handed Rodrigues rotation by φ
  about u maps a_x *away* from F_t (onto the mirror image), so we rotate by −φ about that u
  (equivalently by φ about a_x × F_t). The resulting R_r satisfies R_r a_x = F_t/‖F_t‖.
* F_t along a_x (φ = 0, u undefined): R_r = I.
* F_t opposite to a_x (φ = π, u undefined): any axis ⟂ a_x gives a rotation by π; we take
  u = e_z (3-D), which also keeps 2-D rotations in the plane. M_t does not depend on the choice.
* c_f = 1: the ellipsoid is the unit sphere, M_t = I, for any F_t including zero.
  A zero F_t with c_f < 1 has no direction and raises :class:`InvalidInputError`.
* 2-D (planar arms): the same construction in the plane, R_r the 2×2 rotation by the angle of
  F_t (the top-left block of the 3-D R_r about e_z).
* 6-D (wrench space [f; n]): block-diagonal, no force–moment coupling. The force block is the
  3-D nominal ellipsoid of the force part F_t[:3]; the moment block is the 3-D nominal ellipsoid
  of the moment part F_t[3:] when F_t has 6 entries and a non-zero moment part, otherwise the
  isotropic c_f² I₃ (axes c_f: no moment is demanded, so no direction is favoured and every
  moment axis gets the short length). A zero force part next to a non-zero moment gets the
  isotropic c_f² I₃ force block likewise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_vector
from da3c_opt.errors import InvalidInputError

_ZERO_TOL = 1e-12  # [N] below this ‖F_t‖ the direction is undefined


@dataclass(frozen=True)
class NominalTaskEllipsoid:
    """The nominal task ellipsoid and the pieces of its construction.

    Attributes:
        matrix: (dim, dim) SPD matrix M_t = C Cᵀ (unitless).
        transform: (dim, dim) C = R_r R_s mapping the unit ball onto the ellipsoid.
        rotation: (dim, dim) R_r (proper rotation, R_r e_1 = F_t/‖F_t‖).
        lengths: (dim,) principal semi-axis lengths (diagonal of R_s): 1 then c_f ….
        direction: (dim,) unit direction of the long axis (e_1 for a sphere with zero F_t).
        c_f: the shape coefficient c_f ∈ (0, 1].
    """

    matrix: FloatArray
    transform: FloatArray
    rotation: FloatArray
    lengths: FloatArray
    direction: FloatArray
    c_f: float


def _skew(u: FloatArray) -> FloatArray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


def rotation_from_x(F: FloatArray) -> FloatArray:
    """Rotation R (3, 3) with R e_1 = F/‖F‖ by the paper's angle-axis formula (see module doc).

    Robust at φ = 0 (identity) and φ = π (rotation by π about e_z, or e_y if F is along e_z —
    impossible here since F ∥ −e_1). F must be non-zero.
    """
    a_x = np.array([1.0, 0.0, 0.0])
    d = F / np.linalg.norm(F)
    c = float(np.clip(d @ a_x, -1.0, 1.0))
    cross = np.cross(d, a_x)  # F_t × a_x (paper's u before normalising)
    s_norm = float(np.linalg.norm(cross))
    if s_norm < 1e-12:
        if c > 0.0:
            return np.eye(3)
        u = np.array([0.0, 0.0, 1.0])  # any axis ⟂ a_x; rotation by π
        return -np.eye(3) + 2.0 * np.outer(u, u)
    u = cross / s_norm
    phi = float(np.arctan2(s_norm, c))  # = acos(c), accurate near 0 and π
    # Rodrigues by -φ about u = F×a_x  (= +φ about a_x×F): maps a_x onto d.
    R = np.cos(phi) * np.eye(3) + (1.0 - np.cos(phi)) * np.outer(u, u) - np.sin(phi) * _skew(u)
    return R


def _block(F: FloatArray, c_f: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(R_r, lengths, direction) of a 2-D or 3-D block for a non-zero F (dim 2 or 3)."""
    dim = F.size
    F3 = np.zeros(3)
    F3[:dim] = F
    R3 = rotation_from_x(F3)
    R = R3[:dim, :dim]
    lengths = np.full(dim, c_f)
    lengths[0] = 1.0
    return R, lengths, F / np.linalg.norm(F)


def nominal_task_ellipsoid_full(F_t: Any, c_f: float, dim: int) -> NominalTaskEllipsoid:
    """The nominal task ellipsoid with its construction (see module doc for every case).

    Implements ``eqn:ellipsoid_representation`` … ``eqn:nominal_task_ellipsoid``.

    Args:
        F_t: desired force on the object [N]: (2,) for dim 2, (3,) for dim 3, (3,) or (6,)
            (force then moment [N·m]) for dim 6. Only its direction matters.
        c_f: ratio of the short to the long axis, 0 < c_f <= 1 (1: sphere).
        dim: 2, 3 or 6.

    Raises:
        InvalidInputError: bad ``dim``, ``c_f`` outside (0, 1], ``F_t`` of the wrong size or not
            finite, or ``F_t`` zero while ``c_f`` < 1.
    """
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or int(dim) not in (2, 3, 6):
        raise InvalidInputError("dim", "2, 3 or 6", dim)
    dim = int(dim)
    if isinstance(c_f, bool):
        raise InvalidInputError("c_f", "a number in (0, 1]", c_f)
    try:
        cf = float(c_f)
    except (TypeError, ValueError):
        raise InvalidInputError("c_f", "a number in (0, 1]", c_f) from None
    if not (np.isfinite(cf) and 0.0 < cf <= 1.0):
        raise InvalidInputError("c_f", "a number in (0, 1]", c_f)
    if dim == 6:
        F = as_vector(F_t, "F_t")
        if F.size not in (3, 6):
            raise InvalidInputError("F_t", f"shape (3,) or (6,) for dim 6, got {F.shape}", F_t)
    else:
        F = as_vector(F_t, "F_t", dim)
    if np.linalg.norm(F) <= _ZERO_TOL and cf < 1.0:
        raise InvalidInputError(
            "F_t", "a non-zero desired force when c_f < 1 (its direction sets the long axis)", F_t
        )

    if dim == 6:
        parts = [F[:3], F[3:] if F.size == 6 else np.zeros(3)]
        R = np.zeros((6, 6))
        lengths = np.empty(6)
        direction = np.zeros(6)
        for b, part in enumerate(parts):
            sl = slice(3 * b, 3 * b + 3)
            if np.linalg.norm(part) <= _ZERO_TOL:
                R[sl, sl] = np.eye(3)
                lengths[sl] = cf
            else:
                Rb, lb, db = _block(part, cf)
                R[sl, sl] = Rb
                lengths[sl] = lb
                direction[sl] = db
        nrm = np.linalg.norm(direction)
        direction = direction / nrm if nrm > 0 else np.eye(6)[0]
    elif np.linalg.norm(F) <= _ZERO_TOL:  # sphere with no direction (c_f == 1)
        R = np.eye(dim)
        lengths = np.ones(dim)
        direction = np.eye(dim)[0]
    else:
        R, lengths, direction = _block(F, cf)
    C = R * lengths  # R_r R_s (R_s diagonal)
    M = C @ C.T
    return NominalTaskEllipsoid(
        matrix=0.5 * (M + M.T),
        transform=C,
        rotation=R,
        lengths=lengths,
        direction=direction,
        c_f=cf,
    )


def nominal_task_ellipsoid(F_t: Any, c_f: float, dim: int) -> FloatArray:
    """M_t = C Cᵀ (dim, dim), the nominal task ellipsoid's SPD matrix (unitless).

    ``eqn:nominal_task_ellipsoid``; long axis (length 1) along ``F_t``, the others c_f. See
    :func:`nominal_task_ellipsoid_full` for arguments, the edge cases and the 6-D convention.
    """
    return nominal_task_ellipsoid_full(F_t, c_f, dim).matrix


__all__ = [
    "NominalTaskEllipsoid",
    "nominal_task_ellipsoid",
    "nominal_task_ellipsoid_full",
    "rotation_from_x",
]
