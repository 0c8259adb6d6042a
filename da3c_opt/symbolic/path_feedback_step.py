"""Position feedback into the reference input, in the generated team step (beyond the paper).

The symbolic mirror of :func:`da3c_opt.evaluation.path_feedback.path_feedback_input`: at step k
the reference input every robot receives is

    F_r = F_t* + M* ẇ + D* w   (x, y; the moment unchanged),
    w = sat_{v_max}(K_p (x_des − x)),  ẇ = K_p (ẋ_des − ẋ) while |K_p (x_des − x)| <= v_max,
    else 0,

each axis clipped to ±max(|F_t*,j|, ρ C_j), C_j the team's initial per-axis capability
Σ_k F_kmax,j(0) [N], with the same operations in the same order (the saturation as
w · (v_max / max(|w|, v_max)): exactly w when |w| <= v_max, exactly the Python rescale
otherwise; no division by |w| = 0).

Layout (``TeamStepLayout.path_feedback``): the per-step input gets x_des (2) [m] and ẋ_des (2)
[m/s] of the step after the bus's keep flags (before the time of a windowed leak, which stays
last); the parameters end with K_p [1/s], v_max [m/s], ρ, m* [kg], µ_l* [N s/m], C (2) [N].
The true pose and velocity are the state's first six entries.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

#: parameter entries: K_p, v_max, rho, m*, µ_l*, C_x, C_y
N_PARAMS = 7
#: per-step input entries: x_des, y_des, ẋ_des, ẏ_des
N_INPUTS = 4


def path_feedback_param_size(layout: Any) -> int:
    """Parameter entries of the path feedback (0 when the layout has none)."""
    return N_PARAMS if layout.path_feedback else 0


def path_feedback_input_size(layout: Any) -> int:
    """Per-step input entries of the path feedback (0 when the layout has none)."""
    return N_INPUTS if layout.path_feedback else 0


def shaped_reference(layout: Any, F_ref: list[Any], x: Any, u: Any, p: Any) -> list[Any]:
    """F_r (3,) [N, N, N m] from F_t* (3,), the step's state x (pose, ẋ first), per-step input
    u and parameters p (module docstring)."""
    from da3c_opt.symbolic.bus_step import bus_input_size

    uo = 3 + bus_input_size(layout)
    po = layout.n_param - N_PARAMS
    gain, v_max, rho, m, mu = (p[po + i] for i in range(5))
    cap = (p[po + 5], p[po + 6])
    w = [gain * (u[uo + i] - x[i]) for i in range(2)]
    n = ca.sqrt(w[0] * w[0] + w[1] * w[1])
    big = n > v_max
    s = v_max / ca.fmax(n, v_max)
    w = [ca.if_else(big, w[i] * s, w[i]) for i in range(2)]
    dw = [ca.if_else(big, 0.0, gain * (u[uo + 2 + i] - x[3 + i])) for i in range(2)]
    out = list(F_ref)
    for j in range(2):
        lim = ca.fmax(ca.fabs(F_ref[j]), rho * cap[j])
        v = F_ref[j] + m * dw[j] + mu * w[j]
        out[j] = ca.fmin(ca.fmax(v, -lim), lim)
    return out


__all__ = [
    "N_INPUTS",
    "N_PARAMS",
    "path_feedback_input_size",
    "path_feedback_param_size",
    "shaped_reference",
]
