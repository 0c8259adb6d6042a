"""Adaptation laws of the DA3C controller: the paper's law and its robust modifications.

The paper's adaptive laws (``eqn:adaptive_law``), with e = ẋ_o − ẋ_o* (d,), the regressor
z = [ẋ_o, F_t*, N_cg, Φ] (nz,) and the stacked gains Θ = [K_x; K_r; K_n; W_φ] (nz, f), are

    Θ̇ = −Γ z eᵀ P B̂_k,        K̇_f = Γ_f ΔF_k eᵀ P B*.

Both have the form Θ̇ = −Γ g with a *direction* g (nz, f) (for K_f: K̇_f = Γ_f g_f). A law here
changes only g and, after the Euler step, where Θ may go. Each is a small pure function of the
signals; :class:`AdaptationLaw` bundles one choice:

``paper``
    g = z eᵀ P B̂ (unchanged).
``sigma`` (σ-modification, Ioannou & Kokotović)
    g = z eᵀ P B̂ + σ (Θ − Θ_0), σ [1/s]: a leak towards the initial gains Θ_0. Bounded gains
    for any bounded disturbance, at the price of a bias even without one.
``e_mod`` (e-modification, Narendra & Annaswamy)
    g = z eᵀ P B̂ + ν ‖eᵀ P B̂‖ (Θ − Θ_0), ν [-]: the leak scales with the error, so it vanishes
    when the tracking is perfect.
``normalized``
    g = z eᵀ P B̂ / (1 + κ zᵀz), κ [-] (in the units of zᵀz): the step in Θ no longer grows
    with the square of the signals (the high-gain loop of a saturated regime).
``projection``
    the paper's g, then Θ ← Π(Θ): every entry clipped to the box |Θ_ij| <= θ̄_block of its gain
    block (:class:`GainBounds`). With Γ diagonal (scalar per block), clipping is the
    projection in the Γ⁻¹ metric onto that convex box, so for every Θ* in the box
    tr((Π(Θ) − Θ*)ᵀ Γ⁻¹ (Π(Θ) − Θ*)) <= tr((Θ − Θ*)ᵀ Γ⁻¹ (Θ − Θ*)): the projection never
    increases the gain term of the Lyapunov function (Appendix B), and the gains stay in a
    known compact set whatever the signals (delay, loss, noise).
``robust``
    projection, and the e-modification while deficiency messages arrive late (within
    ``leak_window`` = 1 s of a message older than half a period): the recommended
    combination, chosen by the study in ``docs/robust-adaptation.md``. Without delay it is the
    paper's law inside the box.

The same direction rules apply to K_f with ΔF_k, eᵀ P B* in place of z, eᵀ P B̂ (sign as in
the paper's law), and its own bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError

ADAPTATIONS = ("paper", "projection", "sigma", "e_mod", "normalized", "robust")
#: gain blocks of :class:`GainBounds`, in the order of ``Gains.as_tuple()``
BLOCKS = ("K_x", "K_r", "K_n", "W_phi", "K_f")


@dataclass(frozen=True)
class GainBounds:
    """The projection set: |entry| <= bound for every entry of each gain block.

    The defaults are ours, from the gains the paper's law reaches without delay: at most
    0.76 (K_x), 0.64 (K_r), 0.03 (W_φ) and 1.0 (K_f) over E2, E3 and E4 (60 s each) and the
    random teams of ``da3c reliability`` (``docs/robust-adaptation.md``), so the box does not
    bind there; the ideal gains of the matching conditions (Appendix B) must lie inside it.

    Attributes:
        K_x: bound on K_x entries [N·s/m].
        K_r: bound on K_r entries [-].
        K_n: bound on K_n entries [-].
        W_phi: bound on W_φ entries [N].
        K_f: bound on K_f entries [-].
    """

    K_x: float = 5.0
    K_r: float = 2.0
    K_n: float = 2.0
    W_phi: float = 1.0
    K_f: float = 2.0

    def __post_init__(self) -> None:
        for key in BLOCKS:
            object.__setattr__(
                self, key, as_positive_scalar(getattr(self, key), f"projection_bounds.{key}")
            )

    def theta_limits(self, d: int, p: int) -> FloatArray:
        """(3d + p, 1) bound of each row of Θ = [K_x; K_r; K_n; W_φ]."""
        rows = [np.full(d, self.K_x), np.full(d, self.K_r), np.full(d, self.K_n)]
        rows.append(np.full(p, self.W_phi))
        return np.concatenate(rows)[:, None]

    def check_contains(self, gains: tuple[FloatArray, ...]) -> None:
        """Raise :class:`InvalidInputError` naming the block whose initial gains (K_x, K_r,
        K_n, W_φ, K_f) lie outside the box."""
        for key, K in zip(BLOCKS, gains, strict=True):
            bound = getattr(self, key)
            if K.size and float(np.abs(K).max()) > bound:
                raise InvalidInputError(
                    f"projection_bounds.{key}",
                    f"a bound >= the initial gains' largest |entry| {float(np.abs(K).max()):.6g}",
                    bound,
                )


def _law_defaults(name: str) -> dict[str, Any]:
    """Default parameters of each named law (ours; ``docs/robust-adaptation.md``)."""
    defaults: dict[str, dict[str, Any]] = {
        "paper": {},
        "projection": {"bounds": GainBounds()},
        "sigma": {"sigma": 0.1},
        "e_mod": {"nu": 100.0},
        "normalized": {"kappa": 1.0},
        "robust": {"bounds": GainBounds(), "nu": 100.0, "leak_window": 1.0},
    }
    return defaults[name]


@dataclass(frozen=True)
class AdaptationLaw:
    """One adaptation law (module docstring).

    Attributes:
        name: one of :data:`ADAPTATIONS` (a label; the numbers below define the law).
        sigma: σ >= 0 of the σ-modification [1/s].
        nu: ν >= 0 of the e-modification [-].
        kappa: κ >= 0 of the normalisation [-].
        bounds: the projection box, or None for no projection.
        leak_window: None: the leak (σ, ν) always acts. A duration [s] > 0: it acts only
            within that time after the controller received a deficiency message older than
            half a control period (the receiver reads the age from the time stamp,
            :mod:`da3c_opt.control.message_age`): the leak is the remedy for the disturbance
            a late message puts into the error equation, so without delay the law is the
            paper's (with the projection) and costs nothing.
    """

    name: str = "paper"
    sigma: float = 0.0
    nu: float = 0.0
    kappa: float = 0.0
    bounds: GainBounds | None = field(default=None)
    leak_window: float | None = None

    def __post_init__(self) -> None:
        if self.name not in ADAPTATIONS:
            raise InvalidInputError("adaptation", f"one of {ADAPTATIONS}", self.name)
        for key in ("sigma", "nu", "kappa"):
            value = as_positive_scalar(getattr(self, key), f"adaptation.{key}", allow_zero=True)
            object.__setattr__(self, key, value)
        if self.leak_window is not None:
            w = as_positive_scalar(self.leak_window, "adaptation.leak_window")
            object.__setattr__(self, "leak_window", w)
        if self.bounds is not None and not isinstance(self.bounds, GainBounds):
            raise InvalidInputError("projection_bounds", "a GainBounds or None", self.bounds)

    @classmethod
    def named(cls, name: str, **changes: Any) -> AdaptationLaw:
        """The law ``name`` with its default parameters, then ``changes`` (e.g. sigma=1.0)."""
        if not isinstance(name, str) or name not in ADAPTATIONS:
            raise InvalidInputError("adaptation", f"one of {ADAPTATIONS}", name)
        return replace(cls(name=name, **_law_defaults(name)), **changes)

    @property
    def leaks(self) -> bool:
        """True when the law has a leak term (σ or ν > 0): K_f then adapts at every step, not
        only while saturated."""
        return self.sigma > 0.0 or self.nu > 0.0

    def direction(self, z: FloatArray, ePB: FloatArray) -> FloatArray:
        """g (nz, f) of the paper's part of Θ̇ = −Γ g, for z (nz,), ePB = eᵀ P B̂ (f,):
        z eᵀ P B̂, divided by 1 + κ zᵀz when normalised."""
        g = z[:, None] * ePB  # np.outer(z, ePB), without its Python-level wrapper
        if self.kappa > 0.0:
            g = g / (1.0 + self.kappa * float(z @ z))
        return g

    def direction_f(self, deficiency: FloatArray, ePBs: FloatArray) -> FloatArray:
        """g_f (f, d) of K̇_f = −Γ_f g_f (same sign convention as Θ): −ΔF eᵀ P B*, divided by
        1 + κ ΔFᵀΔF when normalised; ΔF (f,) [N], ePBs = eᵀ P B* (d,)."""
        g = -(deficiency[:, None] * ePBs)  # -np.outer(deficiency, ePBs)
        if self.kappa > 0.0:
            g = g / (1.0 + self.kappa * float(deficiency @ deficiency))
        return g

    def leak(self, ePB: FloatArray) -> float:
        """λ = σ + ν ‖eᵀ P B‖ >= 0 [1/s], the leak rate of Θ̇ = −Γ (g + λ (Θ − Θ_0))."""
        lam = self.sigma
        if self.nu > 0.0:
            lam += self.nu * math.sqrt(float(ePB @ ePB))
        return lam

    def step(
        self,
        theta: FloatArray,
        theta0: FloatArray,
        g: FloatArray,
        dt: float,
        gamma: FloatArray,
        leak: float,
        limits: FloatArray | float | None,
    ) -> FloatArray:
        """One Euler step of Θ̇ = −Γ (g + λ (Θ − Θ_0)), then the projection (:func:`gain_step`)."""
        return gain_step(theta, theta0, g, dt, gamma, leak, limits if self.bounds else None)


def gain_step(
    theta: FloatArray,
    theta0: FloatArray,
    g: FloatArray,
    dt: float,
    gamma: FloatArray,
    leak: float = 0.0,
    limits: FloatArray | float | None = None,
) -> FloatArray:
    """Θ⁺ from Θ̇ = −Γ (g + λ (Θ − Θ_0)) over dt [s], then the projection.

    The signal part −Γ g is explicit (``eqn:adaptive_law``: Θ − dt Γ g, bit for bit). The leak
    is implicit, (E + dt λ Γ)(Θ⁺ − Θ_0) = Θ − Θ_0 − dt Γ g: with the explicit leak the factor
    1 − dt λ γ is below −1 (unstable) as soon as dt λ γ > 2 — at dt = 2 ms and γ = 10⁵ any
    σ > 0.01 s⁻¹ — while the implicit one contracts for every λ >= 0. Then, with ``limits``,
    each entry is clipped to [−limit, limit] (the Γ⁻¹-metric projection onto the box when Γ
    is diagonal).

    Args:
        theta, theta0: (n, m) current and initial gains.
        g: (n, m) direction.
        dt: step [s].
        gamma: (n,) diagonal of Γ, or (n, n) SPD Γ.
        leak: λ >= 0 [1/s].
        limits: (n, 1) or scalar bound on |Θ_ij|, or None.
    """
    if gamma.ndim == 1:
        new = theta - dt * (gamma[:, None] * g)
        if leak > 0.0:
            new = theta0 + (new - theta0) / (1.0 + dt * leak * gamma)[:, None]
    else:
        new = theta - dt * (gamma @ g)
        if leak > 0.0:
            M = np.eye(gamma.shape[0]) + dt * leak * gamma
            new = theta0 + np.linalg.solve(M, new - theta0)
    if limits is not None:
        new = np.clip(new, -limits, limits)
    return new


class GainUpdater:
    """One controller's use of an :class:`AdaptationLaw`: its Γ, its initial gains Θ_0 and
    K_f0, the projection limits and the leak window.

    Args:
        law: the law.
        gamma: (nz,) diagonal or (nz, nz) Γ of Θ = [K_x; K_r; K_n; W_φ].
        gamma_f: (f,) diagonal or (f, f) Γ_f of K_f.
        d, p: state size and number of RBF features (rows of the Θ blocks).
    """

    def __init__(self, law: AdaptationLaw, gamma: FloatArray, gamma_f: FloatArray, d: int, p: int):
        self.law = law
        self._gamma, self._gamma_f = gamma, gamma_f
        self._theta_lim = law.bounds.theta_limits(d, p) if law.bounds is not None else None
        self._Kf_lim = law.bounds.K_f if law.bounds is not None else None
        self._theta0 = np.zeros(0)
        self._K_f0 = np.zeros(0)
        self._late_until = -math.inf

    def reset(self, theta: FloatArray, K_f: FloatArray) -> None:
        """New initial gains Θ_0 (nz, f) and K_f0 (f, d) (copies); forgets late messages."""
        self._theta0 = theta.copy()
        self._K_f0 = K_f.copy()
        self._late_until = -math.inf

    def saw_late(self, t: float) -> None:
        """A message older than half a control period arrived at t [s]."""
        if self.law.leak_window is not None:
            self._late_until = t + self.law.leak_window

    def leaking(self, t: float) -> bool:
        """The leak acts at t [s]: always, or within ``leak_window`` after a late message."""
        if not self.law.leaks:
            return False
        return self.law.leak_window is None or t < self._late_until

    def theta_step(
        self, theta: FloatArray, z: FloatArray, ePB: FloatArray, dt: float, t: float
    ) -> FloatArray:
        """Θ (nz, f) after one step of ``eqn:adaptive_law`` as modified by the law, for the
        regressor z (nz,), ePB = eᵀ P B̂ (f,), step dt [s] at time t [s]."""
        law = self.law
        leak = law.leak(ePB) if self.leaking(t) else 0.0
        g = law.direction(z, ePB)
        return law.step(theta, self._theta0, g, dt, self._gamma, leak, self._theta_lim)

    def K_f_step(
        self, K_f: FloatArray, deficiency: FloatArray, ePBs: FloatArray, dt: float, leaking: bool
    ) -> FloatArray:
        """K_f (f, d) after one step of K̇_f = Γ_f ΔF eᵀ P B* as modified by the law."""
        law = self.law
        leak = law.leak(ePBs) if leaking else 0.0
        g = law.direction_f(deficiency, ePBs)
        return law.step(K_f, self._K_f0, g, dt, self._gamma_f, leak, self._Kf_lim)


def as_adaptation(value: Any) -> AdaptationLaw:
    """An :class:`AdaptationLaw` from a law or a name of :data:`ADAPTATIONS`."""
    if isinstance(value, AdaptationLaw):
        return value
    return AdaptationLaw.named(value)


__all__ = [
    "ADAPTATIONS",
    "AdaptationLaw",
    "GainBounds",
    "GainUpdater",
    "as_adaptation",
    "gain_step",
]
