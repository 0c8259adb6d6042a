"""Closed-form directional capability: the exact ratio test, O(n) (``eq:maximum_force``).

For F = α d the joint torques are τ_i = α g_i + b_i with g = Jᵀ d. Each joint bounds α from above:

    α <= (tau_hi_i − b_i) / g_i   if g_i > 0,      α <= (tau_lo_i − b_i) / g_i   if g_i < 0,

and α* is the smallest such bound; its joint is the limiting one. Exact, no solver.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from da3c_opt._validate import OUT_OF_RANGE, FloatArray, as_array, as_flag
from da3c_opt.capability.problem import DirectionalProblem, directional_problem
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError
from da3c_opt.geometry.polytopes import check_jacobian

#: below this many joints a plain Python loop beats numpy's per-call overhead (measured ~3x at n=7)
_PY_LOOP_MAX_N = 32


def _ratio_numpy(g: FloatArray, lo: FloatArray, hi: FloatArray, b: FloatArray) -> tuple[float, int]:
    num = np.where(g > 0, hi - b, lo - b)
    bound = np.full(g.shape, np.inf)
    np.divide(num, g, out=bound, where=g != 0)
    i = int(bound.argmin())
    return float(bound[i]), i


def _ratio(g: list[float], lo: list[float], hi: list[float], b: list[float]) -> tuple[float, int]:
    """Smallest upper bound on α over the joints and its joint (first on ties); joints with
    g_i = 0 bound nothing. The four lists have the same length."""
    best = math.inf
    j = i = 0
    for gi, li, hi_i, bi in zip(g, lo, hi, b):  # noqa: B905 (same length by construction)
        if gi > 0.0:
            r = (hi_i - bi) / gi
            if r < best:
                best = r
                j = i
        elif gi < 0.0:
            r = (li - bi) / gi
            if r < best:
                best = r
                j = i
        i += 1
    return best, j


def _ratio_sided(p: DirectionalProblem, sign: float) -> tuple[float, int]:
    if len(p.g_list) > _PY_LOOP_MAX_N:
        return _ratio_numpy(sign * p.g, p.lo, p.hi, p.bias)
    g = p.g_list if sign > 0 else [-x for x in p.g_list]
    return _ratio(g, p.lo_list, p.hi_list, p.bias_list)


def solve_closed_form(p: DirectionalProblem, two_sided: bool = False) -> tuple[float, int]:
    """(α*, limiting joint) of a validated problem; with ``two_sided`` α* may be negative.

    Raises:
        InvalidInputError: α* overflows float64 (limits far beyond the gains Jᵀ d).
    """
    alpha, j = _ratio_sided(p, 1.0)
    if two_sided:
        a_neg, j_neg = _ratio_sided(p, -1.0)
        if a_neg > alpha:
            alpha, j = -a_neg, j_neg
    if not math.isfinite(alpha):
        raise InvalidInputError("tau_max", OUT_OF_RANGE + ": the maximum force overflows")
    return alpha, j


def closed_form_result(p: DirectionalProblem, two_sided: bool) -> CapabilityResult:
    """The :class:`CapabilityResult` of the ratio test on a validated problem."""
    t0 = time.perf_counter()
    alpha, j = solve_closed_form(p, two_sided)
    dt = time.perf_counter() - t0
    return CapabilityResult.fast(p.d * alpha, abs(alpha), j, "closed_form", None, dt)


def max_force_closed_form(
    J: Any,
    tau_max: Any,
    direction: Any,
    bias: Any = None,
    tau_min: Any = None,
    *,
    two_sided: bool = False,
) -> CapabilityResult:
    """Maximum force along ``direction`` by the exact ratio test (see module doc).

    Args: as :func:`~da3c_opt.capability.max_force_along` (J (m, n), tau_max (n,) [N·m],
    direction (m,), bias (n,) [N·m], tau_min (n,) [N·m], two_sided a boolean).
    """
    two = as_flag(two_sided, "two_sided")
    return closed_form_result(directional_problem(J, tau_max, direction, bias, tau_min), two)


def max_force_along_batch(
    J: Any, tau_max: Any, direction: Any, bias: Any = None
) -> tuple[FloatArray, FloatArray]:
    """Vectorised closed form over N problems (same-sense, τ_min = −τ_max).

    Args:
        J: (N, m, n) Jacobians.
        tau_max: (n,) or (N, n) limits [N·m].
        direction: (m,) or (N, m) directions (normalised here).
        bias: (N, n) or (n,) dynamics bias [N·m], default 0.

    Returns:
        (magnitudes (N,) [N], limiting joints (N,) int).

    Raises:
        InvalidInputError / InfeasibleError / UnboundedError: as the scalar version, naming the
        first offending problem index.
    """
    Jb = as_array(J, "J", ndim=3)
    N, m, n = Jb.shape
    check_jacobian(Jb[0])
    tau = as_array(tau_max, "tau_max")
    if tau.shape not in ((n,), (N, n)):
        raise InvalidInputError("tau_max", f"shape ({n},) or ({N}, {n}), got {tau.shape}")
    if np.any(tau <= 0):
        raise InvalidInputError("tau_max", "strictly positive entries")
    d = as_array(direction, "direction")
    if d.shape not in ((m,), (N, m)):
        raise InvalidInputError("direction", f"shape ({m},) or ({N}, {m}), got {d.shape}")
    with np.errstate(over="ignore"):
        dn = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.isfinite(dn).all():  # a square overflowed: scale by the largest |entry| first
        big = np.abs(d).max(axis=-1, keepdims=True)
        dn = big * np.linalg.norm(d / np.where(big > 0.0, big, 1.0), axis=-1, keepdims=True)
    if np.any(dn <= 1e-12):
        raise InvalidInputError("direction", "non-zero directions")
    d = d / dn
    b = np.zeros((N, n)) if bias is None else as_array(bias, "bias")
    if b.shape not in ((n,), (N, n)):
        raise InvalidInputError("bias", f"shape ({n},) or ({N}, {n}), got {b.shape}")
    b = np.broadcast_to(b, (N, n))
    hi = np.broadcast_to(tau, (N, n))
    bad = np.any(np.abs(b) > hi, axis=1)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise InfeasibleError("bias", f"problem {k}: the bias already exceeds the torque limits")
    if d.ndim == 1:
        g = np.einsum("kmn,m->kn", Jb, d)
    else:
        g = np.einsum("kmn,km->kn", Jb, d)
    # ratio test: g > 0 uses (hi - b)/g, g < 0 uses (-hi - b)/g = (hi + b)/|g|
    num = np.where(g > 0, hi - b, hi + b)
    ag = np.abs(g)
    with np.errstate(divide="ignore"):
        ratio = np.where(ag > 0, num / ag, np.inf)
    j = np.argmin(ratio, axis=1)
    alpha = np.take_along_axis(ratio, j[:, None], axis=1)[:, 0]
    if not np.all(np.isfinite(alpha)):
        k = int(np.flatnonzero(~np.isfinite(alpha))[0])
        raise UnboundedError("J", f"problem {k}: Jᵀ d = 0, the capability is unbounded")
    return alpha, j
