"""Where the Lyapunov decrease of Appendix B holds numerically: with saturation, with B̂ ≠ B.

V = eᵀPe + Σ tr(K̃ᵀΓ⁻¹K̃) with the ideal gains K* of ``ideal_gains_for_team`` (true plant,
the controllers' nominal model). The proof assumes the adaptive laws use the true B_k; the
controllers use their nominal B̂_k. Each step's increment of V is compared with the exact
increment of the unsaturated, B̂ = B case, −dt eᵀQe plus the semi-implicit Euler terms.
"""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    CommunicationBus,
    ObjectParams,
    Observation,
    grasp_wrench_map,
    ideal_gains_for_team,
    planar_object_accel,
    step_team,
)

TRUE = ObjectParams(20.0, 20.0, 0.2, 0.2)
GRASPS = {"A": np.array([0.5, 0.0]), "B": np.array([-0.25, 0.4]), "C": np.array([-0.25, -0.4])}


def lyapunov_excess(nominal_fraction: float, f_max: float, steps: int = 1200, dt: float = 5e-4):
    """Per step: ΔV and dt·eᵀQe; returns (ΔV, first, V, saturated steps)."""
    nominal = TRUE.scaled(nominal_fraction)
    ideal = ideal_gains_for_team(TRUE, nominal, list(GRASPS.values()), True, 0)
    cfg = AdaptiveConfig(gamma_x=2.0, gamma_r=0.2, gamma_n=1.0, gamma_f=1.0, integration="explicit")
    ctrls = [AdaptiveController(k, r, nominal, cfg, 3) for k, r in GRASPS.items()]
    bus = CommunicationBus(receivers=GRASPS)
    x = np.array([0.08, -0.05, 0.03])
    V, first, e_hist, K_hist = [], [], [], []
    sat = 0
    for i in range(steps):
        t = i * dt
        V.append(
            ctrls[0].lyapunov_error_term(x)
            + sum(c.lyapunov_gain_term(g) for c, g in zip(ctrls, ideal, strict=True))
        )
        K_hist.append([c.gains.as_tuple() for c in ctrls])
        F_ref = np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])
        obs = [Observation(t, x, F_ref, F_max=np.full(2, f_max)) for _ in ctrls]
        outs = step_team(ctrls, obs, bus, dt)
        sat += any(o.saturated for o in outs)
        e = outs[0].error
        e_hist.append(e)
        first.append(dt * float(e @ ctrls[0].Q @ e))
        wrench = sum(
            grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    P = ctrls[0].P
    second = []
    for i in range(steps - 1):
        de = (e_hist[i + 1] - e_hist[i]) / dt
        term = float(de @ P @ de)
        for k, c in enumerate(ctrls):
            for K1, K0, G in zip(K_hist[i + 1][k], K_hist[i][k], c.gammas, strict=True):
                if K1.size:
                    dK = (K1 - K0) / dt
                    term += float(np.trace(dK.T @ np.linalg.solve(G, dK)))
        second.append(dt * dt * term)
    dV = np.diff(V)
    return dV, np.array(first[:-1]), np.array(second), np.array(V), sat


def excess_stats(nominal_fraction: float, f_max: float) -> dict[str, float]:
    """Share of steps with ΔV > Euler term (V rises), and ΔV's departure from −dt eᵀQe."""
    dV, first, second, V, sat = lyapunov_excess(nominal_fraction, f_max)
    tol = 1e-10 * V[0]
    rises = dV > second + tol
    return {
        "rise_fraction": float(np.mean(rises)),
        "max_departure": float(np.max(np.abs(dV - (-first + second))) / np.max(first)),
        "V_end_over_start": float(V[-1] / V[0]),
        "saturated_steps": float(sat),
    }


@pytest.mark.parametrize("f_max", [100.0, 0.3])
def test_decrease_holds_with_true_b_saturated_or_not(f_max: float) -> None:
    """B̂ = B: ΔV = −dt eᵀQe + Euler terms to 1e-6, also while the robots saturate (the K_f law
    and the deficiency in the reference model cancel the saturation terms)."""
    s = excess_stats(1.0, f_max)
    assert (s["saturated_steps"] > 100) == (f_max < 1.0)
    assert s["max_departure"] < 1e-6 and s["rise_fraction"] == 0.0
    assert s["V_end_over_start"] < 1.0


def test_decrease_fails_with_nominal_b() -> None:
    """B̂ = 1.25 B (80 % nominal, as in E2–E4): V rises at most steps — the proof's cancellation
    needs the true B_k in the adaptive laws, which a controller does not know."""
    s = excess_stats(0.8, 100.0)
    assert s["rise_fraction"] > 0.2  # measured 0.41 over these 0.6 s (0.82 over 2 s)
    assert s["max_departure"] > 1.0  # measured 2.1 × the largest dt·eᵀQe
