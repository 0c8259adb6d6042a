"""Polytope saturation on the generated team engine: each robot's polygon parameters of
:mod:`da3c_opt.symbolic.polytope_step`, computed as the Python path computes them.

The Python path (:func:`da3c_opt.team.loop.run` and
:meth:`~da3c_opt.control.AdaptiveController._saturate`) builds robot j's force set at every step
(:func:`da3c_opt.team.force_sets.force_set`: its fixed polygon or the box of its limits, scaled
by the force-limit events), drops the rows with A_i = 0, erodes it by the constant δ_j
(b_δ = b − |A| δ_j) and projects onto {A F <= b_δ} and {A F <= b_safe} (``saturation._safe``).
Here the same numbers are computed once per chunk (a fixed polygon only changes at events).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.saturation import FEAS_TOL, _erode, _safe
from da3c_opt.errors import InvalidInputError
from da3c_opt.team.force_sets import force_set
from da3c_opt.team.setup import TeamSetup


def _polygon(
    setup: TeamSetup, j: int, F_lim: FloatArray, scale: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Robot j's (A (p, 2), b (p,), |A|) without the rows A_i = 0 (as the controller)."""
    A, b = force_set(setup, None, j, F_lim, scale)
    absA = np.abs(A)
    row = absA.sum(axis=1)
    if not row.min() > 0.0:
        keep = row > 0.0
        A, b, absA = A[keep], b[keep], absA[keep]
    return A, b, absA


def n_facets(setup: TeamSetup) -> int:
    """p, the facets of every robot's fixed polygon (0 with the box saturation, and with arms:
    their polygons change every step, :mod:`da3c_opt.symbolic.arm_polytope`).

    Raises:
        InvalidInputError: the robots' polygons have different numbers of facets (names
            ``force_sets``).
    """
    if setup.saturation != "polytope" or setup.arms is not None:
        return 0
    K = setup.scenario.n_robots
    ones = np.ones(K)
    sizes = {_polygon(setup, j, setup.F_lim0, ones)[0].shape[0] for j in range(K)}
    if len(sizes) != 1:
        raise InvalidInputError(
            "force_sets", "polygons with the same number of facets (generated engine)", sizes
        )
    return sizes.pop()


def _tol_b(b: FloatArray) -> float:
    """FEAS_TOL (1 + max |b|), as ``saturation._project_polygon``."""
    return FEAS_TOL * (1.0 + max(abs(v) for v in b.tolist()))


def fill_polytope_params(
    setup: TeamSetup,
    pslices: Sequence[dict[str, slice]],
    p_in: FloatArray,
    F_lim: FloatArray,
    scale: FloatArray,
    on: Any,
) -> None:
    """Robot polygons of the next chunk into ``p_in``: F_lim (K, 2) [N] limits, scale (K,)
    force-limit scales, on (K,) robots on.

    Raises:
        InvalidInputError: δ too large for an active robot's polygon (names ``delta``, as the
            controller).
    """
    for j, ps in enumerate(pslices):
        A, b, absA = _polygon(setup, j, F_lim, scale)
        b_safe = _safe(b)
        if setup.aware:
            assert setup.delta is not None
            b_delta = b - absA @ setup.delta[j]
            if on[j] and not b_delta.min() > 0.0:
                _erode(A, b, setup.delta[j])  # raises the controller's error naming ``delta``
        else:
            b_delta = b_safe  # unused
        p_in[ps["poly_A"]] = A.ravel()
        p_in[ps["poly_b"]] = b_safe
        p_in[ps["poly_bd"]] = b_delta
        p_in[ps["poly_tol"]] = (_tol_b(b_safe), _tol_b(b_delta), 1e-12 * float(absA.max()))


def check_projections(R: FloatArray, on: Any) -> None:
    """The error of the Python path where a projection found no candidate (NaN applied force;
    :mod:`da3c_opt.symbolic.polytope_step`): R (n, K, ROBOT_OUT) one chunk's outputs.

    Raises:
        InvalidInputError: names ``polytope``, as ``saturation._project_enum``.
    """
    for j in range(R.shape[1]):
        if on[j] and not np.isfinite(R[:, j, 7:9]).all():
            raise InvalidInputError("polytope", "a non-empty polytope {A F <= b}", None)


__all__ = ["check_projections", "fill_polytope_params", "n_facets"]
