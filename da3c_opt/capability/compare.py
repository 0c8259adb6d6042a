"""Solver comparison: every registered backend and solver on capability problems.

For each problem the exact answer of ``eq:maximum_force`` is computed twice, independently:

1. the closed-form ratio test (:mod:`da3c_opt.capability.closed_form`);
2. the ray–boundary intersection of the exact vertex set: the vertices of the force polytope
   (:func:`da3c_opt.geometry.force_polytope`, exact active-set enumeration) are handed to qhull
   (``scipy.spatial.ConvexHull``), whose facets are ``nᵀF + c <= 0``; the ray F = α d leaves the
   polytope at ``α* = min over facets with nᵀd > 0 of (−c) / (nᵀd)`` (the origin is inside, so
   c < 0 on every facet).

The vertex-based α* is the reference; the closed form is checked against it (and any
disagreement beyond :data:`REFERENCE_RTOL` is an error of this module, raised, not hidden).
Every backend/solver pair then solves each problem ``repeat`` times after one warm-up solve (so
problem construction, DPP compilation and C code generation are excluded from the timings); a
solver that fails becomes a row with its status, never a crash.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.capability.closed_form import solve_closed_form
from da3c_opt.capability.problem import DirectionalProblem, directional_problem
from da3c_opt.capability.registry import available_backends, get_backend
from da3c_opt.errors import Da3cError, InvalidInputError, SolverError

#: the closed form must match the vertex reference to this relative tolerance
REFERENCE_RTOL = 1e-9


@dataclass(frozen=True)
class ExactReference:
    """The exact directional maximum of one problem, by two independent methods.

    Attributes:
        alpha: α* [N] from the vertex set (signed: negative when a two-sided problem's larger
            force points against the direction).
        force: (m,) α*·d [N], the reference force.
        closed_form_alpha: α* [N] of the closed-form ratio test.
        n_vertices: number of exact vertices of the force polytope.
        n_facets: number of qhull facets (simplices) used for the ray test.
        discrepancy: |closed form − vertex| / max(|α*|, 1) (relative).
        d: (m,) the unit direction.
        alpha_with: the largest α >= 0 with α d feasible [N].
        alpha_against: for two-sided problems, the largest α >= 0 with −α d feasible [N]
            (``None`` for same-sense problems).
    """

    alpha: float
    force: FloatArray
    closed_form_alpha: float
    n_vertices: int
    n_facets: int
    discrepancy: float
    d: FloatArray
    alpha_with: float
    alpha_against: float | None = None

    @property
    def magnitude(self) -> float:
        """|α*| [N]."""
        return abs(self.alpha)

    def optimal_forces(self, rtol: float = REFERENCE_RTOL) -> list[FloatArray]:
        """Every optimal force (two: ±α d, for a two-sided problem whose two senses tie)."""
        if self.alpha_against is None:
            return [self.force]
        best = max(self.alpha_with, self.alpha_against)
        tol = rtol * max(best, 1.0)
        out = []
        if self.alpha_with >= best - tol:
            out.append(self.alpha_with * self.d)
        if self.alpha_against >= best - tol:
            out.append(-self.alpha_against * self.d)
        return out

    def error_of(self, force: FloatArray) -> float:
        """‖F − F*‖ [N] to the nearest optimal force."""
        return min(float(np.linalg.norm(force - f)) for f in self.optimal_forces())


@dataclass(frozen=True)
class ComparisonRow:
    """One backend/solver on one problem.

    Attributes:
        problem: problem name.
        backend: backend name.
        solver: solver name (``None`` for the closed form).
        median_time: median wall-clock time of one solve [s] over ``repeats`` solves, measured
            around the backend's solve of the already validated problem, after one untimed
            warm-up solve (``None`` when the solver failed).
        reported_time: median of the backends' own ``solve_time`` [s] (``None`` on failure).
        magnitude: the backend's |F| [N] (``None`` on failure).
        reference: the exact |F| [N] (vertex-based).
        abs_error: ‖F − F*‖ [N] (``None`` on failure); for a two-sided problem whose two
            senses tie, the distance to the nearer of ±α* d.
        rel_error: ‖F − F*‖ / ‖F*‖ (``None`` on failure).
        tolerance: the backend's documented relative tolerance for this solver.
        status: the solver's status (``"optimal"``), or the error that stopped it.
        repeats: number of timed solves.
    """

    problem: str
    backend: str
    solver: str | None
    median_time: float | None
    reported_time: float | None
    magnitude: float | None
    reference: float
    abs_error: float | None
    rel_error: float | None
    tolerance: float
    status: str
    repeats: int

    @property
    def ok(self) -> bool:
        """Solved optimally and within the backend's tolerance of the exact answer."""
        return (
            self.status == "optimal"
            and self.rel_error is not None
            and self.rel_error <= self.tolerance
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary (``ok`` included)."""
        return {
            "problem": self.problem,
            "backend": self.backend,
            "solver": self.solver,
            "median_time": self.median_time,
            "reported_time": self.reported_time,
            "magnitude": self.magnitude,
            "reference": self.reference,
            "abs_error": self.abs_error,
            "rel_error": self.rel_error,
            "tolerance": self.tolerance,
            "status": self.status,
            "repeats": self.repeats,
            "ok": self.ok,
        }


def _ray_exit(hull_eq: FloatArray, d: FloatArray) -> float:
    """α at which the ray α d (α >= 0) leaves {F : n_iᵀ F + c_i <= 0 for all i}."""
    nd = hull_eq[:, :-1] @ d
    c = hull_eq[:, -1]
    scale = float(np.max(np.abs(hull_eq[:, :-1])))
    hit = nd > 1e-12 * scale
    if not np.any(hit):  # cannot happen for a bounded polytope
        raise InvalidInputError("direction", "a direction in which the polytope is bounded")
    return float(np.min(-c[hit] / nd[hit]))


def vertex_reference(p: DirectionalProblem, two_sided: bool = False) -> ExactReference:
    """Exact α* by ray–boundary intersection of the exact vertex set (see module doc).

    Args:
        p: a validated :class:`DirectionalProblem` (``eq:maximum_force``).
        two_sided: also allow the force against ``p.d``; the larger magnitude wins (ties go to
            the same sense, as in the closed form).

    Raises:
        Da3cError: the closed form and the vertex method disagree by more than
            :data:`REFERENCE_RTOL` (a bug, not a property of the problem).
        SolverError: qhull cannot build the hull of the vertex set (``solver="qhull"``).
    """
    from scipy.spatial import ConvexHull, QhullError

    from da3c_opt.geometry.polytopes import force_polytope

    # α* is linear in (hi, bias, lo): solve at unit scale (a power of two, so exactly) and scale
    # back, so that limits far from 1 N·m neither collapse the vertex set nor upset qhull
    top = float(max(np.max(np.abs(p.hi)), np.max(np.abs(p.lo))))
    scale = 2.0 ** float(np.round(np.log2(top))) if top > 0.0 else 1.0
    poly = force_polytope(p.J, p.hi / scale, p.bias / scale, p.lo / scale)
    V = poly.vertices
    if p.m == 1:
        eq = np.array([[1.0, -float(V.max())], [-1.0, float(V.min())]])
    else:
        try:
            eq = ConvexHull(V).equations  # (f, m + 1): n·F + c <= 0 inside
        except (QhullError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SolverError(
                f"qhull cannot build the hull of the {V.shape[0]} polytope vertices ({first})",
                backend="vertex_reference",
                solver="qhull",
            ) from None
    eq = eq * np.r_[np.ones(p.m), scale]  # n·F + c·scale <= 0 at the true scale
    a_pos = _ray_exit(eq, p.d)
    alpha = a_pos
    a_neg: float | None = None
    if two_sided:
        a_neg = _ray_exit(eq, -p.d)
        alpha = a_pos if a_pos >= a_neg else -a_neg
    cf, _ = solve_closed_form(p, two_sided)
    disc = abs(cf - alpha) / max(abs(alpha), 1.0)
    if disc > REFERENCE_RTOL:
        raise Da3cError(
            f"closed form α = {cf!r} and vertex-set α = {alpha!r} disagree "
            f"(relative {disc:.3g} > {REFERENCE_RTOL}); please report this problem"
        )
    return ExactReference(
        alpha=alpha,
        force=alpha * p.d,
        closed_form_alpha=cf,
        n_vertices=int(V.shape[0]),
        n_facets=int(eq.shape[0]),
        discrepancy=disc,
        d=p.d,
        alpha_with=a_pos,
        alpha_against=a_neg,
    )


def _problem_data(problem: Any) -> tuple[str, DirectionalProblem, bool]:
    """(name, validated problem, two_sided) of a CapabilityProblem, a path or a built-in name."""
    from da3c_opt.problems import CapabilityProblem, load

    if not isinstance(problem, CapabilityProblem):
        problem = load(problem)
    x = problem.build()
    return problem.name, directional_problem(x.J, x.tau_max, x.direction, x.bias), x.two_sided


def solver_pairs(backends: Sequence[str] | None) -> list[tuple[str, str | None]]:
    """(backend, solver) pairs of the given backends (default: every registered one)."""
    names = available_backends() if backends is None else list(backends)
    out: list[tuple[str, str | None]] = []
    for b in names:
        be = get_backend(b)  # raises UnknownNameError for a bad name
        for s in be.solvers():
            out.append((b, s))
    return out


def _failure(exc: BaseException) -> str:
    if isinstance(exc, SolverError) and exc.status is not None:
        return f"{type(exc).__name__}: {exc} (status {exc.status})"
    return f"{type(exc).__name__}: {exc}"


def _row(
    key: tuple[str, str, str | None, float, float],
    status: str,
    repeats: int,
    timed: tuple[list[float], list[float]] | None = None,
    magnitude: float | None = None,
    err: float | None = None,
) -> ComparisonRow:
    """A :class:`ComparisonRow` from (problem, backend, solver, reference |F*| [N], tolerance),
    the status, the timed solves' (wall, reported) times [s] (None: the solver failed) and the
    magnitude [N] and error ‖F − F*‖ [N] of a valid force."""
    problem, backend, solver, reference, tol = key
    return ComparisonRow(
        problem=problem,
        backend=backend,
        solver=solver,
        median_time=None if timed is None else statistics.median(timed[0]),
        reported_time=None if timed is None else statistics.median(timed[1]),
        magnitude=magnitude,
        reference=reference,
        abs_error=err,
        rel_error=None if err is None else err / max(reference, 1e-300),
        tolerance=tol,
        status=status,
        repeats=repeats,
    )


def compare_on(
    name: str,
    p: DirectionalProblem,
    two_sided: bool,
    pairs: Iterable[tuple[str, str | None]],
    repeat: int,
    reference: ExactReference | None = None,
) -> list[ComparisonRow]:
    """Rows for one validated problem (see :func:`compare_solvers`)."""
    ref = reference if reference is not None else vertex_reference(p, two_sided)
    rows: list[ComparisonRow] = []
    for backend, solver in pairs:
        be = get_backend(backend)
        try:
            tol = float(be.tolerance(solver))
        except Exception:  # a backend without a tolerance for this solver
            tol = float("inf")
        times: list[float] = []
        reported: list[float] = []
        key = (name, backend, solver, ref.magnitude, tol)
        try:
            result = be.solve(p, solver, two_sided)  # warm-up: builds / compiles / caches
            for _ in range(repeat):
                t0 = time.perf_counter()
                result = be.solve(p, solver, two_sided)
                times.append(time.perf_counter() - t0)
                reported.append(float(result.solve_time))
        except Exception as exc:  # noqa: BLE001 - a failing solver is a row, never a crash
            rows.append(_row(key, _failure(exc), len(times)))
            continue
        force = np.asarray(result.force, dtype=float)
        if force.shape != ref.force.shape or not np.all(np.isfinite(force)):
            status = f"invalid force {force.tolist()!r} (status {result.status})"
            rows.append(_row(key, status, repeat, (times, reported)))
            continue
        err = ref.error_of(force)
        timed = (times, reported)
        rows.append(_row(key, str(result.status), repeat, timed, float(result.magnitude), err))
    return rows


def compare_solvers(
    problems: Iterable[Any] | None = None,
    repeat: int = 20,
    backends: Sequence[str] | None = None,
) -> list[ComparisonRow]:
    """Every registered backend and solver on every problem, against the exact answer.

    Args:
        problems: :class:`~da3c_opt.problems.CapabilityProblem` objects, file paths or built-in
            problem names (default: every built-in problem).
        repeat: timed solves per backend/solver and problem (>= 1), after one warm-up solve.
        backends: restrict to these backends (default: :func:`available_backends`).

    Returns:
        One :class:`ComparisonRow` per (problem, backend, solver), problems in the given order,
        backends in registry order.

    Raises:
        InvalidInputError: ``repeat`` < 1; UnknownNameError: an unknown backend or problem;
        ScenarioError: a malformed problem file. Solver failures do not raise: they are rows.
    """
    if isinstance(repeat, bool) or not isinstance(repeat, (int, np.integer)) or repeat < 1:
        raise InvalidInputError("repeat", "an integer >= 1", repeat)
    if problems is None:
        from da3c_opt.problems import builtin_problems

        problems = builtin_problems()
    pairs = solver_pairs(backends)
    rows: list[ComparisonRow] = []
    for problem in problems:
        name, p, two_sided = _problem_data(problem)
        rows.extend(compare_on(name, p, two_sided, pairs, int(repeat)))
    return rows


__all__ = [
    "REFERENCE_RTOL",
    "ComparisonRow",
    "ExactReference",
    "compare_on",
    "compare_solvers",
    "solver_pairs",
    "vertex_reference",
]
