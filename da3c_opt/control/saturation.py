"""Input saturation: positive µ-modification and control deficiency (Appendix A).

Box variant (the paper's, ``sec:mu_modification``), per task axis with F_kmax^δ = F_kmax − δ:

    F̄_k = (F_k + µ F_kmax^δ sat(F_k / F_kmax^δ)) / (1 + µ)
         = F_k                               if |F_k| <= F_kmax^δ
           (F_k + µ F_kmax^δ) / (1 + µ)      if F_k > F_kmax^δ
           (F_k − µ F_kmax^δ) / (1 + µ)      if F_k < −F_kmax^δ
    ΔF_k = F_kmax sat(F̄_k / F_kmax) − F_k,     applied force F_k + ΔF_k = clip(F̄_k, ±F_kmax).

The piecewise form is what is evaluated, so that ΔF_k is *exactly* zero inside the limits.

Polytope variant (ours): F_kmax sat(·/F_kmax) is the Euclidean projection onto the box
{|F| <= F_kmax}. Replacing the box by the robot's force polytope P = {F : A F <= b} and the
δ-box by the eroded polytope P_δ = {F : A F + |A| δ <= b} (the forces F for which the whole box
F ± δ stays in P; for a box P this is exactly F_kmax − δ) gives

    F̄_k = F_k                                  if F_k ∈ P_δ
           (F_k + µ Π_{P_δ}(F_k)) / (1 + µ)     otherwise
    applied = Π_P(F̄_k),   ΔF_k = applied − F_k.

The applied force is projected onto {A F <= b − 1e-12 · max b} so that joint torques recomputed
by the caller (τ = bias + Jᵀ F, rounded differently) never exceed τmax by a rounding error.
Π is the exact Euclidean projection: for task dimension m <= 3 by enumerating active sets of
1..m constraints (the projection is the projection onto the affine hull of its active face, so it
is the nearest feasible candidate), for larger m by a small QP solved with Clarabel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from itertools import combinations
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_vector
from da3c_opt.errors import InvalidInputError, SolverError

#: relative feasibility tolerance of the projection (scaled by 1 + max |b|)
FEAS_TOL = 1e-10
#: the applied force of the polytope variants satisfies A F <= b − SAFETY_MARGIN · max b
SAFETY_MARGIN = 1e-12


@dataclass(frozen=True)
class SaturationResult:
    """Result of saturating a nominal force F_k (f,) [N].

    Attributes:
        F_bar: (f,) µ-modified force F̄_k (equals F_k for the clipping baseline).
        F_applied: (f,) F_k + ΔF_k, the force the robot applies (within its limits).
        deficiency: (f,) ΔF_k, exactly zero when F_k is inside the δ-shrunk limits.
        saturated: True when ΔF_k ≠ 0.
    """

    F_bar: FloatArray
    F_applied: FloatArray
    deficiency: FloatArray
    saturated: bool


# --------------------------------------------------------------------------- box variant


def _mu_box(F: FloatArray, F_max: FloatArray, F_delta: FloatArray, mu: float) -> SaturationResult:
    """Hot path of :func:`mu_modification_box` without validation (plain floats per axis:
    several times faster than NumPy calls on 2–6 entries)."""
    Fl = F.tolist()
    Fd = F_delta.tolist()
    if all(-d <= v <= d for v, d in zip(Fl, Fd, strict=True)):
        return SaturationResult(F, F, np.zeros_like(F), False)
    Fm = F_max.tolist()
    k = 1.0 / (1.0 + mu)
    bar, app = [], []
    for v, d, m in zip(Fl, Fd, Fm, strict=True):
        if v > d:
            v_bar = (v + mu * d) * k
        elif v < -d:
            v_bar = (v - mu * d) * k
        else:
            v_bar = v
        bar.append(v_bar)
        app.append(m if v_bar > m else (-m if v_bar < -m else v_bar))
    applied = np.array(app)
    deficiency = applied - F
    return SaturationResult(np.array(bar), applied, deficiency, bool((deficiency != 0.0).any()))


def _check_limits(F: Any, F_max: Any, delta: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    Fv = as_vector(F, "F")
    f = Fv.shape[0]
    Fm = as_vector(F_max, "F_max", f)
    if np.any(Fm <= 0.0):
        raise InvalidInputError("F_max", "strictly positive per-axis limits [N]", F_max)
    dv = as_vector(delta, "delta", f)
    if np.any(dv <= 0.0) or np.any(dv >= Fm):
        raise InvalidInputError(
            "delta", f"0 < delta < F_max on every axis (F_max = {Fm.tolist()})", delta
        )
    return Fv, Fm, dv


def mu_modification_box(F: Any, F_max: Any, delta: Any, mu: float) -> SaturationResult:
    """µ-modification and control deficiency of Appendix A (``sec:mu_modification``), per axis.

    Args:
        F: (f,) nominal control input F_k [N].
        F_max: (f,) per-axis force limit F_kmax [N] (e.g. ``capability.max_box``), > 0.
        delta: (f,) safety margin δ [N], 0 < δ < F_max.
        mu: µ > 0, the design constant.

    Raises:
        InvalidInputError: bad shapes, non-positive F_max, δ outside (0, F_max), µ <= 0.
    """
    Fv, Fm, dv = _check_limits(F, F_max, delta)
    m = as_positive_scalar(mu, "mu")
    return _mu_box(Fv, Fm, Fm - dv, m)


def clip_box(F: Any, F_max: Any) -> SaturationResult:
    """Ability-agnostic saturation: the nominal F_k clipped to ±F_max (F̄ = F_k)."""
    Fv = as_vector(F, "F")
    Fm = as_vector(F_max, "F_max", Fv.shape[0])
    if np.any(Fm <= 0.0):
        raise InvalidInputError("F_max", "strictly positive per-axis limits [N]", F_max)
    return _clip_box(Fv, Fm)


def _clip_box(F: FloatArray, F_max: FloatArray) -> SaturationResult:
    applied = np.minimum(np.maximum(F, -F_max), F_max)
    deficiency = applied - F
    return SaturationResult(F, applied, deficiency, bool((deficiency != 0.0).any()))


# ----------------------------------------------------------------------- polytope variant


@cache
def _subsets(p: int, s: int) -> np.ndarray:
    """Index array (C(p, s), s) of all s-subsets of p constraints."""
    return np.array(list(combinations(range(p), s)), dtype=np.intp).reshape(-1, s)


def _pick(Y: FloatArray, ok: np.ndarray, x: FloatArray) -> int | None:
    """Index of the candidate row of Y nearest to x among those marked ok (None if none)."""
    if not ok.any():
        return None
    cand = np.flatnonzero(ok)
    return int(cand[int(np.argmin(np.sum((Y[cand] - x) ** 2, axis=1)))])


def _project_enum(A: FloatArray, b: FloatArray, x: FloatArray, tol: float) -> FloatArray:
    """Exact projection onto {A y <= b} for small m by active-set enumeration (no checks)."""
    return _project_enum_set(A, b, x, tol)[0]


def _project_enum_set(
    A: FloatArray, b: FloatArray, x: FloatArray, tol: float
) -> tuple[FloatArray, tuple[int, ...]]:
    """Exact projection onto {A y <= b} and its active set, by active-set enumeration.

    A candidate y = x − A_Sᵀ λ on the affine hull of the active set S (linearly independent
    rows) that is primal feasible with λ >= 0 satisfies the KKT conditions of the (strictly
    convex) projection QP, hence is the projection; by Carathéodory such an S exists with
    |S| <= m. Sets are tried by increasing size, so most calls stop after the single
    constraints (a facet) or the pairs (an edge in 3-D, a vertex in 2-D). Every such S holds a
    row violated at x, since Σ_S λ_s (a_s·x − b_s) = ‖x − y‖² > 0.
    """
    p, m = A.shape
    r = A @ x - b  # (p,)
    if (r <= 0.0).all():
        return x, ()
    g = np.einsum("ij,ij->i", A, A)  # (p,)
    # |S| = 1: violated constraints only (λ = r / |a|² > 0)
    lam = r / g
    Y = x - lam[:, None] * A  # (p, m)
    ok = (r > 0.0) & np.all(Y @ A.T <= b + tol, axis=1)
    k = _pick(Y, ok, x)
    if k is not None:
        return Y[k], (k,)
    viol = r > 0.0
    if m >= 2 and p >= 2:
        idx = _subsets(p, 2)
        idx = idx[viol[idx].any(axis=1)]
        i, j = idx[:, 0], idx[:, 1]
        gij = np.einsum("ij,ij->i", A[i], A[j])
        det = g[i] * g[j] - gij * gij
        good = det > 1e-12 * g[i] * g[j]
        det = np.where(good, det, 1.0)
        li = (g[j] * r[i] - gij * r[j]) / det
        lj = (g[i] * r[j] - gij * r[i]) / det
        Y = x - li[:, None] * A[i] - lj[:, None] * A[j]
        ok = good & (li >= -tol) & (lj >= -tol) & np.all(Y @ A.T <= b + tol, axis=1)
        k = _pick(Y, ok, x)
        if k is not None:
            return Y[k], (int(i[k]), int(j[k]))
    for s in range(3, min(m, p) + 1):
        idx = _subsets(p, s)
        idx = idx[viol[idx].any(axis=1)]
        As = A[idx]  # (N, s, m)
        gram = np.einsum("nsm,ntm->nst", As, As)  # (N, s, s)
        diag = np.einsum("nss->ns", gram)
        det = np.linalg.det(gram)
        good = np.abs(det) > 1e-12 * np.prod(diag, axis=1)
        if not good.any():
            continue
        lam_s = np.zeros((idx.shape[0], s))
        lam_s[good] = np.linalg.solve(gram[good], r[idx][good][..., None])[..., 0]
        Y = x - np.einsum("nsm,ns->nm", As, lam_s)
        ok = good & np.all(lam_s >= -tol, axis=1) & np.all(Y @ A.T <= b + tol, axis=1)
        k = _pick(Y, ok, x)
        if k is not None:
            return Y[k], tuple(int(v) for v in idx[k])
    raise InvalidInputError("polytope", "a non-empty polytope {A F <= b}", None)


def _try_active_set(
    A: FloatArray, b: FloatArray, x: FloatArray, S: tuple[int, ...], tol: float
) -> FloatArray | None:
    """The projection if the active set S satisfies KKT at x (warm start), else None."""
    if not S or max(S) >= A.shape[0]:
        return None
    As = A[list(S)]  # (s, m)
    rs = As @ x - b[list(S)]
    try:
        lam = np.linalg.solve(As @ As.T, rs)
    except np.linalg.LinAlgError:
        return None
    if (lam < -tol).any():
        return None
    y = x - lam @ As
    if (A @ y <= b + tol).all():
        return np.asarray(y, dtype=float)
    return None


def _project_qp(A: FloatArray, b: FloatArray, x: FloatArray) -> FloatArray:
    """Projection onto {A y <= b} by a QP solved with Clarabel (any dimension)."""
    import clarabel
    import scipy.sparse as sp

    p, m = A.shape
    P = sp.identity(m, format="csc")
    q = -x
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = 1e-12
    settings.tol_gap_rel = 1e-12
    settings.tol_feas = 1e-12
    solver = clarabel.DefaultSolver(
        P, q, sp.csc_matrix(A), b, [clarabel.NonnegativeConeT(p)], settings
    )
    sol = solver.solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        raise SolverError(
            f"polytope projection failed: {sol.status}", backend="clarabel", status=sol.status
        )
    y = np.asarray(sol.x, dtype=float)
    # pull the tiny interior-point infeasibility back inside along the violated rows
    viol = A @ y - b
    if np.any(viol > 0.0):
        y = _project_enum_small_fix(A, b, y)
    return y


def _project_enum_small_fix(A: FloatArray, b: FloatArray, y: FloatArray) -> FloatArray:
    """Scale y towards the origin (assumed interior) until A y <= b holds exactly."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(A @ y > 0.0, b / (A @ y), np.inf)
    t = min(1.0, float(np.min(ratios)))
    return y * t


def _project_2d(
    A: FloatArray | list[list[float]],
    b: FloatArray | list[float],
    x: FloatArray,
    tol: float,
) -> FloatArray | None:
    """Exact projection onto a polygon {A y <= b} in plain float arithmetic (the KKT
    enumeration of :func:`_project_enum` specialised to m = 2; every active set contains a
    violated constraint because Σ_S λ_s (a_s·x − b_s) = ‖x − y*‖² > 0). None if no candidate
    passes (numerical corner case; the caller falls back to the vectorised enumeration)."""
    rows = A.tolist() if isinstance(A, np.ndarray) else A
    bl = b.tolist() if isinstance(b, np.ndarray) else b
    x0, x1 = float(x[0]), float(x[1])
    r = [a0 * x0 + a1 * x1 - bi for (a0, a1), bi in zip(rows, bl, strict=True)]
    viol = [i for i, ri in enumerate(r) if ri > 0.0]

    def feasible(y0: float, y1: float) -> bool:
        for (a0, a1), bi in zip(rows, bl, strict=True):
            if a0 * y0 + a1 * y1 > bi + tol:
                return False
        return True

    # a primal-feasible candidate with λ >= 0 satisfies KKT, so it *is* the projection:
    # return the first one found (singles before pairs)
    for i in viol:
        a0, a1 = rows[i]
        lam = r[i] / (a0 * a0 + a1 * a1)
        y0, y1 = x0 - lam * a0, x1 - lam * a1
        if feasible(y0, y1):
            return np.array((y0, y1))
    p = len(rows)
    for i in viol:
        a0, a1 = rows[i]
        gi = a0 * a0 + a1 * a1
        for j in range(p):
            if j == i or (j in viol and j < i):
                continue
            c0, c1 = rows[j]
            gj = c0 * c0 + c1 * c1
            gij = a0 * c0 + a1 * c1
            det = gi * gj - gij * gij
            if det <= 1e-12 * gi * gj:
                continue
            li = (gj * r[i] - gij * r[j]) / det
            lj = (gi * r[j] - gij * r[i]) / det
            if li < -tol or lj < -tol:
                continue
            y0 = x0 - li * a0 - lj * c0
            y1 = x1 - li * a1 - lj * c1
            if feasible(y0, y1):
                return np.array((y0, y1))
    return None


def _project_polygon(A: FloatArray, b: FloatArray, x: FloatArray) -> FloatArray:
    """:func:`_project` for m = 2 in plain float arithmetic (inside test, tolerance, the
    projection and the final feasibility pull), ~3× faster than the NumPy calls on 8 rows."""
    rows = A.tolist()
    bl = b.tolist()
    x0, x1 = float(x[0]), float(x[1])
    inside = True
    amax = 0.0
    for (a0, a1), bi in zip(rows, bl, strict=True):
        if a0 * x0 + a1 * x1 > bi:
            inside = False
        amax = max(amax, abs(a0), abs(a1))
    if inside:
        return x
    tol = FEAS_TOL * (1.0 + max(abs(v) for v in bl)) + 1e-12 * amax * max(abs(x0), abs(x1))
    y = _project_2d(rows, bl, x, tol)
    if y is None:
        y = _project_enum(A, b, x, tol)
    y0, y1 = float(y[0]), float(y[1])
    shrink = 1.0
    for (a0, a1), bi in zip(rows, bl, strict=True):
        ay = a0 * y0 + a1 * y1
        if ay > bi:
            shrink = min(shrink, bi / ay)
    return y if shrink == 1.0 else _pull_inside(A, b, y, shrink)


def _project(
    A: FloatArray, b: FloatArray, x: FloatArray, hint: list[tuple[int, ...]] | None = None
) -> FloatArray:
    """Projection onto {A y <= b} (origin strictly inside), returned exactly feasible: the
    rounding error of the active-set solve (~1e-16 |A| |x|) is removed by pulling y towards
    the origin by a factor 1 − O(1e-16).

    ``hint`` (m = 3): a one-element list holding the active set of the previous call; it is
    tried first (a KKT check, exact) and updated, since successive control steps nearly
    always project onto the same face."""
    if A.shape[1] == 2:
        return _project_polygon(A, b, x)
    Ax = A @ x
    if (Ax <= b).all():
        return x
    scale = float(np.abs(A).max()) * float(np.abs(x).max())
    tol = FEAS_TOL * (1.0 + float(np.abs(b).max())) + 1e-12 * scale
    m = A.shape[1]
    y: FloatArray | None = None
    if m <= 3:
        if hint is not None and hint:
            y = _try_active_set(A, b, x, hint[0], tol)
        if y is None:
            y, S = _project_enum_set(A, b, x, tol)
            if hint is not None:
                hint[:] = [S]
    else:
        y = _project_qp(A, b, x)
    Ay = A @ y
    if (Ay > b).any():
        y = _pull_inside(
            A, b, y, float(np.min(np.where(Ay > b, b / np.where(Ay > b, Ay, 1.0), 1.0)))
        )
    return y


def _pull_inside(A: FloatArray, b: FloatArray, y: FloatArray, shrink: float) -> FloatArray:
    """y scaled by ``shrink`` (< 1, from min b_i / a_i·y) and, if rounding still leaves a row
    1 ulp outside, by a few more ulps: A y <= b then holds exactly in float arithmetic (for
    m = 2 as :func:`_inside_2d` evaluates it, like every other test of the 2-D path)."""
    planar = y.shape[0] == 2
    for k in range(8):
        z = y * (shrink * (1.0 - 4e-16 * k))
        if _inside_2d(A, b, z) if planar else (A @ z <= b).all():
            return z
    return y * (shrink * (1.0 - 1e-12))


def _inside_2d(A: FloatArray, b: FloatArray, z: FloatArray) -> bool:
    """A z <= b for m = 2 with each row evaluated as a0 z0 + a1 z1 in plain floats (A @ z
    rounds as the BLAS kernel does, e.g. with a fused multiply-add, which varies by machine
    and which the generated code of :mod:`da3c_opt.symbolic.polytope_step` cannot follow)."""
    z0, z1 = float(z[0]), float(z[1])
    return all(a0 * z0 + a1 * z1 <= bi for (a0, a1), bi in zip(A.tolist(), b.tolist(), strict=True))


def check_polytope(A: Any, b: Any, f: int | None = None) -> tuple[FloatArray, FloatArray]:
    """Validate an H-representation {F : A F <= b}: A (p, f), b (p,), the origin strictly inside."""
    Am = as_array(A, "polytope.A", ndim=2)
    if f is not None and Am.shape[1] != f:
        raise InvalidInputError("polytope.A", f"shape (p, {f}), got {Am.shape}", A)
    bv = as_vector(b, "polytope.b", Am.shape[0])
    if np.any(bv <= 0.0):
        raise InvalidInputError(
            "polytope.b", "b > 0 (zero force strictly inside the force polytope)", b
        )
    keep = np.abs(Am).sum(axis=1) > 0.0  # 0·F <= b > 0 never binds: drop such rows
    if not keep.all():
        Am, bv = Am[keep], bv[keep]
    return Am, bv


def project_onto_polytope(A: Any, b: Any, x: Any) -> FloatArray:
    """Euclidean projection of x (f,) onto {F : A F <= b} (exact for f <= 3, QP otherwise).

    Args:
        A: (p, f), b: (p,) H-representation, e.g. ``force_polytope(J, tau_max, bias)``.
        x: (f,) point [N].
    """
    Am, bv = check_polytope(A, b)
    xv = as_vector(x, "x", Am.shape[1])
    return _project(Am, bv, xv)


def erode_polytope(A: Any, b: Any, delta: Any) -> FloatArray:
    """b_δ (p,) = b − |A| δ: {A F <= b_δ} = {F : F + [−δ, δ] ⊂ P} (Minkowski erosion by the δ-box).

    Raises:
        InvalidInputError (``delta``): the eroded polytope does not contain the origin strictly,
            i.e. δ is too large for this polytope (the analogue of δ >= F_max).
    """
    Am, bv = check_polytope(A, b)
    dv = as_vector(delta, "delta", Am.shape[1])
    if np.any(dv <= 0.0):
        raise InvalidInputError("delta", "delta > 0 on every axis", delta)
    return _erode(Am, bv, dv)


def _erode(A: FloatArray, b: FloatArray, delta: FloatArray) -> FloatArray:
    bd = b - np.abs(A) @ delta
    if (bd <= 0.0).any():
        raise InvalidInputError(
            "delta",
            "a margin small enough that the δ-eroded force polytope still contains the zero "
            "force (the polytope analogue of delta < F_max)",
            delta,
        )
    return bd


def _mu_polytope(
    F: FloatArray,
    A: FloatArray,
    b: FloatArray,
    b_delta: FloatArray,
    mu: float,
    hints: tuple[list[tuple[int, ...]], list[tuple[int, ...]]] | None = None,
) -> SaturationResult:
    if _inside_2d(A, b_delta, F) if F.shape[0] == 2 else (A @ F <= b_delta).all():
        zero = np.zeros_like(F)
        return SaturationResult(F, F, zero, False)
    h_delta, h_full = hints if hints is not None else (None, None)
    F_bar = (F + mu * _project(A, b_delta, F, h_delta)) / (1.0 + mu)
    applied = _project(A, _safe(b), F_bar, h_full)
    deficiency = applied - F
    return SaturationResult(F_bar, applied, deficiency, bool((deficiency != 0.0).any()))


def mu_modification_polytope(F: Any, A: Any, b: Any, delta: Any, mu: float) -> SaturationResult:
    """µ-modification against the robot's force polytope {A F <= b} (module docstring).

    Args:
        F: (f,) nominal control input F_k [N].
        A, b: (p, f), (p,) force polytope H-representation (origin strictly inside).
        delta: (f,) safety margin δ [N] (per axis, eroding the polytope by the δ-box).
        mu: µ > 0.
    """
    Am, bv = check_polytope(A, b)
    Fv = as_vector(F, "F", Am.shape[1])
    m = as_positive_scalar(mu, "mu")
    bd = erode_polytope(Am, bv, delta)
    return _mu_polytope(Fv, Am, bv, bd, m)


def clip_polytope(F: Any, A: Any, b: Any) -> SaturationResult:
    """Ability-agnostic saturation against the polytope: applied = Π_P(F_k), F̄ = F_k."""
    Am, bv = check_polytope(A, b)
    Fv = as_vector(F, "F", Am.shape[1])
    return _clip_polytope(Fv, Am, bv)


def _safe(b: FloatArray) -> FloatArray:
    """b shrunk by SAFETY_MARGIN · max b (at most half of any b_i): an applied force on the
    polytope's face then keeps its joint torques within the limits even after the caller
    recomputes τ = bias + Jᵀ F with its own rounding (~1e-16 relative)."""
    return b - np.minimum(SAFETY_MARGIN * float(b.max()), 0.5 * b)


def _clip_polytope(
    F: FloatArray, A: FloatArray, b: FloatArray, hint: list[tuple[int, ...]] | None = None
) -> SaturationResult:
    applied = _project(A, _safe(b), F, hint)
    deficiency = applied - F
    return SaturationResult(F, applied, deficiency, bool((deficiency != 0.0).any()))


__all__ = [
    "SaturationResult",
    "check_polytope",
    "clip_box",
    "clip_polytope",
    "erode_polytope",
    "mu_modification_box",
    "mu_modification_polytope",
    "project_onto_polytope",
]
