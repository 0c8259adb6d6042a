"""CasADi expression of the polytope saturation of one planar robot (f = 2).

The same operations, in the same order and with the same tolerances, as the Python path of
:mod:`da3c_opt.control.saturation` for a polygon P = {F : A F <= b} with p facets:

* the Euclidean projection Π onto a polygon (``_project_polygon``): the point itself if it is
  inside; else the first KKT candidate that is feasible within the tolerance
  tol = FEAS_TOL (1 + max |b|) + 1e-12 max |A| max |x|, in the order of ``_project_2d`` — the
  projections onto the violated facet lines (λ = r_i / |a_i|² > 0) in facet order, then the
  vertices of the violated facets with the other facets (λ_i, λ_j >= −tol, Gram determinant
  above 1e-12 |a_i|² |a_j|²); then the pull inside (``_pull_inside``: y scaled by
  min b_i / a_i·y over the rows still outside, and by 4 more ulps at a time up to 7 times);
* the ability-agnostic clipping (``_clip_polytope``): applied = Π_{P_safe}(F), F̄ = F;
* the µ-modification on the polytope (``_mu_polytope``, module docstring of
  :mod:`da3c_opt.control.saturation`): F̄ = F, applied = F inside the δ-eroded polygon
  P_δ = {A F <= b_δ}; otherwise F̄ = (F + µ Π_{P_δ}(F)) / (1 + µ), applied = Π_{P_safe}(F̄),

with P_safe = {A F <= b_safe}, b_safe = b − SAFETY_MARGIN · max b (``_safe``). By the KKT
conditions of the projection the first feasible candidate is *the* projection (the candidate
chain of the Python path is a sequence of early returns; here a chain of ``if_else`` in the
same order). When no candidate passes (a degenerate polygon: the Python path then tries its
vectorised enumeration, which raises for such polygons) the result is NaN, which the caller
turns into the error of the Python path (:func:`da3c_opt.team.generated_polytope.
check_projections`).

Parameters of robot k (appended to its block of :class:`~da3c_opt.symbolic.team_step.
TeamStepLayout` when ``n_facets`` = p > 0; :func:`polytope_param_sizes`): A (p, 2) row-major,
b_safe (p,) [N], b_δ (p,) [N], and the three constants of the tolerances FEAS_TOL (1 + max
|b_safe|), FEAS_TOL (1 + max |b_δ|) [N] and 1e-12 max |A| (all computed in Python, as the
Python path computes them).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import casadi as ca

F = 2  # planar force dimension
#: the scale factors 1 − 4e-16 k of ``saturation._pull_inside`` (k = 0..7), and its last resort
PULL_FACTORS = tuple(1.0 - 4e-16 * k for k in range(8))
PULL_LAST = 1.0 - 1e-12

Vec = list[Any]


def polytope_param_sizes(n_facets: int) -> dict[str, int]:
    """Sizes of one robot's polytope parameters (module docstring) for p = ``n_facets``."""
    return {"poly_A": F * n_facets, "poly_b": n_facets, "poly_bd": n_facets, "poly_tol": 3}


def _dot(a: Sequence[Any], y: Sequence[Any]) -> Any:
    """a0 y0 + a1 y1, in that order (as the plain-float loops of the Python path)."""
    return a[0] * y[0] + a[1] * y[1]


def _all(conds: Sequence[Any]) -> Any:
    acc = conds[0]
    for c in conds[1:]:
        acc = ca.logic_and(acc, c)
    return acc


def _select(cands: Sequence[tuple[Any, Vec]], last: Vec) -> Vec:
    """The first candidate y whose condition holds (``last`` if none): an ``if_else`` chain."""
    out = list(last)
    for ok, y in reversed(cands):
        out = [ca.if_else(ok, y[i], out[i]) for i in range(F)]
    return out


def _facets(A: Any, b: Any, x: Any, p: int) -> tuple[list[Vec], Vec, Vec, Vec, Vec]:
    """Rows (a0, a1) of A, b, x as lists, residuals r_i = a_i·x − b_i and |a_i|²."""
    rows = [[A[F * i], A[F * i + 1]] for i in range(p)]
    bl = [b[i] for i in range(p)]
    xl = [x[0], x[1]]
    r = [_dot(a, xl) - bi for a, bi in zip(rows, bl, strict=True)]
    g = [a[0] * a[0] + a[1] * a[1] for a in rows]
    return rows, bl, xl, r, g


def _feasible(rows: Sequence[Vec], b: Sequence[Any], y: Vec, tol: Any) -> Any:
    """a_i·y <= b_i + tol on every row (``_project_2d``'s ``feasible``)."""
    return _all([_dot(a, y) <= bi + tol for a, bi in zip(rows, b, strict=True)])


def _singles(rows: Sequence[Vec], b: Vec, x: Vec, r: Vec, g: Vec, tol: Any) -> list[Any]:
    """The projections onto the violated facet lines (λ = r_i / |a_i|² > 0), in facet order,
    each with its acceptance condition."""
    out = []
    for i, a in enumerate(rows):
        lam = r[i] / g[i]
        y = [x[0] - lam * a[0], x[1] - lam * a[1]]
        out.append((ca.logic_and(r[i] > 0.0, _feasible(rows, b, y, tol)), y))
    return out


def _pairs(rows: Sequence[Vec], b: Vec, x: Vec, r: Vec, g: Vec, tol: Any) -> list[Any]:
    """The vertices of a violated facet i with each other facet j in ``_project_2d``'s order
    (i ascending, j ascending; a pair of two violated facets once, at the smaller i), each with
    its acceptance condition (Gram determinant above 1e-12 |a_i|² |a_j|², λ >= −tol,
    feasible)."""
    ntol = -tol
    viol = [ri > 0.0 for ri in r]
    out = []
    for i, a in enumerate(rows):
        for j, c in enumerate(rows):
            if j == i:
                continue
            on = viol[i] if j > i else ca.logic_and(viol[i], ca.logic_not(viol[j]))
            gij = a[0] * c[0] + a[1] * c[1]
            det = g[i] * g[j] - gij * gij
            good = det > 1e-12 * g[i] * g[j]
            det = ca.if_else(good, det, 1.0)
            li = (g[j] * r[i] - gij * r[j]) / det
            lj = (g[i] * r[j] - gij * r[i]) / det
            y = [x[0] - li * a[0] - lj * c[0], x[1] - li * a[1] - lj * c[1]]
            out.append((_all([on, good, li >= ntol, lj >= ntol, _feasible(rows, b, y, tol)]), y))
    return out


def _branch(name: str, args: list[Any], if_zero: Any, otherwise: Any) -> ca.Function:
    """``(c, *args) -> if_zero if c == 0 else otherwise``: a real branch in the generated C
    (``Function.conditional``: only the chosen side runs), in a function that is called, not
    inlined (``never_inline``), so its C is emitted once however often a step calls it."""
    f0 = ca.Function(f"{name}_0", args, [if_zero])
    f1 = ca.Function(f"{name}_1", args, [otherwise])
    sw = ca.Function.conditional(f"{name}_switch", [f0], f1)
    margs = [ca.MX.sym("c"), *(ca.MX.sym(f"a{i}", a.sparsity()) for i, a in enumerate(args))]
    return ca.Function(name, margs, [sw(*margs)], {"never_inline": True})


@cache
def _pair_stage(p: int) -> ca.Function:
    """``(found, A, b, x, tol, y_single) -> y``: the first accepted vertex (NaN if none) when
    no single was accepted (``found`` = 0), else y_single."""
    A, b, x = ca.SX.sym("A", F * p), ca.SX.sym("b", p), ca.SX.sym("x", F)
    tol, y1 = ca.SX.sym("tol"), ca.SX.sym("y", F)
    rows, bl, xl, r, g = _facets(A, b, x, p)
    nan = ca.SX(float("nan"))
    y = ca.vertcat(*_select(_pairs(rows, bl, xl, r, g, tol), [nan, nan]))
    return _branch(f"da3c_polygon_vertex_{p}", [A, b, x, tol, y1], y, y1)


@cache
def _pull_stage(p: int) -> ca.Function:
    """``(keep, A, b, y, shrink) -> z``: ``saturation._pull_inside`` (y scaled by shrink, then
    by 4 more ulps at a time until every a_i·z <= b_i) unless ``keep`` (shrink = 1: z = y)."""
    A, b, y, shrink = ca.SX.sym("A", F * p), ca.SX.sym("b", p), ca.SX.sym("y", F), ca.SX.sym("s")
    rows, bl, yl, _, _ = _facets(A, b, y, p)
    cands = []
    for c in PULL_FACTORS:
        s = shrink * c
        z = [yl[0] * s, yl[1] * s]
        cands.append((_all([_dot(a, z) <= bi for a, bi in zip(rows, bl, strict=True)]), z))
    s_last = shrink * PULL_LAST
    pulled = ca.vertcat(*_select(cands, [yl[0] * s_last, yl[1] * s_last]))
    return _branch(f"da3c_polygon_pull_{p}", [A, b, y, shrink], pulled, y)


@cache
def _projection_call(p: int) -> ca.Function:
    """``(inside, A, b, x, tol_b, tol_a) -> y``: y = x when ``inside``, else the first
    accepted candidate (singles, then :func:`_pair_stage`) pulled inside (:func:`_pull_stage`)
    — ``_project_polygon``'s early returns as branches, so a point inside costs a test and a
    point projected onto a facet does not evaluate the p (p − 1) vertex candidates."""
    A, b, x = ca.SX.sym("A", F * p), ca.SX.sym("b", p), ca.SX.sym("x", F)
    tol_b, tol_a = ca.SX.sym("tol_b"), ca.SX.sym("tol_a")
    rows, bl, xl, r, g = _facets(A, b, x, p)
    tol = tol_b + tol_a * ca.fmax(ca.fabs(x[0]), ca.fabs(x[1]))
    singles = _singles(rows, bl, xl, r, g, tol)
    found = singles[0][0]
    for ok, _ in singles[1:]:
        found = ca.logic_or(found, ok)
    nan = ca.SX(float("nan"))
    y1 = ca.vertcat(*_select(singles, [nan, nan]))
    y = _pair_stage(p)(found, A, b, x, tol, y1)
    yl = [y[0], y[1]]
    shrink: Any = ca.SX(1.0)
    for a, bi in zip(rows, bl, strict=True):
        ay = _dot(a, yl)
        shrink = ca.if_else(ay > bi, ca.fmin(shrink, bi / ay), shrink)
    z = _pull_stage(p)(shrink == 1.0, A, b, y, shrink)
    return _branch(f"da3c_polygon_{p}", [A, b, x, tol_b, tol_a], z, x)


def project_polygon(rows: Sequence[Vec], b: Sequence[Any], x: Vec, tol_b: Any, tol_a: Any) -> Vec:
    """Π_{A y <= b}(x) as ``saturation._project_polygon`` (module docstring); NaN when no
    candidate passes.

    Args:
        rows: the p rows (a0, a1) of A; b: (p,) [N]; x: (2,) point [N].
        tol_b: FEAS_TOL (1 + max |b|) [N]; tol_a: 1e-12 max |A|.
    """
    inside = _all([_dot(a, x) <= bi for a, bi in zip(rows, b, strict=True)])
    A = ca.vertcat(*(v for a in rows for v in a))
    y = _projection_call(len(rows))(inside, A, ca.vertcat(*b), ca.vertcat(*x), tol_b, tol_a)
    return [y[0], y[1]]


def polygon_projection(n_facets: int) -> ca.Function:
    """``project(A, b, x, tol_b, tol_a) -> y`` (:func:`project_polygon` as a function of
    A (p, 2) row-major, b (p,), x (2,) and the tolerance constants; for tests)."""
    p = n_facets
    A = ca.SX.sym("A", F * p)
    b = ca.SX.sym("b", p)
    x = ca.SX.sym("x", F)
    tb, ta = ca.SX.sym("tol_b"), ca.SX.sym("tol_a")
    rows = [[A[F * i], A[F * i + 1]] for i in range(p)]
    y = project_polygon(rows, [b[i] for i in range(p)], [x[0], x[1]], tb, ta)
    return ca.Function(f"da3c_polygon_projection_{p}", [A, b, x, tb, ta], [ca.vertcat(*y)])


def saturate_polygon(
    rows: Sequence[Vec],
    b_safe: Sequence[Any],
    b_delta: Sequence[Any] | None,
    tols: Sequence[Any],
    mu: Any,
    Fk: Vec,
) -> tuple[Vec, Vec]:
    """(F̄, applied) of one robot (module docstring) on the polygon of rows (a0, a1) (p,),
    b_safe (p,) [N], b_δ (p,) [N] (``None``: the ability-agnostic clipping), the tolerance
    constants (FEAS_TOL (1 + max |b_safe|), FEAS_TOL (1 + max |b_δ|) [N], 1e-12 max |A|), µ
    and the nominal force Fk (2,) [N]; the same expression for a fixed polygon
    (:func:`saturate_polytope`) and an arm's polygon of the step
    (:mod:`da3c_opt.symbolic.arm_polytope`)."""
    if b_delta is None:
        return list(Fk), project_polygon(rows, b_safe, Fk, tols[0], tols[2])
    inside = _all([_dot(a, Fk) <= bi for a, bi in zip(rows, b_delta, strict=True)])
    Pd = project_polygon(rows, b_delta, Fk, tols[1], tols[2])
    one_mu = 1.0 + mu
    bar = [(Fk[i] + mu * Pd[i]) / one_mu for i in range(F)]
    app = project_polygon(rows, b_safe, bar, tols[0], tols[2])
    bar = [ca.if_else(inside, Fk[i], bar[i]) for i in range(F)]
    app = [ca.if_else(inside, Fk[i], app[i]) for i in range(F)]
    return bar, app


def saturate_polytope(p: Any, ps: dict[str, slice], Fk: Vec, n_facets: int, aware: bool) -> Any:
    """(F̄, applied) of one robot (module docstring) from its parameters ``p[ps[...]]``
    (:func:`polytope_param_sizes`) and its nominal force Fk (2,) [N]."""
    A = p[ps["poly_A"]]
    rows = [[A[F * i], A[F * i + 1]] for i in range(n_facets)]
    b_safe = [p[ps["poly_b"]][i] for i in range(n_facets)]
    tols = p[ps["poly_tol"]]
    b_delta = [p[ps["poly_bd"]][i] for i in range(n_facets)] if aware else None
    return saturate_polygon(rows, b_safe, b_delta, [tols[i] for i in range(3)], p[ps["mu"]], Fk)


__all__ = [
    "PULL_FACTORS",
    "polygon_projection",
    "polytope_param_sizes",
    "project_polygon",
    "saturate_polygon",
    "saturate_polytope",
]
