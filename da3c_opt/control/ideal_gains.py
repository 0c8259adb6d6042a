"""Ideal gains of Appendix B (``sec:lyapunov_stability``), for tests and analysis.

Matching conditions between ``eqn:modified reference model`` and
``eqn:constrained system dynamics``:

    A + Σ_k B_k K_xk*ᵀ = A*,   Σ_k B_k K_rk*ᵀ = B*,   −Σ_k B_k K_nk*ᵀ = B*,   B* K_fk*ᵀ = B_k.

For a team the first three have many solutions; we return the minimum-norm one,
[K_1*ᵀ; …; K_K*ᵀ] = B⁺ (target) with B = [B_1 … B_K] (d, K f), which requires B to have full
row rank d. The conditions assume the paper's linear plant ẍ = A ẋ + Σ B_k (F_k + ΔF_k − U_k);
for a physical spatial plant whose gravity and gyroscopic terms equal −B* N_cg (true = nominal
mass and inertia), the matching K_n* is 0 instead (``gravity_in_plant=True``).
W_φ* = 0 (no unmodelled term in the model).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_vector
from da3c_opt.control.adaptive import Gains
from da3c_opt.control.object_model import ObjectParams, input_matrix
from da3c_opt.control.reference import ReferenceModel
from da3c_opt.errors import InfeasibleError, InvalidInputError


def _stacked_solve(B: FloatArray, target: FloatArray, name: str) -> FloatArray:
    X = np.linalg.pinv(B) @ target
    resid = float(np.max(np.abs(B @ X - target)))
    if resid > 1e-9 * max(1.0, float(np.max(np.abs(target)))):
        raise InfeasibleError(
            name,
            f"no gains satisfy the matching condition (residual {resid:.3g}): the stacked input "
            "matrix [B_1 ... B_K] does not have full row rank",
        )
    return X


def ideal_gains(
    A: Any,
    B_list: Sequence[Any],
    A_star: Any,
    B_star: Any,
    n_features: int = 0,
    gravity_in_plant: bool = False,
) -> tuple[Gains, ...]:
    """Per-robot ideal gains (K_x*, K_r*, K_n*, W_φ* = 0, K_f*) of Appendix B.

    Args:
        A: (d, d) true state matrix; B_list: K matrices (d, f) true B_k.
        A_star, B_star: (d, d) reference model.
        n_features: p, rows of W_φ*.
    """
    Am = as_array(A, "A", ndim=2)
    d = Am.shape[0]
    As = as_array(A_star, "A_star", shape=(d, d))
    Bs = as_array(B_star, "B_star", shape=(d, d))
    if not B_list:
        raise InvalidInputError("B_list", "at least one robot")
    Bk = [as_array(b, f"B_list[{i}]", ndim=2) for i, b in enumerate(B_list)]
    f = Bk[0].shape[1]
    for i, b in enumerate(Bk):
        if b.shape != (d, f):
            raise InvalidInputError(f"B_list[{i}]", f"shape ({d}, {f}), got {b.shape}")
    B = np.hstack(Bk)  # (d, K f)
    Kx = _stacked_solve(B, As - Am, "A")
    Kr = _stacked_solve(B, Bs, "B_star")
    Kn = np.zeros_like(Kr) if gravity_in_plant else _stacked_solve(B, -Bs, "B_star")
    out = []
    for k, b in enumerate(Bk):
        rows = slice(k * f, (k + 1) * f)
        out.append(
            Gains(
                K_x=Kx[rows].T.copy(),
                K_r=Kr[rows].T.copy(),
                K_n=Kn[rows].T.copy(),
                W_phi=np.zeros((n_features, f)),
                K_f=np.asarray(np.linalg.solve(Bs, b).T, dtype=float).copy(),
            )
        )
    return tuple(out)


def team_matrices(
    true_params: ObjectParams, grasps: Sequence[Any], planar: bool, wrench: bool = False
) -> tuple[FloatArray, list[FloatArray]]:
    """True (A, [B_k]) of ``eqn:actual_model`` for a team with the given grasp points."""
    ref = ReferenceModel.from_params(true_params, planar)
    return ref.A_star, [input_matrix(true_params, r, planar, wrench) for r in grasps]


def ideal_gains_for_team(
    true_params: ObjectParams,
    nominal: ObjectParams,
    grasps: Sequence[Any],
    planar: bool,
    n_features: int = 0,
    wrench: bool = False,
    gravity_in_plant: bool = False,
) -> tuple[Gains, ...]:
    """:func:`ideal_gains` for true/nominal object parameters and grasp points r_k [m]."""
    if not isinstance(true_params, ObjectParams):
        raise InvalidInputError(
            "true_params", f"an ObjectParams, got {type(true_params).__name__}", true_params
        )
    if not isinstance(nominal, ObjectParams):
        raise InvalidInputError(
            "nominal", f"an ObjectParams, got {type(nominal).__name__}", nominal
        )
    size = 2 if planar else 3
    if isinstance(grasps, (str, bytes)) or len(grasps) == 0:
        raise InvalidInputError("grasps", "a non-empty sequence of grasp points", grasps)
    grasps = [as_vector(r, f"grasps[{k}]", size) for k, r in enumerate(grasps)]
    A, Bk = team_matrices(true_params, grasps, planar, wrench)
    ref = ReferenceModel.from_params(nominal, planar)
    return ideal_gains(A, Bk, ref.A_star, ref.B_star, n_features, gravity_in_plant)


__all__ = ["ideal_gains", "ideal_gains_for_team", "team_matrices"]
