"""The adaptation law's part of the generated team engine: its layout and its numbers.

:func:`adaptation_layout` reads the structure of a controller's gain update (integration,
frozen gains, dense Γ, projection, normalisation, leak and its window) from its
:class:`~da3c_opt.control.AdaptiveConfig`; :func:`law_params` and :func:`law_state` fill the
entries :class:`~da3c_opt.symbolic.adaptation_step.AdaptationLayout` adds to the chunk's
parameters and state, read from the controller (its Γ blocks, initial gains, law constants),
so both engines use the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.symbolic.adaptation_step import AdaptationLayout


def adaptation_layout(config: Any, n_features: int, late_messages: bool) -> AdaptationLayout:
    """The gain-update structure of an :class:`~da3c_opt.control.AdaptiveConfig` with
    ``n_features`` RBF features (Γ_φ is inert without them, as in the controller).

    ``late_messages``: the bus may deliver a message older than dt / 2 (a delay). Without,
    every age is 0, t_late stays −inf and a windowed leak never acts: the layout is then the
    one without leak (the same numbers, a smaller function)."""
    if not config.adapt:
        return AdaptationLayout(integration="frozen")
    law = config.adaptation
    blocks = ("gamma_x", "gamma_r", "gamma_n") + (("gamma_phi",) if n_features else ())
    leak = "none" if not law.leaks else ("always" if law.leak_window is None else "windowed")
    if leak == "windowed" and not late_messages:
        leak = "none"
    return AdaptationLayout(
        integration=config.integration,
        gamma_matrix=any(np.ndim(getattr(config, g)) != 0 for g in blocks),
        projection=law.bounds is not None,
        normalized=law.kappa > 0.0,
        leak=leak,
    )


def _eig(G: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(V row-major, γ) of an SPD block Γ = V diag(γ) Vᵀ."""
    ev, V = np.linalg.eigh(G)
    return V.ravel(), ev


def law_params(
    ad: AdaptationLayout, ctrl: Any, ps: dict[str, slice], p: FloatArray, n_features: int
) -> None:
    """Fill robot ``ctrl``'s entries of ``ad`` (slices ``ps``) in the parameter vector p."""
    keys = ad.param_sizes((3, 3, 3, n_features), 2, 3)
    if not keys:
        return
    law = ctrl.config.adaptation
    gammas = ctrl.gammas  # (Γ_x, Γ_r, Γ_n, Γ_φ, Γ_f) as the controller built them
    if "gamma_blocks" in keys:
        p[ps["gamma_blocks"]] = np.concatenate([G.ravel() for G in gammas[:4]])
    if "gamma_V" in keys:
        eig = [_eig(G) for G in gammas[:4] if G.size]
        p[ps["gamma_V"]] = np.concatenate([V for V, _ in eig])
        p[ps["gamma_ev"]] = np.concatenate([ev for _, ev in eig])
    if "gamma_f_V" in keys:
        p[ps["gamma_f_V"]], p[ps["gamma_f_ev"]] = _eig(gammas[4])
    if ad.projection:
        p[ps["theta_lim"]] = law.bounds.theta_limits(3, n_features).ravel()
        p[ps["K_f_lim"]] = law.bounds.K_f
    if ad.normalized:
        p[ps["kappa"]] = law.kappa
    if "sigma" in keys:
        g = ctrl.gains  # Θ_0, K_f0: the initial gains (the controller has not stepped)
        p[ps["sigma"]] = law.sigma
        p[ps["nu"]] = law.nu
        p[ps["theta0"]] = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]).ravel()
        p[ps["K_f0"]] = g.K_f.ravel()
    if ad.timed:
        p[ps["window"]] = law.leak_window


def law_state(ad: AdaptationLayout, ss: dict[str, slice], x: FloatArray) -> None:
    """Fill one robot's initial state entries of ``ad`` in x: t_late = −inf (no late message)."""
    if "late" in ss:
        x[ss["late"]] = -np.inf


def step_inputs(ad: AdaptationLayout, U: FloatArray, F_ref: FloatArray, k: int, dt: float) -> None:
    """The per-step inputs of steps k … k + n − 1 into U (≥ n, n_input) (row per step):
    F_t* (n, 3), then t_k = k dt [s] with a windowed leak (as the Python loop's ``k * dt``)."""
    n = F_ref.shape[0]
    U[:n, :3] = F_ref
    if ad.timed:
        U[:n, 3] = np.arange(k, k + n) * dt


__all__ = ["adaptation_layout", "law_params", "law_state", "step_inputs"]
