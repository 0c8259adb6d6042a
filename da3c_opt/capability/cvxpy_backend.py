"""CVXPY backend of the directional capability: one parameterized (DPP) LP, every installed solver.

The LP of ``eq:maximum_force`` (``eqn:dynamics_constraint`` with F = α d, see
:class:`~da3c_opt.capability.problem.DirectionalProblem`) is

    max α   s.t.   tau_lo − b <= α g <= tau_hi − b,   α >= 0,        g = Jᵀ d  (n,).

It is built once per (solver, n, two_sided) with :class:`cvxpy.Parameter` s for the data and cached;
each query only assigns new parameter values and re-solves, so the canonicalisation cost is
paid once (DPP). The Jacobian enters only through g = Jᵀ d, so the task dimension m does not
change the problem's shape and is not part of the cache key.

Scaling (no change of the solution): the parameters are ĝ = g / ‖g‖∞ and the bounds divided by
c = max_i max(tau_hi_i − b_i, b_i − tau_lo_i), so the scaled variable α' = α ‖g‖∞ / c lies in
[0, 1] (the joint with |ĝ_k| = 1 alone bounds it by 1). This keeps the first-order solvers
(OSQP, SCS) on well-scaled data; their absolute tolerances then act as relative ones.

Two-sided problems use two non-negative variables α₊ (along d) and α₋ (against d) with
max α₊ + α₋: the problem separates, so one solve gives both senses and the larger is returned.

The limiting joint is read from the solver's duals (the joint whose torque-limit constraint
carries the largest multiplier), not recomputed from the closed form.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

from da3c_opt.capability.problem import DirectionalProblem
from da3c_opt.capability.registry import Backend, register_backend
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.errors import SolverError

BACKEND = "cvxpy"

#: solvers cvxpy can hand an LP to, in order of preference (intersected with the installed ones).
#: Left out on purpose: the mixed-integer-only GLPK_MI / ECOS_BB, and PROXQP, which on this LP
#: (zero Hessian) reported "optimal" with up to 50 % error in 80 of 400 random problems.
LP_SOLVERS: tuple[str, ...] = (
    "CLARABEL",
    "HIGHS",
    "OSQP",
    "SCS",
    "GLPK",
    "CVXOPT",
    "ECOS",
    "SCIPY",
    "PIQP",
    "DAQP",
    "QOCO",
    "MOSEK",
    "GUROBI",
    "CPLEX",
    "XPRESS",
    "COPT",
)

#: options passed to each solver. First-order solvers get tight tolerances (the scaled LP has
#: α' in [0, 1], so absolute tolerances are relative ones). Tests may edit this dict.
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "OSQP": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200_000, "polishing": True},
    "SCS": {"eps_abs": 1e-11, "eps_rel": 1e-11, "max_iters": 200_000},
    "CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "CVXOPT": {"abstol": 1e-9, "reltol": 1e-9, "feastol": 1e-9},
    "ECOS": {"abstol": 1e-9, "reltol": 1e-9, "feastol": 1e-9},  # 1e-10: "optimal_inaccurate"
}

#: worst relative force error against the closed form measured over 2200 problems (100 Panda
#: problems with gravity bias and 1000 random ones, m in {2, 3, 6}, n in m..9, each one- and
#: two-sided; see docs/solvers.md), times a safety factor of about 10, rounded up.
_TOLERANCE: dict[str, float] = {
    "CLARABEL": 1e-7,  # measured 7.2e-9
    "HIGHS": 1e-12,  # 4.6e-16 (simplex: an exact vertex)
    "OSQP": 1e-8,  # 1.0e-15 with solution polishing; 1e-8 in case polishing fails
    "SCS": 1e-8,  # 7.1e-10
    "GLPK": 1e-12,  # 3.9e-16
    "CVXOPT": 1e-6,  # 1.4e-7
    "ECOS": 1e-6,  # 5.6e-8
    "SCIPY": 1e-12,  # 3.9e-16 (HiGHS through scipy.optimize.linprog)
    "DAQP": 2e-7,  # 1.7e-8
}
#: for installed solvers whose agreement has not been measured here
DEFAULT_TOLERANCE = 1e-6

#: accepted violation of the scaled constraints (bounds are O(1)) before a result is rejected
_FEAS_TOL = 1e-6


_INSTALLED: list[str | None] | None = None


def installed_lp_solvers() -> list[str | None]:
    """The LP-capable cvxpy solvers installed here, CLARABEL first when present.

    Computed once (``cp.installed_solvers()`` probes imports and costs ~2 ms).
    """
    global _INSTALLED
    if _INSTALLED is None:
        inst = set(cp.installed_solvers())
        _INSTALLED = [s for s in LP_SOLVERS if s in inst]
    return list(_INSTALLED)


def tolerance(solver: str | None) -> float:
    """Documented relative agreement of ``solver`` with the closed form."""
    return _TOLERANCE.get(str(solver).upper(), DEFAULT_TOLERANCE)


@dataclass(frozen=True)
class ParametricLP:
    """The cached parameterized LP for one (solver, n, two_sided).

    Attributes:
        problem: the :class:`cvxpy.Problem` (DPP).
        g: Parameter (n,) — scaled Jᵀ d.
        lb, ub: Parameters (n,) — scaled torque bounds minus bias.
        alphas: one variable per sense (along d, and against d when two-sided).
        upper, lower: per sense, the constraints α ĝ <= ub and α ĝ >= lb (duals give the joint).
    """

    problem: Any
    g: Any
    lb: Any
    ub: Any
    alphas: tuple[Any, ...]
    upper: tuple[Any, ...]
    lower: tuple[Any, ...]


_CACHE: dict[tuple[str, int, bool], ParametricLP] = {}


def build_problem(n: int, two_sided: bool, solver: str = "CLARABEL") -> ParametricLP:
    """The parameterized LP for n joints (cached; built on first use).

    One problem per solver: cvxpy keeps one compiled solving chain per problem, so sharing a
    problem between solvers would recompile the chain whenever the solver changes.
    """
    key = (str(solver), int(n), bool(two_sided))
    if key in _CACHE:
        return _CACHE[key]
    g = cp.Parameter(n, name="g")
    lb = cp.Parameter(n, name="lb")
    ub = cp.Parameter(n, name="ub")
    signs = (1.0, -1.0) if two_sided else (1.0,)
    alphas = tuple(cp.Variable(nonneg=True, name=f"alpha{i}") for i in range(len(signs)))
    upper = tuple(s * a * g <= ub for s, a in zip(signs, alphas, strict=True))
    lower = tuple(s * a * g >= lb for s, a in zip(signs, alphas, strict=True))
    prob = cp.Problem(cp.Maximize(cp.sum(cp.hstack(alphas))), [*upper, *lower])
    if not prob.is_dpp():  # pragma: no cover - a programming error
        raise SolverError("the capability LP is not DPP", BACKEND, None, "not_dpp")
    lp = ParametricLP(prob, g, lb, ub, alphas, upper, lower)
    _CACHE[key] = lp
    return lp


def _dual(c: Any, n: int) -> np.ndarray:
    v = c.dual_value
    if v is None:
        return np.zeros(n)
    arr = np.abs(np.asarray(v, dtype=float).reshape(-1))
    return arr if arr.shape == (n,) and np.all(np.isfinite(arr)) else np.zeros(n)


def solve(p: DirectionalProblem, solver: str | None, two_sided: bool) -> CapabilityResult:
    """Solve a validated problem with cvxpy's ``solver`` (default CLARABEL).

    Raises:
        SolverError: unknown/missing solver, a non-optimal status, a non-finite or infeasible
            answer.
    """
    name = (solver or "CLARABEL").upper()
    if name not in installed_lp_solvers():
        raise SolverError(
            f"cvxpy solver {name!r} is not installed (installed LP solvers: "
            f"{installed_lp_solvers()})",
            BACKEND,
            name,
            "missing",
        )
    n = p.n
    lp = build_problem(n, two_sided, name)
    lo = p.lo - p.bias  # (n,) <= 0
    hi = p.hi - p.bias  # (n,) >= 0
    gs = float(np.max(np.abs(p.g)))
    c = float(max(np.max(hi), np.max(-lo)))
    lp.g.value = p.g / gs
    lp.lb.value = lo / c
    lp.ub.value = hi / c
    opts = SOLVER_OPTIONS.get(name, {})
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lp.problem.solve(solver=name, **opts)
    except Exception as exc:  # cp.error.SolverError, and interface errors of some solvers
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SolverError(f"cvxpy/{name} failed: {msg}", BACKEND, name, "solver_error") from None
    dt = time.perf_counter() - t0
    status = lp.problem.status
    if status != cp.OPTIMAL:
        raise SolverError(f"cvxpy/{name} returned status {status!r}", BACKEND, name, status)
    vals = np.array([np.nan if a.value is None else float(a.value) for a in lp.alphas])
    if not np.all(np.isfinite(vals)):
        raise SolverError(f"cvxpy/{name} returned no finite solution", BACKEND, name, status)
    vals = np.maximum(vals, 0.0)  # α' >= 0 up to solver round-off
    # sense: 0 along d, 1 against d; a tie within the solver's tolerance goes to "along d",
    # as in the closed form (both answers are then correct, this keeps them reproducible)
    k = 1 if vals.size == 2 and vals[1] > vals[0] * (1.0 + tolerance(name)) else 0
    sign = 1.0 if k == 0 else -1.0
    tau_s = sign * vals[k] * (p.g / gs)
    viol = float(max(np.max(tau_s - hi / c), np.max(lo / c - tau_s), 0.0))
    if viol > _FEAS_TOL:
        raise SolverError(
            f"cvxpy/{name} answer violates the torque limits by {viol:.2e} (scaled)",
            BACKEND,
            name,
            "infeasible_answer",
        )
    mult = _dual(lp.upper[k], n) + _dual(lp.lower[k], n)
    if np.any(mult > 0):
        joint = int(np.argmax(mult))
    else:  # no duals: the joint with the smallest torque slack at the answer
        joint = int(np.argmin(np.minimum(hi / c - tau_s, tau_s - lo / c)))
    alpha = sign * vals[k] * c / gs
    return CapabilityResult.fast(alpha * p.d, float(abs(alpha)), joint, BACKEND, name, dt)


register_backend(
    Backend(
        name=BACKEND,
        solvers=installed_lp_solvers,
        default_solver="CLARABEL",
        solve=solve,
        tolerance=tolerance,
    )
)
