"""Types of the DA3C adaptive controller (:mod:`da3c_opt.control.adaptive`): gains, the
configuration, the observation a robot makes, the output it computes, its state.

Values are validated here, where they enter (``AdaptiveConfig.__post_init__``,
``Observation.__post_init__``); the controller trusts these types and checks only that their
shapes fit the robot. Loops that build observations from arrays they computed themselves use
the private ``Observation._trusted`` (no validation, the same object otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_spd, as_vector
from da3c_opt.control.adaptation import AdaptationLaw, as_adaptation
from da3c_opt.control.bus import DeficiencyMessage
from da3c_opt.control.message_age import as_policy
from da3c_opt.control.rbf import RBFConfig
from da3c_opt.errors import InvalidInputError

SATURATIONS = ("box", "polytope")
INTEGRATIONS = ("semi_implicit", "explicit")


@dataclass(frozen=True)
class Gains:
    """Controller gains of one robot.

    Attributes:
        K_x: (d, f) state gain [N·s/m].
        K_r: (d, f) reference-input gain [-].
        K_n: (d, f) gravity / nonlinear-term gain [-].
        W_phi: (p, f) RBF weights [N] (p = 0 without RBF).
        K_f: (f, d) deficiency gain of the modified reference [-].
    """

    K_x: FloatArray
    K_r: FloatArray
    K_n: FloatArray
    W_phi: FloatArray
    K_f: FloatArray

    def as_tuple(self) -> tuple[FloatArray, ...]:
        """(K_x, K_r, K_n, W_phi, K_f)."""
        return (self.K_x, self.K_r, self.K_n, self.W_phi, self.K_f)


@dataclass(frozen=True)
class AdaptiveConfig:
    """Design parameters of the adaptive controller (shared by aware and agnostic variants).

    Attributes:
        gamma_x, gamma_r, gamma_n, gamma_phi, gamma_f: adaptation gains Γ, each a positive
            scalar (Γ = γ E) or an SPD matrix of size d, d, d, p, f.
        Q: SPD (d, d) of the Lyapunov equation, or a positive scalar (Q = q E); default E.
        mu: µ > 0 of the µ-modification.
        delta: (f,) safety margin δ [N]; when None, δ = delta_fraction · F_max at every step.
        delta_fraction: δ as a fraction of the current F_max (in (0, 1)), used when delta is None.
        saturation: "box" (Appendix A, per axis against F_max) or "polytope" (projection onto
            the robot's force polytope given in the observation).
        aware: True: DA3C (µ-modification, deficiency broadcast, modified reference); False:
            the ability-agnostic baseline (output clipped to the limits, no feedback).
        rbf: RBF features, or None for no W_φᵀ Φ term.
        force_dim: f for a spatial problem (3 forces or 6 wrench components); planar is 2.
        initial_gains: gains at t = 0 (default: see module docstring).
        adapt: False freezes the gains (the reference model is still integrated).
        integration: "semi_implicit" (default) or "explicit" Euler for the adaptive laws
            (module docstring).
        leakage: σ >= 0 [1/s] of the σ-modification Θ̇ = −Γ (z eᵀ P B̂_k + σ (Θ − Θ_0)) (and
            likewise K_f) pulling the gains towards their initial values. 0 (default) is the
            paper's law; a small σ bounds the gains against drift when the bus delays
            deficiency messages (``docs/controller.md``), at the price of a small bias.
            Kept as a shorthand of ``adaptation=AdaptationLaw.named("sigma", sigma=σ)``.
        adaptation: the adaptation law, a name of
            :data:`~da3c_opt.control.adaptation.ADAPTATIONS` or an
            :class:`~da3c_opt.control.adaptation.AdaptationLaw` (default ``"paper"``:
            ``eqn:adaptive_law`` unchanged); see ``docs/robust-adaptation.md``.
        exchange: how received deficiency messages are used given their age, a name of
            :data:`~da3c_opt.control.message_age.EXCHANGES` or a
            :class:`~da3c_opt.control.message_age.MessagePolicy` (default ``"paper"``).
    """

    gamma_x: Any = 1.0
    gamma_r: Any = 1.0
    gamma_n: Any = 1.0
    gamma_phi: Any = 1.0
    gamma_f: Any = 1.0
    Q: Any = 1.0
    mu: float = 1.0
    delta: Any = None
    delta_fraction: float = 0.1
    saturation: str = "box"
    aware: bool = True
    rbf: RBFConfig | None = None
    force_dim: int | None = None
    initial_gains: Gains | None = None
    adapt: bool = True
    integration: str = "semi_implicit"
    leakage: float = 0.0
    adaptation: Any = "paper"
    exchange: Any = "paper"

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", as_positive_scalar(self.mu, "mu"))
        for key in ("gamma_x", "gamma_r", "gamma_n", "gamma_phi", "gamma_f", "Q"):
            object.__setattr__(self, key, _check_gain(getattr(self, key), key))
        object.__setattr__(
            self, "leakage", as_positive_scalar(self.leakage, "leakage", allow_zero=True)
        )
        law = as_adaptation(self.adaptation)
        if self.leakage > 0.0:
            if law.name != "paper":
                raise InvalidInputError(
                    "leakage", f"0 with adaptation {law.name!r} (set its sigma)", self.leakage
                )
            law = AdaptationLaw.named("sigma", sigma=self.leakage)
        object.__setattr__(self, "adaptation", law)
        object.__setattr__(self, "exchange", as_policy(self.exchange))
        if self.integration not in INTEGRATIONS:
            raise InvalidInputError("integration", f"one of {INTEGRATIONS}", self.integration)
        if self.saturation not in SATURATIONS:
            raise InvalidInputError("saturation", f"one of {SATURATIONS}", self.saturation)
        if self.delta is not None:
            d = as_vector(self.delta, "delta")
            if np.any(d <= 0.0):
                raise InvalidInputError("delta", "strictly positive margins [N]", self.delta)
            object.__setattr__(self, "delta", d)
        frac = as_positive_scalar(self.delta_fraction, "delta_fraction")
        if frac >= 1.0:
            raise InvalidInputError("delta_fraction", "a fraction in (0, 1)", frac)
        object.__setattr__(self, "delta_fraction", frac)
        if self.force_dim is not None and self.force_dim not in (2, 3, 6):
            raise InvalidInputError("force_dim", "2 (planar), 3 or 6 (spatial)", self.force_dim)
        if self.rbf is not None and not isinstance(self.rbf, RBFConfig):
            raise InvalidInputError("rbf", "an RBFConfig or None", self.rbf)
        if self.initial_gains is not None and not isinstance(self.initial_gains, Gains):
            raise InvalidInputError("initial_gains", "a Gains or None", self.initial_gains)

    def with_initial(self, gains: Gains | None) -> AdaptiveConfig:
        """A copy with ``initial_gains`` replaced."""
        return replace(self, initial_gains=gains)


@dataclass(frozen=True)
class Observation:
    """Everything a robot's controller may use at time t.

    Attributes:
        t: time [s].
        xdot_o: (d,) measured object velocity [m/s, rad/s].
        F_ref: (d,) reference input F_t* [N, N·m].
        messages: deficiency messages delivered by the bus since the last step.
        F_max: (f,) this robot's current per-axis force limit F_kmax [N] (box variant; for
            the polytope variant optional, used to scale delta_fraction).
        polytope: (A (p, f), b (p,)) this robot's current force polytope {A F <= b}
            (polytope variant).
    """

    t: float
    xdot_o: Any
    F_ref: Any
    messages: tuple[DeficiencyMessage, ...] = ()
    F_max: Any = None
    polytope: tuple[Any, Any] | None = None

    def __post_init__(self) -> None:
        t = self.t
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise InvalidInputError("obs.t", "a finite time [s]", t)
        if not np.isfinite(t):
            raise InvalidInputError("obs.t", "a finite time [s]", t)
        x = _real_vector(self.xdot_o, "obs.xdot_o")
        object.__setattr__(self, "xdot_o", x)
        object.__setattr__(self, "F_ref", _real_vector(self.F_ref, "obs.F_ref", x.size))
        if self.F_max is not None:
            Fm = _real_vector(self.F_max, "obs.F_max")
            if not Fm.min() > 0.0:
                raise InvalidInputError(
                    "obs.F_max", "finite, strictly positive limits [N]", self.F_max
                )
            object.__setattr__(self, "F_max", Fm)
        if self.polytope is not None:
            object.__setattr__(self, "polytope", _check_polytope(self.polytope))

    @classmethod
    def _trusted(
        cls,
        t: float,
        xdot_o: FloatArray,
        F_ref: FloatArray,
        messages: tuple[DeficiencyMessage, ...] = (),
        F_max: FloatArray | None = None,
        polytope: tuple[FloatArray, FloatArray] | None = None,
    ) -> Observation:
        """An observation built without validation, for loops that made its arrays
        themselves: ``t`` finite, ``xdot_o``, ``F_ref`` finite float64 (d,) ndarrays,
        ``F_max`` (when given) a finite float64 ndarray > 0, ``polytope`` (when given) finite
        float64 (A, b) with b > 0. Equal to ``Observation(...)`` on such arguments."""
        obs = object.__new__(cls)
        obs.__dict__.update(
            t=t, xdot_o=xdot_o, F_ref=F_ref, messages=messages, F_max=F_max, polytope=polytope
        )
        return obs


@dataclass(frozen=True)
class ControlOutput:
    """What the controller of robot k produces at time t.

    Attributes:
        t: time [s].
        F_nominal: (f,) F_k before saturation [N].
        F_bar: (f,) µ-modified F̄_k [N] (F_k for the agnostic baseline).
        F_applied: (f,) F_k + ΔF_k, the force the robot must apply [N]; within its limits.
        deficiency: (f,) ΔF_k [N].
        xdot_ref: (d,) this robot's copy of the (modified) reference state ẋ_o* at t.
        error: (d,) e = ẋ_o − ẋ_o*.
        deficiency_wrench: (d,) K_fkᵀ ΔF_k (zeros when not saturated or agnostic).
        message: the broadcast (only when ΔF_k ≠ 0 and aware), else None.
    """

    t: float
    F_nominal: FloatArray
    F_bar: FloatArray
    F_applied: FloatArray
    deficiency: FloatArray
    xdot_ref: FloatArray
    error: FloatArray
    deficiency_wrench: FloatArray
    message: DeficiencyMessage | None = None

    @classmethod
    def _trusted(cls, **values: Any) -> ControlOutput:
        """An output built without the dataclass' field-by-field ``__init__`` (the controller's
        own arrays, every field given by keyword): equal to ``ControlOutput(**values)``."""
        out = object.__new__(cls)
        out.__dict__.update(values)
        return out

    @property
    def saturated(self) -> bool:
        """True when ΔF_k ≠ 0."""
        return bool((self.deficiency != 0.0).any())


@dataclass(frozen=True)
class ControllerState:
    """Snapshot of a controller's internal state (copies)."""

    xdot_ref: FloatArray
    gains: Gains
    steps: int


def _real_vector(value: Any, name: str, size: int | None = None) -> FloatArray:
    """A finite real (size,) float vector (any length when size is None); fast path for
    float64 arrays."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value
    else:
        if isinstance(value, (str, bytes)):
            raise InvalidInputError(name, f"a ({size},) real vector", value)
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError):
            raise InvalidInputError(name, f"a ({size},) real vector", value) from None
        if raw.dtype.kind not in "fiu":
            raise InvalidInputError(name, f"a ({size},) real vector, got dtype {raw.dtype}", value)
        arr = raw.astype(np.float64)
    if size is None:
        if arr.ndim != 1:
            raise InvalidInputError(name, f"a 1-D real vector, got shape {arr.shape}", value)
    elif arr.shape != (size,):
        raise InvalidInputError(name, f"shape ({size},), got {arr.shape}", value)
    if not np.isfinite(arr).all():
        raise InvalidInputError(name, "finite values (no NaN or inf)", value)
    return arr


def _real_array(value: Any, name: str) -> FloatArray:
    """A real float64 array (rejecting strings, objects and complex values)."""
    if isinstance(value, (str, bytes)):
        raise InvalidInputError(name, "a real array", value)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise InvalidInputError(name, "a real array", value) from None
    if raw.dtype.kind not in "fiu":
        raise InvalidInputError(name, f"a real array, got dtype {raw.dtype}", value)
    return raw.astype(np.float64)


def _check_polytope(polytope: Any) -> tuple[FloatArray, FloatArray]:
    """A force polytope (A (p, f), b (p,)), finite, with b > 0 (zero force strictly inside)."""
    try:
        A, b = polytope
    except (TypeError, ValueError):
        raise InvalidInputError("obs.polytope", "a pair (A, b)", polytope) from None
    if not (type(A) is np.ndarray and A.dtype == np.float64):
        A = _real_array(A, "obs.polytope")
    if not (type(b) is np.ndarray and b.dtype == np.float64):
        b = _real_array(b, "obs.polytope")
    if A.ndim != 2 or b.shape != (A.shape[0],):
        raise InvalidInputError("obs.polytope", f"(A (p, f), b (p,)), got {A.shape}, {b.shape}")
    # one reduction each: a NaN or inf anywhere makes the sum non-finite
    if not (np.isfinite(A.sum() + b.sum()) and b.min() > 0.0):
        raise InvalidInputError(
            "obs.polytope", "finite (A, b) with b > 0 (zero force strictly inside)"
        )
    return A, b


def _check_gain(value: Any, name: str) -> Any:
    """A positive scalar or an SPD matrix (size checked later by the controller)."""
    if np.ndim(value) == 0:
        return as_positive_scalar(value, name)
    return as_spd(value, name)


def _gamma(value: Any, size: int, name: str) -> tuple[FloatArray | None, float]:
    """(matrix or None, scalar) representation of an adaptation gain."""
    if np.ndim(value) == 0:
        return None, as_positive_scalar(value, name)
    return as_spd(value, name, size), 1.0


__all__ = [
    "INTEGRATIONS",
    "SATURATIONS",
    "AdaptiveConfig",
    "ControlOutput",
    "ControllerState",
    "Gains",
    "Observation",
]
