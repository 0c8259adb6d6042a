"""The force set {F : A F <= b} of a robot at a team step: its arm's torque polytope, its fixed
set, or the box of its per-axis limits (both team engines build it here)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from da3c_opt._validate import FloatArray

if TYPE_CHECKING:
    from da3c_opt.team.setup import TeamSetup


def force_set(
    setup: TeamSetup, samples: Any, j: int, F_lim: FloatArray, scale: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """H-rep (A, b) of robot j's current force set: its arm's polytope (``samples``: the arms'
    current samples, or ``None``), its fixed set, or the box |F| <= F_lim_j. F_lim: (K, 2) [N]
    current limits; scale: (K,) force-limit scales of the events."""
    if samples is not None:
        s = samples[j]
        return torque_force_set(s.J, s.tau_max, s.bias, scale[j])
    if setup.force_sets is not None:
        return setup.force_sets[j].polytope(scale[j])
    eye = np.eye(F_lim.shape[1])
    return np.vstack([eye, -eye]), np.concatenate([F_lim[j], F_lim[j]])


def torque_force_set(
    J: FloatArray, tau_max: FloatArray, bias: FloatArray, scale: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """H-rep (A, b) of the force set −τmax <= bias + Jᵀ F <= τmax (``eqn:dynamics_constraint``):
    A = [Jᵀ; −Jᵀ], b = [τmax − bias; τmax + bias], shrunk about F = 0 by ``scale`` (a
    force-limit ``scale`` event). J: (2, n), tau_max, bias: (n,) [N m]."""
    JT = J.T
    return np.vstack([JT, -JT]), scale * np.concatenate([tau_max - bias, tau_max + bias])


__all__ = ["force_set", "torque_force_set"]
