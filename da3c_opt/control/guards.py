"""Guards against silent divergence: step sizes a scheme can integrate stably, and plausibility
bounds on what a controller outputs.

Step bounds (checked where scenarios are loaded, so an unstable run is refused before it starts;
each error names the bound):

- forward (explicit) Euler of ẋ = −x/τ is stable for dt < 2τ: the reference model
  ``eqn:reference_model`` (τ = m*/µ_l*, I*/µ_r*) and the end-effector drift feedback of E1
  (τ = 1/K_p);
- classical RK4 of ẋ = −x/τ is stable for dt < 2.785τ: the true object
  (``eqn:target_dynamic_equation``, τ = m/µ_l, I/µ_r);
- a sampled sinusoid of angular frequency ω needs ω·dt < π (Nyquist).

Plausibility (:func:`check_force`): a nominal force beyond :data:`FORCE_FACTOR` × F_max is not a
large command but a diverged one (the adaptive gains grew without bound); it is refused with a
:class:`~da3c_opt.errors.DivergenceError` naming the robot, the quantity and the time, instead of
being saturated and integrated further.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from da3c_opt.errors import DivergenceError, ScenarioError

#: |F_nominal| beyond FORCE_FACTOR × max(F_max) is a diverged controller
FORCE_FACTOR = 1e3
#: |F_nominal|² beyond this is diverged whatever the limits (also catches NaN)
ABSURD_FORCE_SQ = 1e200
#: stability limit of forward Euler on ẋ = −x/τ: dt < EULER_LIMIT · τ
EULER_LIMIT = 2.0
#: stability limit of classical RK4 on ẋ = −x/τ: dt < RK4_LIMIT · τ (real-axis bound 2.785)
RK4_LIMIT = 2.785


def check_force(name: str, t: float, F: np.ndarray, F_max: np.ndarray | None) -> None:
    """Refuse a nominal force (f,) [N] that only a diverged controller produces.

    Raises:
        DivergenceError: NaN/inf, |F|² >= :data:`ABSURD_FORCE_SQ`, or (with ``F_max``)
            max|F| > :data:`FORCE_FACTOR` × max(F_max).
    """
    Fl = F.tolist()
    sq = sum(x * x for x in Fl)  # Python floats overflow to inf without a warning
    limit = None if F_max is None else FORCE_FACTOR * _largest(F_max)
    # sq finite: no NaN in F, so the largest |F_i| of the floats is NumPy's
    if sq < ABSURD_FORCE_SQ and (limit is None or max(abs(x) for x in Fl) <= limit):
        return
    bound = f"{FORCE_FACTOR:g} x F_max = {limit:.3g} N" if limit is not None else "1e100 N"
    raise DivergenceError(
        name,
        "nominal force",
        t,
        f"{np.array2string(np.asarray(F), precision=3)} beyond {bound} (the adaptive gains "
        "diverged; lower the adaptation gains or the time step)",
    )


def _largest(values: np.ndarray) -> float:
    """``float(np.max(values))`` (NaN when any entry is NaN), in floats for a 1-D array."""
    if type(values) is np.ndarray and values.ndim == 1 and values.size:
        vals = values.tolist()
        if all(v == v for v in vals):  # no NaN: Python's max is NumPy's
            return float(max(vals))
    return float(np.max(values))


def check_step(dt: float, constraints: Iterable[tuple[str, float, float]], where: str) -> None:
    """Refuse a step ``dt`` [s] beyond any ``(what, time constant τ [s], factor)``: dt must stay
    below factor · τ.

    Raises:
        ScenarioError: on ``where``, naming the first bound ``dt`` breaks.
    """
    for what, tau, factor in constraints:
        if math.isfinite(tau) and tau > 0.0 and not dt < factor * tau:
            raise ScenarioError(
                where,
                f"a step below {factor:g} x {what} = {factor * tau:.4g} s for a stable "
                f"integration, got {dt:g} s",
                dt,
            )


def decay_bounds(
    label: str, mass: float, inertia: float, mu_l: float, mu_r: float, factor: float
) -> list[tuple[str, float, float]]:
    """The two time constants m/µ_l, I/µ_r [s] of a viscous planar object as step bounds."""
    out = []
    for axis, num, mu in (("m/mu_l", mass, mu_l), ("I/mu_r", inertia, mu_r)):
        if mu > 0.0:
            out.append((f"the {label} time constant {axis} ({num / mu:.4g} s)", num / mu, factor))
    return out


def nyquist_bounds(label: str, omegas: Iterable[Any]) -> list[tuple[str, float, float]]:
    """ω·dt < π for each angular frequency ω [rad/s] of a sampled reference."""
    return [
        (f"the {label} period / 2pi (omega {float(w):.4g} rad/s)", 1.0 / float(w), math.pi)
        for w in omegas
        if float(w) > 0.0
    ]


__all__ = [
    "ABSURD_FORCE_SQ",
    "EULER_LIMIT",
    "FORCE_FACTOR",
    "RK4_LIMIT",
    "check_force",
    "check_step",
    "decay_bounds",
    "nyquist_bounds",
]
