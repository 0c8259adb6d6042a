"""Validated directional-capability problem data shared by every backend."""

from __future__ import annotations

import math
from operator import lt
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, unit_floats
from da3c_opt.errors import UnboundedError
from da3c_opt.geometry.polytopes import bias_feasible, jacobian_and_scale, torque_limits

#: Jᵀ d counts as zero when max |Jᵀ d| <= this times max |J| (a relative test: a tiny but
#: non-degenerate J is fine)
ZERO_GAIN_RTOL = 1e-12


class _ArrayOf:
    """Read-only attribute: the float list attribute ``source`` as an array, built on first use
    and kept in the instance's ``_arr`` cache."""

    def __init__(self, source: str, doc: str) -> None:
        self.source = source
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: Any = None) -> Any:
        if obj is None:
            return self
        arr = obj._arr.get(self.name)
        if arr is None:
            arr = obj._arr[self.name] = np.array(getattr(obj, self.source))
        return arr


class DirectionalProblem:
    """max α  s.t.  tau_lo <= Jᵀ (α d) + bias <= tau_hi,  α >= 0   (``eq:maximum_force``).

    The paper maximises ‖F‖ subject to F ∥ F_t (``eqn:direction_constraint``: F_t× F = 0). We read
    it as same-sense, F = α d with α >= 0 and d = F_t / ‖F_t‖: the force the robot can push *along*
    the task direction. ``two_sided`` problems also allow α <= 0 and return the larger of the two.

    Attributes:
        J: (m, n); g = Jᵀ d: (n,); d: (m,) unit direction; lo, hi, bias: (n,) [N·m] (arrays,
        built on first use). ``d_list``, ``g_list``, ``lo_list``, ``hi_list``, ``bias_list``: the
        same as Python floats (what the closed form reads).
    """

    __slots__ = ("J", "g", "d_list", "g_list", "lo_list", "hi_list", "bias_list", "_arr")

    def __init__(
        self,
        J: FloatArray,
        g: FloatArray,
        d: list[float],
        lo: list[float],
        hi: list[float],
        bias: list[float],
        g_list: list[float] | None = None,
    ) -> None:
        self.J = J
        self.g = g
        self.d_list = d
        self.g_list: list[float] = g.tolist() if g_list is None else g_list
        self.lo_list = lo
        self.hi_list = hi
        self.bias_list = bias
        self._arr: dict[str, FloatArray] = {}

    d = _ArrayOf("d_list", "(m,) unit direction.")
    lo = _ArrayOf("lo_list", "(n,) lower torque limits [N·m].")
    hi = _ArrayOf("hi_list", "(n,) upper torque limits [N·m].")
    bias = _ArrayOf("bias_list", "(n,) dynamics bias [N·m].")

    @property
    def m(self) -> int:
        return int(self.J.shape[0])

    @property
    def n(self) -> int:
        return int(self.J.shape[1])


#: float64, the dtype of the arrays the fast path of :func:`directional_problem` takes
_F64 = np.dtype(np.float64)


def _fast_problem(
    J: Any, tau_max: Any, direction: Any, bias: Any, tau_min: Any
) -> DirectionalProblem | None:
    """The problem for float64 ndarray inputs that pass every check of the general path, in
    fewer operations; ``None`` when any input is of another kind or any check could fail, so
    that every error (and every unusual input) is left to the general path.

    Same values as the general path: the same ``tolist``, ``math.hypot`` normalisation,
    ``np.vdot`` scale and ``np.dot`` gains.
    """
    if tau_min is not None or type(J) is not np.ndarray or J.ndim != 2 or J.dtype != _F64:
        return None
    m, n = J.shape
    if not (
        1 <= m <= 6
        and n
        and type(tau_max) is np.ndarray
        and tau_max.shape == (n,)
        and tau_max.dtype == _F64
        and type(direction) is np.ndarray
        and direction.shape == (m,)
        and direction.dtype == _F64
    ):
        return None
    if bias is None:
        b = [0.0] * n
    elif type(bias) is np.ndarray and bias.shape == (n,) and bias.dtype == _F64:
        b = bias.tolist()
    else:
        return None
    hi = tau_max.tolist()
    dl = direction.tolist()
    sq = float(np.vdot(J, J))
    sh = sum(hi)
    norm = math.hypot(*dl)  # finite only when every entry is
    # finite J; finite limits whose span Σ(hi − lo) = 2 Σ hi does not overflow; a finite
    # non-zero direction; |bias| < tau_max on every joint (so the limits are positive and the
    # bias is finite, with a finite sum); a bias at a limit is left to the general path
    if not (
        math.isfinite(sq)
        and math.isfinite(sh + sh)
        and 1e-12 < norm < math.inf
        and all(map(lt, map(abs, b), hi))
    ):
        return None
    d = [x / norm for x in dl]
    da = np.array(d)
    g = np.dot(da, J)  # Jᵀ d, (n,)
    gl = g.tolist()
    # max |g| >= ‖g‖₂ / √n: clearly above the zero-gain threshold, else the general path decides
    if math.hypot(*gl) <= 3.0 * ZERO_GAIN_RTOL * math.sqrt(n * sq):
        return None
    p = DirectionalProblem(J, g, d, [-h for h in hi], hi, b, gl)
    p._arr["d"] = da
    return p


def directional_problem(
    J: Any, tau_max: Any, direction: Any, bias: Any = None, tau_min: Any = None
) -> DirectionalProblem:
    """Validate the inputs of a directional-capability problem.

    Small vectors are checked as Python floats (a few list operations instead of numpy
    reductions); the checks and messages are those of :mod:`da3c_opt._validate`. Float64
    ndarray inputs that pass every check take a shorter path with the same values.

    Raises:
        InvalidInputError: shapes, NaN/inf, out-of-range or non-positive limits, a zero direction.
        InfeasibleError: the bias already exceeds the torque limits.
        UnboundedError: Jᵀ d = 0 — the force along d costs no torque.
    """
    fast = _fast_problem(J, tau_max, direction, bias, tau_min)
    if fast is not None:
        return fast
    Jm, scale = jacobian_and_scale(J)
    m, n = Jm.shape
    d = unit_floats(direction, "direction", m)
    lo, hi, b = torque_limits(n, tau_max, bias, tau_min)
    bias_feasible(lo, hi, b)
    g = np.dot(d, Jm)  # Jᵀ d, (n,)
    gl = g.tolist()
    if max(map(abs, gl)) <= ZERO_GAIN_RTOL * scale:
        raise UnboundedError(
            "J",
            "Jᵀ d = 0: the force along this direction costs no joint torque (rank-deficient J), "
            "the capability is unbounded",
            direction=np.array(d),
        )
    return DirectionalProblem(Jm, g, d, lo, hi, b, gl)
