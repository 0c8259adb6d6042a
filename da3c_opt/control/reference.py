"""Reference model of the object (``eqn:reference_model``, ``eqn:modified reference model``).

From nominal parameters (m_o*, I_o*, µ_l*, µ_r*):

    A* = −M_o*⁻¹ D*   (Hurwitz when the friction is positive),    B* = M_o*⁻¹,
    N_cg = [−m_o* g ; ω_o × (I_o* ω_o)]   (zeros for a planar object),

    ẍ_o* = A* ẋ_o* + B* (F_t* + Σ_k K_fkᵀ ΔF_k − N_cg)            (modified reference)

with Σ_k K_fkᵀ ΔF_k = 0 giving the unmodified ``eqn:reference_model``. The reference input F_t*
(d,) [N, N·m] is the wrench the nominal object needs to follow the desired trajectory
(:meth:`ReferenceModel.reference_input`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_vector
from da3c_opt.control.lyapunov import check_hurwitz
from da3c_opt.control.object_model import (
    ObjectParams,
    friction_matrix,
    generalized_mass,
    nonlinear_term,
    state_dim,
)
from da3c_opt.errors import InvalidInputError


@dataclass(frozen=True)
class ReferenceModel:
    """A*, B* (d, d) of the nominal object and how to evaluate N_cg.

    Build with :meth:`from_params`.
    """

    A_star: FloatArray
    B_star: FloatArray
    nominal: ObjectParams
    planar: bool

    @classmethod
    def from_params(cls, nominal: ObjectParams, planar: bool) -> ReferenceModel:
        """A* = −M*⁻¹ D*, B* = M*⁻¹ from the nominal parameters (``eqn:reference_model``).

        Raises:
            InvalidInputError: A* is not Hurwitz (zero friction); names ``nominal.mu_l`` or
                ``nominal.mu_r``.
        """
        if not isinstance(nominal, ObjectParams):
            raise InvalidInputError("nominal", "an ObjectParams", nominal)
        if nominal.mu_l <= 0.0:
            raise InvalidInputError("nominal.mu_l", "mu_l > 0 so that A* is Hurwitz", nominal.mu_l)
        if nominal.mu_r <= 0.0:
            raise InvalidInputError("nominal.mu_r", "mu_r > 0 so that A* is Hurwitz", nominal.mu_r)
        M = generalized_mass(nominal, planar)
        B = np.asarray(np.linalg.inv(M), dtype=float)
        A = -B @ friction_matrix(nominal, planar)
        check_hurwitz(A)
        return cls(A_star=A, B_star=B, nominal=nominal, planar=planar)

    @property
    def d(self) -> int:
        """State dimension d (3 planar, 6 spatial)."""
        return state_dim(self.planar)

    def n_cg(self, xdot_o: Any) -> FloatArray:
        """N_cg (d,) at the measured object velocity, with the nominal mass and inertia."""
        return nonlinear_term(self.nominal, xdot_o, self.planar)

    def accel(
        self,
        xdot_ref: Any,
        F_ref: Any,
        n_cg: Any | None = None,
        deficiency_wrench: Any | None = None,
    ) -> FloatArray:
        """ẍ_o* (d,) of the (modified) reference model.

        Args:
            xdot_ref: (d,) reference state ẋ_o*.
            F_ref: (d,) reference input F_t* [N, N·m].
            n_cg: (d,) N_cg (default zeros).
            deficiency_wrench: (d,) Σ_k K_fkᵀ ΔF_k (default zeros: ``eqn:reference_model``).
        """
        d = self.d
        x = as_vector(xdot_ref, "xdot_ref", d)
        u = as_vector(F_ref, "F_ref", d).copy()
        if deficiency_wrench is not None:
            u += as_vector(deficiency_wrench, "deficiency_wrench", d)
        if n_cg is not None:
            u -= as_vector(n_cg, "n_cg", d)
        return self.A_star @ x + self.B_star @ u

    def reference_input(
        self, xdot_des: Any, xddot_des: Any, xdot_o: Any | None = None
    ) -> FloatArray:
        """F_t* (d,) = B*⁻¹ (ẍ_des − A* ẋ_des) + N_cg: the input that makes the reference model
        follow a desired trajectory (solving ``eqn:reference_model`` for F_t*).

        Args:
            xdot_des, xddot_des: (d,) desired velocity [m/s, rad/s] and acceleration.
            xdot_o: (d,) velocity at which N_cg is evaluated (default: xdot_des).
        """
        d = self.d
        v = as_vector(xdot_des, "xdot_des", d)
        a = as_vector(xddot_des, "xddot_des", d)
        n = self.n_cg(v if xdot_o is None else xdot_o)
        M = generalized_mass(self.nominal, self.planar)
        return M @ (a - self.A_star @ v) + n


__all__ = ["ReferenceModel"]
