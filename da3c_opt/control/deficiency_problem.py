"""Control deficiency as a standalone problem (Appendix A, ``sec:mu_modification``).

With limits L (the robot's force polytope P = {F : A F <= b}, or the box |F_j| <= F_kmax_j) and
the δ-eroded limits L_δ (``erode_polytope``; F_kmax − δ for the box):

    F̄ = F                              if F ∈ L_δ
        (F + µ Π_{L_δ}(F)) / (1 + µ)    otherwise,
    applied = Π_L(F̄),   ΔF = applied − F        (the deficiency broadcast to the team).

Each Π is the Euclidean projection QP  min ½‖y − x‖²  s.t.  A y <= b. :func:`deficiency` solves it
with

- ``exact``: the box in closed form (``mu_modification_box``, the controller's path); polytopes by
  active-set enumeration (``saturation``'s exact code; for m > 3 the same enumeration over sets of
  up to m rows — exact, but exponential in m);
- ``cvxpy``: one parameterised (DPP) QP per (solver, p, m), every installed QP solver;
- ``casadi``: ``qpsol``/``conic`` plugins (qrqp, osqp, daqp, highs, proxqp, qpoases where present)
  and ``qrqp_codegen``, the qrqp problem as generated C compiled once and cached
  (:func:`da3c_opt.symbolic.codegen.compile_function`).

Every solver answer is certified by its KKT conditions (:func:`kkt_residual`, multipliers from a
non-negative least-squares fit, independent of the solver's own duals) before it is returned,
and pulled exactly inside L as the controller's path is (``A F <= b − 1e-12 · max b``).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_vector
from da3c_opt.control.saturation import (
    _check_limits,
    _erode,
    _project,
    _project_enum_set,
    _pull_inside,
    _safe,
    check_polytope,
    mu_modification_box,
)
from da3c_opt.errors import InvalidInputError, SolverError, UnknownNameError

#: deficiency backends
BACKENDS = ("exact", "cvxpy", "casadi")
#: QP-capable cvxpy solvers tried, in order of preference (intersected with the installed ones).
#: Left out: PROXQP (cvxpy 1.9's interface raises "update(): incompatible function arguments"
#: on the re-solve of a parameterised problem here).
CVXPY_QP_SOLVERS = ("CLARABEL", "OSQP", "DAQP", "HIGHS", "SCS", "ECOS", "CVXOPT", "PIQP")
CVXPY_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12},
    "OSQP": {"eps_abs": 1e-11, "eps_rel": 1e-11, "max_iter": 200_000, "polishing": True},
    "SCS": {"eps_abs": 1e-11, "eps_rel": 1e-11, "max_iters": 200_000},
    "PROXQP": {"eps_abs": 1e-11, "eps_rel": 0.0},
    "ECOS": {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},
    "CVXOPT": {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},
}
#: CasADi conic plugins tried (those in the wheel), and ``qrqp_codegen``. Left out: proxqp
#: (answers failing their KKT check by 0.2 on 2-D and 3-D projections here, default options).
CASADI_PLUGINS = ("qrqp", "osqp", "daqp", "highs", "qpoases")
CASADI_OPTIONS: dict[str, dict[str, Any]] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {
        "osqp": {
            "verbose": False,
            "eps_abs": 1e-11,
            "eps_rel": 1e-11,
            "polish": True,
            "max_iter": 200_000,
        }
    },
    "highs": {"highs": {"output_flag": False}},
    "qpoases": {"printLevel": "none"},
}
#: accepted KKT residual of a solver answer, relative to the problem scale
KKT_TOL = 1e-6
#: documented agreement of the applied force with the exact one, relative to the problem scale
#: (worst measured on the random 2-, 3- and 6-D cases of the tests, times ~10; default 1e-8)
TOLERANCE: dict[str, float] = {"HIGHS": 1e-5, "highs": 1e-5, "ECOS": 1e-5, "CVXOPT": 1e-4}


def tolerance(solver: str | None) -> float:
    """Relative agreement of ``solver``'s applied force with the exact answer."""
    return TOLERANCE.get(str(solver), 1e-8)


@dataclass(frozen=True)
class DeficiencyResult:
    """µ-modified force, applied force and deficiency of one command (Appendix A).

    Attributes:
        F_bar: (f,) µ-modified force F̄ [N]; F_applied: (f,) inside the limits [N];
        deficiency: (f,) ΔF = F_applied − F [N] (exactly zero inside the eroded limits);
        saturated: ΔF ≠ 0; backend, solver; solve_time [s] (both projections);
        kkt: largest relative KKT residual of the projections solved (0 when none was needed).
    """

    F_bar: FloatArray
    F_applied: FloatArray
    deficiency: FloatArray
    saturated: bool
    backend: str
    solver: str | None
    solve_time: float
    kkt: float


def kkt_residual(A: FloatArray, b: FloatArray, x: FloatArray, y: FloatArray) -> float:
    """Relative KKT residual of y as the projection of x onto {A y <= b}.

    Multipliers λ >= 0 of the rows active at y (within 1e-7 of the scale) are fitted by
    non-negative least squares to x − y = Aᵀ λ; the residual is the largest of the
    stationarity error, the primal violation and the complementarity, over 1 + ‖x‖∞ + ‖b‖∞.
    """
    from scipy.optimize import nnls

    scale = 1.0 + float(np.abs(x).max()) + float(np.abs(b).max())
    slack = b - A @ y
    act = slack <= 1e-7 * scale
    r = x - y
    if act.any():
        lam, res = nnls(A[act].T, r)
        comp = float(np.max(np.abs(lam * slack[act]), initial=0.0))
    else:
        res, comp = float(np.linalg.norm(r)), 0.0
    primal = float(max(0.0, -slack.min()))
    return max(float(res), primal, comp) / scale


# ------------------------------------------------------------------------- projections
Projector = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


def _exact_projector(A: FloatArray, b: FloatArray, x: FloatArray) -> FloatArray:
    if A.shape[1] <= 3:
        return _project(A, b, x)  # the controller's exact path
    if (A @ x <= b).all():
        return x
    tol = 1e-10 * (1.0 + float(np.abs(b).max())) + 1e-12 * float(np.abs(A).max() * np.abs(x).max())
    y, _ = _project_enum_set(A, b, x, tol)
    return _inside(A, b, y)


def _inside(A: FloatArray, b: FloatArray, y: FloatArray) -> FloatArray:
    Ay = A @ y
    if (Ay > b).any():
        return _pull_inside(
            A, b, y, float(np.min(np.where(Ay > b, b / np.where(Ay > b, Ay, 1.0), 1.0)))
        )
    return y


_CVXPY: dict[tuple[str, int, int], Any] = {}


def cvxpy_solvers() -> list[str]:
    """Installed cvxpy solvers that accept the projection QP."""
    import cvxpy as cp

    inst = set(cp.installed_solvers())
    return [s for s in CVXPY_QP_SOLVERS if s in inst]


def _cvxpy_projector(solver: str) -> Projector:
    import cvxpy as cp

    def project(A: FloatArray, b: FloatArray, x: FloatArray) -> FloatArray:
        p, m = A.shape
        key = (solver, p, m)
        if key not in _CVXPY:
            y = cp.Variable(m)
            pa, pb, px = cp.Parameter((p, m)), cp.Parameter(p), cp.Parameter(m)
            prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(y - px)), [pa @ y <= pb])
            _CVXPY[key] = (prob, y, pa, pb, px)
        prob, y, pa, pb, px = _CVXPY[key]
        s = max(1.0, float(np.abs(b).max()), float(np.abs(x).max()))
        pa.value, pb.value, px.value = A, b / s, x / s
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=solver, **CVXPY_OPTIONS.get(solver, {}))
        except Exception as exc:  # cvxpy's SolverError and interface errors
            raise SolverError(f"cvxpy/{solver} failed: {exc}", "cvxpy", solver, "error") from None
        if prob.status not in ("optimal",) or y.value is None:
            raise SolverError(
                f"cvxpy/{solver} returned {prob.status!r}", "cvxpy", solver, prob.status
            )
        return np.asarray(y.value, dtype=float) * s

    return project


_CASADI: dict[tuple[str, int, int], Any] = {}


def casadi_solvers() -> list[str]:
    """CasADi conic plugins present in the wheel, plus ``qrqp_codegen`` with a C compiler."""
    import casadi as ca

    from da3c_opt.symbolic.codegen import find_compiler

    out = []
    for p in CASADI_PLUGINS:
        try:
            ok = bool(ca.has_conic(p))
        except Exception:  # pragma: no cover - depends on the wheel
            ok = False
        if ok:
            out.append(p)
            if p == "qrqp" and find_compiler() is not None:
                out.append("qrqp_codegen")
    return out


def _casadi_function(solver: str, p: int, m: int) -> Any:
    import casadi as ca

    key = (solver, p, m)
    if key in _CASADI:
        return _CASADI[key]
    plugin = "qrqp" if solver == "qrqp_codegen" else solver
    A = ca.MX.sym("A", p, m)
    b = ca.MX.sym("b", p)
    x = ca.MX.sym("x", m)
    sp = {"h": ca.Sparsity.dense(m, m), "a": ca.Sparsity.dense(p, m)}
    opts = dict(CASADI_OPTIONS.get(plugin, {}))
    opts["error_on_fail"] = False
    tag = f"da3c_defic_{plugin}_p{p}_m{m}"
    qp = ca.conic(f"{tag}_qp", plugin, sp, opts)
    r = qp(h=ca.DM.eye(m), g=-x, a=A, lba=-ca.DM.inf(p), uba=b)
    fn = ca.Function(tag, [A, b, x], [r["x"]])
    if solver == "qrqp_codegen":
        from da3c_opt.symbolic.codegen import compile_function

        fn = compile_function(fn, name=tag, fallback=False)
    _CASADI[key] = fn
    return fn


def _casadi_projector(solver: str) -> Projector:
    def project(A: FloatArray, b: FloatArray, x: FloatArray) -> FloatArray:
        fn = _casadi_function(solver, *A.shape)
        s = max(1.0, float(np.abs(b).max()), float(np.abs(x).max()))
        try:
            y = np.asarray(fn(A, b / s, x / s), dtype=float).reshape(-1)
        except Exception as exc:  # casadi raises RuntimeError
            raise SolverError(f"casadi/{solver} failed: {exc}", "casadi", solver, "error") from None
        if not np.all(np.isfinite(y)):
            raise SolverError(f"casadi/{solver} returned a non-finite answer", "casadi", solver)
        return y * s

    return project


def _projector(backend: str, solver: str | None) -> tuple[Projector, str | None]:
    if backend == "exact":
        if solver is not None:
            raise InvalidInputError("solver", "no solver for the exact backend", solver)
        return _exact_projector, None
    if backend == "cvxpy":
        name = (solver or "CLARABEL").upper()
        if name not in cvxpy_solvers():
            raise UnknownNameError("solver", name, cvxpy_solvers())
        return _cvxpy_projector(name), name
    name = solver or "qrqp"
    if name not in casadi_solvers():
        raise UnknownNameError("solver", name, casadi_solvers())
    return _casadi_projector(name), name


# ---------------------------------------------------------------------------- the problem
def _limits(limits: Any, f: int) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """(A, b, F_max or None) from a polytope, an (A, b) pair or a box F_max (f,)."""
    if hasattr(limits, "A") and hasattr(limits, "b"):
        A, b = check_polytope(limits.A, limits.b, f)
        return A, b, None
    if isinstance(limits, tuple) and len(limits) == 2:
        A, b = check_polytope(limits[0], limits[1], f)
        return A, b, None
    Fm = as_vector(limits, "limits", f)
    if np.any(Fm <= 0.0):
        raise InvalidInputError(
            "limits", "a box with strictly positive half-widths F_max [N]", limits
        )
    return np.vstack([np.eye(f), -np.eye(f)]), np.concatenate([Fm, Fm]), Fm


def deficiency(
    F: Any,
    limits: Any,
    delta: Any,
    mu: float,
    backend: str = "exact",
    solver: str | None = None,
) -> DeficiencyResult:
    """µ-modification and control deficiency of command F against ``limits`` (module doc).

    Args:
        F: (f,) nominal control input F_k [N].
        limits: a force polytope (``ForcePolytope`` / ``Polytope``, origin strictly inside), an
            ``(A, b)`` pair, or a box F_kmax (f,) [N].
        delta: (f,) safety margin δ [N] (box: 0 < δ < F_kmax).
        mu: µ > 0.
        backend: ``"exact"`` (default), ``"cvxpy"``, ``"casadi"``; solver: within the backend.

    Raises:
        InvalidInputError, UnknownNameError, SolverError (a failed solve or a KKT violation).
    """
    if backend not in BACKENDS:
        raise UnknownNameError("backend", str(backend), list(BACKENDS))
    Fv = as_vector(F, "F")
    f = Fv.shape[0]
    A, b, Fm = _limits(limits, f)
    m = as_positive_scalar(mu, "mu")
    project, used = _projector(backend, solver)
    t0 = time.perf_counter()
    if Fm is not None:
        _check_limits(Fv, Fm, delta)
        if backend == "exact":
            r = mu_modification_box(Fv, Fm, delta, m)
            dt = time.perf_counter() - t0
            return DeficiencyResult(
                r.F_bar, r.F_applied, r.deficiency, r.saturated, backend, None, dt, 0.0
            )
    dv = as_vector(delta, "delta", f)
    if np.any(dv <= 0.0):
        raise InvalidInputError("delta", "delta > 0 on every axis", delta)
    bd = _erode(A, b, dv)
    if (A @ Fv <= bd).all():
        z = np.zeros(f)
        return DeficiencyResult(Fv, Fv, z, False, backend, used, time.perf_counter() - t0, 0.0)
    kkt = 0.0
    y1 = project(A, bd, Fv)
    if backend != "exact":
        kkt = _certify(A, bd, Fv, y1, backend, used)
    F_bar = (Fv + m * y1) / (1.0 + m)
    bs = _safe(b)
    y2 = project(A, bs, F_bar)
    if backend != "exact":
        kkt = max(kkt, _certify(A, bs, F_bar, y2, backend, used))
        y2 = _inside(A, bs, y2)
    dt = time.perf_counter() - t0
    dF = y2 - Fv
    return DeficiencyResult(F_bar, y2, dF, bool((dF != 0.0).any()), backend, used, dt, kkt)


def _certify(
    A: FloatArray, b: FloatArray, x: FloatArray, y: FloatArray, backend: str, solver: str | None
) -> float:
    k = kkt_residual(A, b, x, y)
    if not k <= KKT_TOL:
        raise SolverError(
            f"{backend}/{solver} projection fails its KKT check (residual {k:.1e})",
            backend,
            solver,
            "kkt_violation",
        )
    return k


def available_deficiency_solvers() -> list[tuple[str, str | None]]:
    """Every (backend, solver) pair installed here, the exact one first."""
    pairs: list[tuple[str, str | None]] = [("exact", None)]
    pairs += [("cvxpy", s) for s in cvxpy_solvers()]
    pairs += [("casadi", s) for s in casadi_solvers()]
    return pairs


__all__ = [
    "BACKENDS",
    "DeficiencyResult",
    "available_deficiency_solvers",
    "casadi_solvers",
    "cvxpy_solvers",
    "deficiency",
    "kkt_residual",
    "tolerance",
]
