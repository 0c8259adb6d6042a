"""Back on the path: position feedback into the reference (beyond the paper; off in ``paper``).

DA3C tracks a *velocity* reference, so every transient (saturation, a fault, an adaptation
phase) leaves a permanent position offset. This module shapes the team's reference input so that
the reference velocity becomes

    ẋ_r = ẋ_des + w,    w = sat_{v_max}(K_p (x_des − x))          (x, y only)

without touching the controllers: the reference input that makes the nominal reference model
``eqn:reference_model`` (M* ẍ* + D* ẋ* = F_t*) produce ẋ_r is

    F_r = F_t* + M* ẇ + D* w,    ẇ = K_p (ẋ_des − ẋ) while w is not saturated (else 0),

because F_t* = M* ẍ_des + D* ẋ_des for both reference kinds (``team.desired``). The reference
generator needs the object's position, which the paper's controllers do not use.

Bounded so the modified reference respects the team's capability: on each axis j,
|F_r,j| <= max(|F_t*,j|, ρ C_j) with C_j = Σ_k F_kmax,j the team's per-axis capability (the
correction never asks for more than the team can give, and never cuts what F_t* itself asks),
and |w| <= v_max.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.loop import TeamHooks


def path_feedback_input(
    F_ref: FloatArray,
    pos_err: FloatArray,
    vel_err: FloatArray,
    mass_nom: float,
    mu_nom: float,
    gain: float,
    capability: FloatArray,
    v_max: float = 0.05,
    rho: float = 0.9,
) -> FloatArray:
    """The reference input F_r (3,) [N, N, N m] with position feedback (module docstring).

    Args:
        F_ref: (3,) F_t* at this step [N, N, N m].
        pos_err: (2,) x_des − x [m]; vel_err: (2,) ẋ_des − ẋ [m/s] (x, y).
        mass_nom: m* [kg]; mu_nom: µ_l* [N s/m] (the controllers' nominal object).
        gain: K_p [1/s] (0: F_r = F_t*).
        capability: (2,) [N] the team's per-axis capability Σ_k F_kmax.
        v_max: [m/s] bound of the velocity correction |w|.
        rho: fraction of the capability the corrected reference may use.
    """
    F = as_array(F_ref, "F_ref", ndim=1, shape=(3,))
    e = as_array(pos_err, "pos_err", ndim=1, shape=(2,))
    de = as_array(vel_err, "vel_err", ndim=1, shape=(2,))
    C = as_array(capability, "capability", ndim=1, shape=(2,))
    if not gain >= 0.0 or not v_max > 0.0 or not 0.0 < rho <= 1.0:
        raise InvalidInputError("gain", "gain >= 0, v_max > 0, 0 < rho <= 1", (gain, v_max, rho))
    if gain == 0.0:
        return F.copy()
    w = gain * e
    n = float(np.linalg.norm(w))
    if n > v_max:
        w *= v_max / n
        dw = np.zeros(2)
    else:
        dw = gain * de
    out = F.copy()
    lim = np.maximum(np.abs(F[:2]), rho * C)
    out[:2] = np.clip(F[:2] + mass_nom * dw + mu_nom * w, -lim, lim)
    return out


class PathFeedback(TeamHooks):
    """Team-loop hook: the reference input of step k with position feedback (module docstring).

    ``reference_input(k, t, F_ref, setup)`` returns F_r from the true object's pose and
    velocity, the desired pose and velocity of the setup's reference and the team's initial per-axis
    capability Σ_k F_kmax(0) (``setup.F_lim0``); the nominal m*, µ_l* are the controllers'.
    """

    def __init__(self, gain: float, v_max: float = 0.05, rho: float = 0.9) -> None:
        if not gain >= 0.0:
            raise InvalidInputError("gain", "a non-negative position gain [1/s]", gain)
        if not v_max > 0.0 or not 0.0 < rho <= 1.0:
            raise InvalidInputError("gain", "v_max > 0 and 0 < rho <= 1", (v_max, rho))
        self.gain = float(gain)
        self.v_max = float(v_max)
        self.rho = float(rho)

    def reference_input(self, k: int, t: float, F_ref: FloatArray, setup: Any) -> FloatArray:
        ref, plant = setup.ref, setup.plant
        nominal = setup.scenario.nominal_object
        cap = np.sum(setup.F_lim0, axis=0)
        return path_feedback_input(
            F_ref,
            ref.pos_des[k, :2] - plant.pose[:2],
            ref.xdot_des[k, :2] - plant.xdot[:2],
            nominal.mass,
            nominal.mu_l,
            self.gain,
            cap,
            self.v_max,
            self.rho,
        )
