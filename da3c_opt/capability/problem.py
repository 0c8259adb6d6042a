"""Validated directional-capability problem data shared by every backend."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from da3c_opt._validate import FloatArray, as_direction
from da3c_opt.errors import UnboundedError
from da3c_opt.geometry.polytopes import check_bias_feasible, check_jacobian, torque_bounds


@dataclass(frozen=True)
class DirectionalProblem:
    """max α  s.t.  tau_lo <= Jᵀ (α d) + bias <= tau_hi,  α >= 0   (``eq:maximum_force``).

    The paper maximises ‖F‖ subject to F ∥ F_t (``eqn:direction_constraint``: F_t× F = 0). We read
    it as same-sense, F = α d with α >= 0 and d = F_t / ‖F_t‖: the force the robot can push *along*
    the task direction. ``two_sided`` problems also allow α <= 0 and return the larger of the two.

    Attributes:
        J: (m, n); d: (m,) unit direction; g = Jᵀ d: (n,); lo, hi, bias: (n,) [N·m].
    """

    J: FloatArray
    d: FloatArray
    g: FloatArray
    lo: FloatArray
    hi: FloatArray
    bias: FloatArray

    @property
    def m(self) -> int:
        return int(self.J.shape[0])

    @property
    def n(self) -> int:
        return int(self.J.shape[1])


def directional_problem(
    J: Any, tau_max: Any, direction: Any, bias: Any = None, tau_min: Any = None
) -> DirectionalProblem:
    """Validate the inputs of a directional-capability problem.

    Raises:
        InvalidInputError: shapes, NaN/inf, non-positive limits, a zero direction.
        InfeasibleError: the bias already exceeds the torque limits.
        UnboundedError: Jᵀ d = 0 — the force along d costs no torque.
    """
    Jm = check_jacobian(J)
    m, n = Jm.shape
    d = as_direction(direction, "direction", m)
    lo, hi, b = torque_bounds(n, tau_max, bias, tau_min)
    check_bias_feasible(lo, hi, b)
    g = Jm.T @ d
    if max(g.max(), -g.min()) <= 1e-12 * max(1.0, Jm.max(), -Jm.min()):
        raise UnboundedError(
            "J",
            "Jᵀ d = 0: the force along this direction costs no joint torque (rank-deficient J), "
            "the capability is unbounded",
            direction=d,
        )
    return DirectionalProblem(J=Jm, d=d, g=g, lo=lo, hi=hi, bias=b)
