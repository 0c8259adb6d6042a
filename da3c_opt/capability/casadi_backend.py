"""CasADi backend of the directional capability: ``qpsol``/``conic`` plugins and generated C.

Solvers: the CasADi QP plugins ``qrqp``, ``highs``, ``osqp``, ``daqp`` (those present in the
wheel) and ``qrqp_codegen`` — the same qrqp problem emitted as C by CasADi's code generator,
compiled once with the machine's C compiler (:func:`da3c_opt.symbolic.codegen.compile_function`,
cache ``$DA3C_CACHE``) and loaded with :func:`casadi.external`. Only qrqp generates
self-contained C, so it is the one generated solver.

The LP of ``eq:maximum_force`` (F = α d, ``eqn:dynamics_constraint``)

    max α   s.t.   tau_lo − b <= α g <= tau_hi − b,   α >= 0,        g = Jᵀ d  (n,)

is handed to the plugins in a reformulated, exactly equivalent form. The plain LP made qrqp fail
(zero Hessian: "Maximum number of iterations reached" at α = 0 on ~7 % of random problems; with a
Hessian but unscaled rows it still cycled between two active rows on ~3 %, see docs/solvers.md).
The reformulation:

1. **A priori scale.** Let k = argmax |g_i|. Joint k alone bounds α by
   U = (tau_hi_k − b_k)/g_k (g_k > 0) or (tau_lo_k − b_k)/g_k (g_k < 0), so α* <= U. We solve
   for β = α / U, hence 0 <= β* <= 1 (U = 1 when that ratio is 0: then α* = 0).
2. **Row equilibration.** Row i of the constraint is divided by |g_i| U (rows with g_i = 0 are
   always satisfied because the bias is feasible, and get infinite bounds). Every row of A is
   then 1 (signs moved into the bounds) — the standard unit-row-norm preconditioning, which
   makes qrqp's most-violated-constraint rule pick the binding joint directly. Rows whose
   bound exceeds ``ROW_CUTOFF`` = 4 in magnitude cannot be active (β* <= 1) and are dropped
   (infinite bounds), which keeps the data O(1) for osqp.
3. **Regularising Hessian, with zero error.** The objective is  −β + ½ ε β²  with ε = ½.
   On the feasible interval [0, β*] ⊂ [0, 1] this is strictly decreasing (its unconstrained
   minimiser is 1/ε = 2 > 1 >= β*), so the QP optimum is exactly the LP optimum β*: the
   regularisation changes nothing but gives qrqp's KKT system a non-singular Hessian.

Two-sided problems use two variables (β₊ along d, β₋ against d, each with its own scale U)
and block rows, H = ½ ε I₂: the QP separates, one solve gives both senses.

Every answer is checked against its own KKT conditions (stationarity, primal feasibility,
complementarity and multiplier signs, in the scaled units where bounds are O(1)) before it is
returned; a violation raises :class:`~da3c_opt.errors.SolverError`. This matters for the
generated code, which has no status output and silently returns garbage on failure. The
limiting joint is the row with the largest multiplier.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.capability.problem import DirectionalProblem
from da3c_opt.capability.registry import Backend, register_backend
from da3c_opt.capability.result import CapabilityResult
from da3c_opt.errors import CodegenError, SolverError
from da3c_opt.symbolic.codegen import compile_function, find_compiler

BACKEND = "casadi"

#: regularising Hessian weight ε; exact as long as 1/ε >= 1 >= β* (see module doc)
EPSILON = 0.5

#: scaled row bounds beyond ±ROW_CUTOFF are inactive (β* <= 1) and replaced by ±inf
ROW_CUTOFF = 4.0

#: candidate CasADi conic plugins, in order of preference
PLUGINS: tuple[str, ...] = ("qrqp", "highs", "osqp", "daqp")

#: plugin options (printing off; osqp with tight tolerances and polishing). Tests may edit.
PLUGIN_OPTIONS: dict[str, dict[str, Any]] = {
    "qrqp": {
        "print_iter": False,
        "print_header": False,
        "print_info": False,
        "error_on_fail": False,
    },
    "highs": {"error_on_fail": False, "highs": {"output_flag": False}},
    "osqp": {
        "error_on_fail": False,
        "osqp": {
            "verbose": False,
            "eps_abs": 1e-10,
            "eps_rel": 1e-10,
            "polish": True,
            "max_iter": 100_000,
        },
    },
    "daqp": {"error_on_fail": False},
}

#: KKT-certificate tolerance per solver (scaled units, bounds and β* in [0, 1])
KKT_TOL: dict[str, float] = {
    "qrqp": 1e-8,
    "qrqp_codegen": 1e-8,
    "highs": 1e-7,
    "osqp": 1e-6,
    "daqp": 1e-8,
}

#: worst relative force error against the closed form measured over 2200 problems (100 Panda
#: problems with gravity bias, 1000 random ones, each one- and two-sided; docs/solvers.md),
#: times ~10, rounded up
_TOLERANCE: dict[str, float] = {
    "qrqp": 1e-11,  # measured 2.1e-13
    "qrqp_codegen": 1e-11,  # 2.1e-13 (bit-identical to qrqp)
    "highs": 1e-12,  # 3.2e-16
    "osqp": 1e-8,  # 3.2e-16 with polishing; 1/2200 failed (caught by the KKT check)
    "daqp": 1e-11,  # 8.1e-14
}


def _plugin_available(plugin: str) -> bool:
    try:
        return bool(ca.has_conic(plugin))
    except Exception:  # pragma: no cover - depends on the wheel
        return False


_AVAILABLE: list[str | None] | None = None


def installed_solvers() -> list[str | None]:
    """Available solver names: the present plugins, plus ``qrqp_codegen`` with a C compiler."""
    global _AVAILABLE
    if _AVAILABLE is None:
        names: list[str | None] = []
        for p in PLUGINS:
            if _plugin_available(p):
                names.append(p)
                if p == "qrqp" and find_compiler() is not None:
                    names.append("qrqp_codegen")
        _AVAILABLE = names
    return list(_AVAILABLE)


def tolerance(solver: str | None) -> float:
    """Documented relative agreement of ``solver`` with the closed form."""
    return _TOLERANCE.get(str(solver), 1e-6)


@dataclass(frozen=True)
class CapabilityQP:
    """The cached QP for one (solver, n, two_sided).

    Attributes:
        solver: solver name (``qrqp_codegen`` for the generated one).
        n: joints; k: variables (1, or 2 when two-sided).
        H: (k, k), A: (k n, k) constant data (A is the block matrix of ones).
        function: CasADi Function (lba (k n,), uba (k n,)) -> (x (k,), lam_a (k n,), lam_x (k,));
            a compiled ``casadi.external`` for ``qrqp_codegen``.
    """

    solver: str
    n: int
    k: int
    H: FloatArray
    A: FloatArray
    function: Any


_CACHE: dict[tuple[str, int, bool], CapabilityQP] = {}


def build_qp(solver: str, n: int, two_sided: bool) -> CapabilityQP:
    """Build (once, then cached) the QP function for ``solver`` and n joints.

    Raises:
        SolverError: the plugin is missing; CodegenError: compiling the generated C failed.
    """
    key = (solver, int(n), bool(two_sided))
    if key in _CACHE:
        return _CACHE[key]
    plugin = "qrqp" if solver == "qrqp_codegen" else solver
    if solver not in installed_solvers():
        raise SolverError(
            f"casadi solver {solver!r} is not available (available: {installed_solvers()})",
            BACKEND,
            solver,
            "missing",
        )
    k = 2 if two_sided else 1
    A = np.zeros((k * n, k))
    for j in range(k):
        A[j * n : (j + 1) * n, j] = 1.0
    H = EPSILON * np.eye(k)
    a_sp = ca.DM(A).sparsity()
    h_sp = ca.DM(H).sparsity()
    tag = f"da3c_cap_{plugin}_n{n}_{'two' if two_sided else 'one'}"
    conic = ca.conic(f"{tag}_qp", plugin, {"h": h_sp, "a": a_sp}, PLUGIN_OPTIONS.get(plugin, {}))
    lba = ca.MX.sym("lba", k * n)
    uba = ca.MX.sym("uba", k * n)
    r = conic(
        h=ca.DM(H),
        g=-ca.DM.ones(k),
        a=ca.DM(A),
        lba=lba,
        uba=uba,
        lbx=ca.DM.zeros(k),
        ubx=ca.DM.inf(k),
    )
    fn = ca.Function(tag, [lba, uba], [r["x"], r["lam_a"], r["lam_x"]])
    if solver == "qrqp_codegen":
        try:
            fn = compile_function(fn, name=tag, fallback=False)
        except CodegenError:
            raise
        except Exception as exc:  # casadi raises RuntimeError on generation problems
            raise CodegenError(f"generating C for {tag} failed: {exc}") from None
    qp = CapabilityQP(solver=solver, n=int(n), k=k, H=H, A=A, function=fn)
    _CACHE[key] = qp
    return qp


@dataclass(frozen=True)
class ScaledData:
    """Bounds of the scaled, row-equilibrated problem (see module doc).

    Attributes:
        lba, uba: (k n,) row bounds on β; scales: (k,) U per sense (α = U β).
    """

    lba: FloatArray
    uba: FloatArray
    scales: FloatArray


def scaled_data(p: DirectionalProblem, two_sided: bool) -> ScaledData:
    """Steps 1–2 of the module doc for a validated problem."""
    lo = p.lo - p.bias  # (n,) <= 0
    hi = p.hi - p.bias  # (n,) >= 0
    lbs: list[FloatArray] = []
    ubs: list[FloatArray] = []
    scales: list[float] = []
    for s in (1.0, -1.0) if two_sided else (1.0,):
        gs = s * p.g
        ag = np.abs(gs)
        kk = int(np.argmax(ag))
        U = float((hi[kk] if gs[kk] > 0 else -lo[kk]) / ag[kk])
        if not U > 0.0:
            U = 1.0  # the widest joint is at its limit already: α* = 0
        zero = ag == 0.0
        den = np.where(zero, 1.0, ag * U)
        lb = np.where(gs > 0, lo, -hi) / den
        ub = np.where(gs > 0, hi, -lo) / den
        # β is confined to [0, β*] ⊂ [0, 1]: rows with ub > ROW_CUTOFF (or lb < −ROW_CUTOFF)
        # can never be active and are dropped (infinite bounds). Exact, and it keeps the data
        # O(1) for the first-order osqp (joints with tiny |g_i| otherwise give huge bounds).
        lbs.append(np.where(zero | (lb < -ROW_CUTOFF), -np.inf, lb))
        ubs.append(np.where(zero | (ub > ROW_CUTOFF), np.inf, ub))
        scales.append(U)
    return ScaledData(np.concatenate(lbs), np.concatenate(ubs), np.array(scales))


def kkt_violation(
    qp: CapabilityQP,
    x: FloatArray,
    lam_a: FloatArray,
    lam_x: FloatArray,
    lba: FloatArray,
    uba: FloatArray,
) -> float:
    """Largest violation of the QP's KKT conditions (CasADi sign convention: λ > 0 at an upper
    bound, λ < 0 at a lower bound; stationarity H x + g + Aᵀ λ_a + λ_x = 0)."""
    ax = qp.A @ x
    stat = np.abs(qp.H @ x - 1.0 + qp.A.T @ lam_a + lam_x)
    primal = np.concatenate([ax - uba, lba - ax, -x])
    with np.errstate(invalid="ignore"):
        comp_u = np.where(lam_a > 0, lam_a * (uba - ax), 0.0)
        comp_l = np.where(lam_a < 0, -lam_a * (ax - lba), 0.0)
    comp_x = np.abs(lam_x) * np.abs(x)
    sign_x = np.maximum(lam_x, 0.0)  # only the lower bound x >= 0 can be active
    parts = [stat, primal, comp_u, comp_l, comp_x, sign_x]
    viol = max(float(np.max(v, initial=0.0)) for v in parts)
    return viol if np.isfinite(viol) else float("inf")


def _dense(v: Any) -> FloatArray:
    dm = ca.DM(v)
    if dm.is_dense():
        return np.asarray(dm.nonzeros(), dtype=float)
    return np.asarray(dm.full(), dtype=float).reshape(-1)  # pragma: no cover


def solve(p: DirectionalProblem, solver: str | None, two_sided: bool) -> CapabilityResult:
    """Solve a validated problem with CasADi's ``solver`` (default ``qrqp``).

    Raises:
        SolverError: missing solver, a solver exception, a non-finite answer, or an answer that
            fails its KKT check.
    """
    name = solver or "qrqp"
    qp = build_qp(name, p.n, two_sided)
    data = scaled_data(p, two_sided)
    t0 = time.perf_counter()
    try:
        out = qp.function(data.lba, data.uba)
    except Exception as exc:  # casadi raises RuntimeError
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise SolverError(f"casadi/{name} failed: {msg}", BACKEND, name, "exception") from None
    dt = time.perf_counter() - t0
    x, lam_a, lam_x = (_dense(v) for v in out)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lam_a)) and np.all(np.isfinite(lam_x))):
        raise SolverError(f"casadi/{name} returned a non-finite answer", BACKEND, name, "nan")
    viol = kkt_violation(qp, x, lam_a, lam_x, data.lba, data.uba)
    if viol > KKT_TOL.get(name, 1e-6):
        raise SolverError(
            f"casadi/{name} answer fails its KKT check (violation {viol:.2e})",
            BACKEND,
            name,
            "kkt_violation",
        )
    alphas = np.maximum(x, 0.0) * data.scales  # (k,) [N] per sense
    # a tie of the two senses within the solver's tolerance goes to "along d", as in the
    # closed form (both answers are then correct; this keeps them reproducible)
    s = 1 if alphas.size == 2 and alphas[1] > alphas[0] * (1.0 + tolerance(name)) else 0
    n = p.n
    mult = np.abs(lam_a[s * n : (s + 1) * n])
    if np.any(mult > 0):
        joint = int(np.argmax(mult))
    else:  # pragma: no cover - KKT guarantees a positive multiplier since ∂f/∂β < 0
        joint = int(np.argmin(data.uba[s * n : (s + 1) * n]))
    alpha = alphas[s] if s == 0 else -alphas[s]
    return CapabilityResult.fast(alpha * p.d, float(abs(alpha)), joint, BACKEND, name, dt)


register_backend(
    Backend(
        name=BACKEND,
        solvers=installed_solvers,
        default_solver="qrqp",
        solve=solve,
        tolerance=tolerance,
    )
)
