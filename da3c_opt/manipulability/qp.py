"""Null-space force-manipulability tracking as a QP with joint position and velocity limits.

The velocity law ``eqn:null_space_geometry_tracking`` ignores joint limits (the paper names them
as its open challenge). Here the same objective is a QP in the joint velocity q̇ (n,) [rad/s]:

    min_q̇   ‖𝒥 q̇ − K_M v‖² + w_d ‖q̇‖²              (ellipsoid tracking + damping)
    s.t.    J q̇ = ẋ                                 (primary task, equality)
            lb <= q̇ <= ub                           (joint limits over one step)

with 𝒥, v the force-manipulability Jacobian and the Mandel error of Log_{M^f}(M_t) in the chosen
metric (:mod:`da3c_opt.manipulability.tracking`), and the box

    lb = max(−v_max, (q_lower + margin − q) / dt),   ub = min(v_max, (q_upper − margin − q) / dt)

so that q + q̇ dt stays inside [q_lower + margin, q_upper − margin]. A joint already inside the
margin band may not move further toward its limit but is not pushed out (its bound is 0); a joint
beyond its hard limit is driven back in at up to v_max. The box always contains q̇ = 0 for joints
within their limits, so the relaxed problem below is always feasible.

If the equality makes the problem infeasible (the limits do not allow the task velocity), the
primary task becomes a dominant weight ``task_weight`` ‖J q̇ − ẋ‖² (status ``"task_relaxed"``).

Unbounded limits (±inf) are replaced by ±1e6 rad/s inside the solver interface (far beyond any
joint) so every solver sees finite data.

Solvers (all behind :data:`QP_SOLVERS`): ``daqp`` (dense active set, default: fastest and exact
here, see ``docs/manipulability.md``), ``proxsuite`` (dense proxqp), ``clarabel`` (interior point,
direct Python API), ``osqp`` (ADMM), ``cvxpy`` (CLARABEL through CVXPY, problem built per call),
``qrqp`` (CasADi, interpreted) and ``qrqp_codegen`` (CasADi qrqp as generated C through
:func:`da3c_opt.symbolic.codegen.compile_function`). Optional solvers are imported lazily;
:func:`available_qp_solvers` lists the importable ones.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar, as_spd, as_vector
from da3c_opt.errors import InvalidInputError, SolverError, UnknownNameError
from da3c_opt.manipulability.tracking import (
    METRICS,
    WFME_DAMPING,
    _check_robot,
    _check_scale,
    _tracking_terms,
    gain_vector,
)
from da3c_opt.robots.model import RobotModel

BIG = 1e6  # [rad/s] stand-in for an unbounded limit inside the solver interface
DEFAULT_SOLVER = "daqp"  # fastest measured (docs/manipulability.md); fallbacks below
FALLBACK_SOLVERS = ("daqp", "clarabel", "proxsuite", "osqp")


def default_qp_solver() -> str:
    """The first importable of :data:`FALLBACK_SOLVERS` (daqp when installed)."""
    for s in FALLBACK_SOLVERS:
        if importlib.util.find_spec(QP_SOLVERS[s][0]) is not None:
            return s
    raise SolverError("no QP solver installed (pip install daqp)", backend="qp")


@dataclass(frozen=True)
class QPData:
    """min ½ xᵀ P x + cᵀ x  s.t.  A_eq x = b_eq,  lb <= x <= ub  (dense).

    Attributes:
        P: (n, n) SPD Hessian; c: (n,) linear cost; A_eq: (m, n); b_eq: (m,); lb, ub: (n,)
        finite bounds.
    """

    P: FloatArray
    c: FloatArray
    A_eq: FloatArray
    b_eq: FloatArray
    lb: FloatArray
    ub: FloatArray


@dataclass(frozen=True)
class QPSolution:
    """Raw solver output: x (n,), status (``"optimal"`` or the solver's failure), solve_time [s]."""

    x: FloatArray | None
    status: str
    solver: str
    solve_time: float


# ---------------------------------------------------------------------------------- solvers
def _solve_daqp(d: QPData) -> QPSolution:
    import daqp

    n, m = d.P.shape[0], d.A_eq.shape[0]
    A = np.ascontiguousarray(d.A_eq)
    bu = np.concatenate([d.ub, d.b_eq])
    bl = np.concatenate([d.lb, d.b_eq])
    sense = np.concatenate([np.zeros(n, dtype=np.int32), np.full(m, 5, dtype=np.int32)])
    t0 = time.perf_counter()
    x, _, flag, _ = daqp.solve(np.ascontiguousarray(d.P), d.c, A, bu, bl, sense)
    dt = time.perf_counter() - t0
    ok = flag >= 1
    return QPSolution(
        np.asarray(x, dtype=float) if ok else None,
        "optimal" if ok else f"exitflag {flag}",
        "daqp",
        dt,
    )


def _solve_proxsuite(d: QPData) -> QPSolution:
    import proxsuite

    n = d.P.shape[0]
    t0 = time.perf_counter()
    res = proxsuite.proxqp.dense.solve(
        d.P, d.c, d.A_eq, d.b_eq, np.eye(n), d.lb, d.ub, eps_abs=1e-9, eps_rel=0.0
    )
    dt = time.perf_counter() - t0
    st = str(res.info.status)
    ok = st.endswith("PROXQP_SOLVED")
    return QPSolution(
        np.array(res.x, dtype=float) if ok else None, "optimal" if ok else st, "proxsuite", dt
    )


def _solve_clarabel(d: QPData) -> QPSolution:
    import clarabel
    from scipy import sparse

    n, m = d.P.shape[0], d.A_eq.shape[0]
    P = sparse.csc_matrix(np.triu(d.P))
    A = sparse.csc_matrix(np.vstack([d.A_eq, np.eye(n), -np.eye(n)]))
    b = np.concatenate([d.b_eq, d.ub, -d.lb])
    cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(2 * n)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    t0 = time.perf_counter()
    sol = clarabel.DefaultSolver(P, d.c, A, b, cones, settings).solve()
    dt = time.perf_counter() - t0
    st = str(sol.status)
    ok = st in ("Solved", "AlmostSolved")
    return QPSolution(
        np.array(sol.x, dtype=float) if ok else None, "optimal" if ok else st, "clarabel", dt
    )


def _solve_osqp(d: QPData) -> QPSolution:
    import osqp
    from scipy import sparse

    n = d.P.shape[0]
    P = sparse.csc_matrix(np.triu(d.P))
    A = sparse.csc_matrix(np.vstack([d.A_eq, np.eye(n)]))
    lo = np.concatenate([d.b_eq, d.lb])
    hi = np.concatenate([d.b_eq, d.ub])
    t0 = time.perf_counter()
    prob = osqp.OSQP()
    prob.setup(
        P, d.c, A, lo, hi, verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=20000
    )
    res = prob.solve(raise_error=False)
    dt = time.perf_counter() - t0
    st = str(res.info.status)
    ok = st.lower().startswith("solved")
    return QPSolution(
        np.array(res.x, dtype=float) if ok else None, "optimal" if ok else st, "osqp", dt
    )


def _solve_cvxpy(d: QPData) -> QPSolution:
    import cvxpy as cp

    n = d.P.shape[0]
    x = cp.Variable(n)
    L = np.linalg.cholesky(d.P)
    obj = 0.5 * cp.sum_squares(L.T @ x) + d.c @ x
    prob = cp.Problem(cp.Minimize(obj), [d.A_eq @ x == d.b_eq, x >= d.lb, x <= d.ub])
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return QPSolution(None, f"cvxpy: {exc}", "cvxpy", time.perf_counter() - t0)
    dt = time.perf_counter() - t0
    ok = prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and x.value is not None
    return QPSolution(
        np.array(x.value, dtype=float) if ok else None,
        "optimal" if ok else str(prob.status),
        "cvxpy",
        dt,
    )


@cache
def _qrqp_function(n: int, m: int, generated: bool) -> Any:
    import casadi as ca

    opts = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
    f = ca.conic(
        f"da3c_track_qrqp_{n}_{m}",
        "qrqp",
        {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
        opts,
    )
    if generated:
        from da3c_opt.symbolic.codegen import compile_function

        return compile_function(f)
    return f


def _solve_qrqp_impl(d: QPData, generated: bool) -> QPSolution:
    n, m = d.P.shape[0], d.A_eq.shape[0]
    name = "qrqp_codegen" if generated else "qrqp"
    f = _qrqp_function(n, m, generated)
    t0 = time.perf_counter()
    try:
        out = f(h=d.P, g=d.c, a=d.A_eq, lba=d.b_eq, uba=d.b_eq, lbx=d.lb, ubx=d.ub)
    except RuntimeError as exc:
        return QPSolution(None, f"qrqp: {exc}", name, time.perf_counter() - t0)
    dt = time.perf_counter() - t0
    x = np.array(out["x"], dtype=float).ravel()
    ok = bool(np.all(np.isfinite(x)))
    if not generated:
        ok = ok and bool(f.stats().get("success", False))
    return QPSolution(x if ok else None, "optimal" if ok else "qrqp failed", name, dt)


QP_SOLVERS: dict[str, tuple[str, Callable[[QPData], QPSolution]]] = {
    "daqp": ("daqp", _solve_daqp),
    "proxsuite": ("proxsuite", _solve_proxsuite),
    "clarabel": ("clarabel", _solve_clarabel),
    "osqp": ("osqp", _solve_osqp),
    "cvxpy": ("cvxpy", _solve_cvxpy),
    "qrqp": ("casadi", lambda d: _solve_qrqp_impl(d, False)),
    "qrqp_codegen": ("casadi", lambda d: _solve_qrqp_impl(d, True)),
}


def available_qp_solvers() -> list[str]:
    """Names of the QP solvers whose Python package is importable here."""
    return [k for k, (mod, _) in QP_SOLVERS.items() if importlib.util.find_spec(mod) is not None]


def _feasible(d: QPData, x: FloatArray, tol: float) -> bool:
    scale = max(1.0, float(np.max(np.abs(d.b_eq))) if d.b_eq.size else 1.0)
    eq_ok = bool(np.all(np.abs(d.A_eq @ x - d.b_eq) <= tol * scale))
    return eq_ok and bool(np.all(x >= d.lb - tol) and np.all(x <= d.ub + tol))


def solve_qp(d: QPData, solver: str | None = None, tol: float = 1e-7) -> QPSolution:
    """Solve a :class:`QPData` with ``solver``; a returned x is checked against the constraints
    (tolerance ``tol``), and a solution that violates them is reported as a failure.

    Raises:
        UnknownNameError: unknown solver. SolverError: the solver's package is missing.
    """
    if solver is None:
        solver = default_qp_solver()
    if solver not in QP_SOLVERS:
        raise UnknownNameError("solver", str(solver), list(QP_SOLVERS))
    module, fn = QP_SOLVERS[solver]
    if importlib.util.find_spec(module) is None:
        raise SolverError(f"QP solver {solver!r} needs the package {module!r}", solver=solver)
    sol = fn(d)
    if sol.x is not None and not _feasible(d, sol.x, tol):
        return QPSolution(None, "constraint violation", sol.solver, sol.solve_time)
    return sol


# ---------------------------------------------------------------------------------- problem
def velocity_bounds(
    robot: RobotModel, q: FloatArray, dt: float, margin: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(lb, ub, lb_from_position, ub_from_position), each (n,) [rad/s] (module docstring)."""
    vmax = np.where(np.isfinite(robot.v_max), robot.v_max, BIG)
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -np.inf)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, np.inf)
    lo_m = np.minimum(lo + margin, 0.5 * (lo + hi))  # margin never crosses the middle
    hi_m = np.maximum(hi - margin, 0.5 * (lo + hi))
    lo_m = np.where(np.isfinite(lo), lo_m, -np.inf)
    hi_m = np.where(np.isfinite(hi), hi_m, np.inf)
    with np.errstate(invalid="ignore"):
        lpos = (lo_m - q) / dt
        upos = (hi_m - q) / dt
    # inside the hard limits: never pushed out of the margin band (bound 0)
    lpos = np.where(q >= lo, np.minimum(lpos, 0.0), lpos)
    upos = np.where(q <= hi, np.maximum(upos, 0.0), upos)
    lpos = np.nan_to_num(lpos, neginf=-BIG, posinf=BIG)
    upos = np.nan_to_num(upos, neginf=-BIG, posinf=BIG)
    lb = np.clip(lpos, -vmax, vmax)
    ub = np.clip(upos, -vmax, vmax)
    return lb, np.maximum(ub, lb), lpos, upos


@dataclass(frozen=True)
class TrackingQP:
    """The QP of one tracking step and the data to interpret its solution.

    Attributes:
        data: the QP (:class:`QPData`) with the task as an equality.
        J: (m, n) task Jacobian; xdot_task: (m,) [m/s].
        manip_jacobian: (k, n) 𝒥 in the chosen metric; target_rate: (k,) K_M v.
        distance: affine-invariant distance δ(M^f, M_t) at q.
        bound_kind: (n, 2) ``"velocity"`` / ``"position"`` for which limit sets lb / ub.
        task_weight: weight of the relaxed task cost.
    """

    data: QPData
    J: FloatArray
    xdot_task: FloatArray
    manip_jacobian: FloatArray
    target_rate: FloatArray
    distance: float
    bound_kind: tuple[tuple[str, str], ...]
    task_weight: float

    def relaxed(self) -> QPData:
        """The QP with the task as the dominant cost w ‖J q̇ − ẋ‖² instead of an equality."""
        d = self.data
        w = self.task_weight
        P = d.P + 2.0 * w * self.J.T @ self.J
        c = d.c - 2.0 * w * self.J.T @ self.xdot_task
        n = P.shape[0]
        return QPData(P, c, np.zeros((0, n)), np.zeros(0), d.lb, d.ub)


def build_tracking_qp(
    robot: RobotModel,
    q: Any,
    xdot_task: Any,
    M_target: Any,
    gain: Any = 1.0,
    rows: Sequence[int] | None = None,
    *,
    dt: float,
    damping_weight: float = 1e-4,  # [1/(rad/s)²] weight of ‖q̇‖² (w_d)
    margin: float = 0.02,  # [rad] distance kept from each position limit
    task_weight: float = 1e6,  # weight of ‖J q̇ − ẋ‖² when the equality is relaxed
    tracking_weight: float = 1.0,  # weight of ‖𝒥 q̇ − K_M v‖² (0: minimum-norm q̇ with limits)
    scale: str | float = "volume",
    metric: str = "affine",
    jacobian_backend: str = "numeric",
) -> TrackingQP:
    """Build the QP of one tracking step (module docstring). Arguments as
    :func:`nullspace_tracking_qp`."""
    rb = _check_robot(robot)
    qv = as_vector(q, "q", rb.n)
    step = as_positive_scalar(dt, "dt")
    wd = as_positive_scalar(damping_weight, "damping_weight")
    mg = as_positive_scalar(margin, "margin", allow_zero=True)
    tw = as_positive_scalar(task_weight, "task_weight")
    wt = as_positive_scalar(tracking_weight, "tracking_weight", allow_zero=True)
    if metric not in METRICS:
        raise UnknownNameError("metric", str(metric), list(METRICS))
    r = rb.rows(rows)
    Mt0 = as_spd(M_target, "M_target", len(r))
    terms = _tracking_terms(
        rb, qv, Mt0, None, r, _check_scale(scale), metric, jacobian_backend, WFME_DAMPING
    )
    xd = as_vector(xdot_task, "xdot_task", terms.J.shape[0])
    g = gain_vector(gain, terms.error.size)
    jac = terms.manip_jacobian
    target = g * terms.error
    P = 2.0 * (wt * jac.T @ jac + wd * np.eye(rb.n))
    c = -2.0 * wt * jac.T @ target
    lb, ub, lpos, upos = velocity_bounds(rb, qv, step, mg)
    kinds = tuple(
        (
            "position" if lpos[i] >= lb[i] else "velocity",
            "position" if upos[i] <= ub[i] else "velocity",
        )
        for i in range(rb.n)
    )
    return TrackingQP(
        data=QPData(0.5 * (P + P.T), c, terms.J, xd, lb, ub),
        J=terms.J,
        xdot_task=xd,
        manip_jacobian=jac,
        target_rate=target,
        distance=terms.distance,
        bound_kind=kinds,
        task_weight=tw,
    )


@dataclass(frozen=True)
class ActiveLimit:
    """A joint limit active at the QP solution: joint index, side (``"lower"``/``"upper"``) and
    kind (``"position"`` — the step reaches the margin — or ``"velocity"``)."""

    joint: int
    side: str
    kind: str


@dataclass(frozen=True)
class TrackingQPResult:
    """Result of :func:`nullspace_tracking_qp`.

    Attributes:
        dq: (n,) joint velocity [rad/s].
        status: ``"optimal"`` (task as equality) or ``"task_relaxed"`` (limits made the equality
            infeasible; task as dominant weight).
        task_residual: ‖J q̇ − ẋ‖ [m/s].
        active_limits: limits active at the solution (tolerance 1e-7 rad/s).
        solver: solver name; solve_time: time in the solver(s) [s].
        distance: δ(M^f, M_t) at q before the step.
    """

    dq: FloatArray
    status: str
    task_residual: float
    active_limits: tuple[ActiveLimit, ...]
    solver: str
    solve_time: float
    distance: float


def solve_tracking_qp(problem: TrackingQP, solver: str | None = None) -> TrackingQPResult:
    """Solve a :class:`TrackingQP`: first with the task as an equality, then, if that fails
    (infeasible under the limits), with the task as a dominant weight.

    Raises:
        SolverError: both the equality and the relaxed problem failed.
    """
    solver = default_qp_solver() if solver is None else solver
    sol = solve_qp(problem.data, solver)
    total = sol.solve_time
    status = "optimal"
    if sol.x is None:
        relaxed = solve_qp(problem.relaxed(), solver)
        total += relaxed.solve_time
        if relaxed.x is None:
            raise SolverError(
                f"QP solver {solver!r} failed on the tracking QP ({sol.status}; relaxed: "
                f"{relaxed.status})",
                backend="qp",
                solver=solver,
                status=relaxed.status,
            )
        sol = relaxed
        status = "task_relaxed"
    assert sol.x is not None
    x = np.clip(sol.x, problem.data.lb, problem.data.ub)  # remove solver round-off (< tol)
    d = problem.data
    active: list[ActiveLimit] = []
    for i in range(x.size):
        if abs(d.lb[i]) < BIG and x[i] - d.lb[i] <= 1e-7:
            active.append(ActiveLimit(i, "lower", problem.bound_kind[i][0]))
        elif abs(d.ub[i]) < BIG and d.ub[i] - x[i] <= 1e-7:
            active.append(ActiveLimit(i, "upper", problem.bound_kind[i][1]))
    return TrackingQPResult(
        dq=x,
        status=status,
        task_residual=float(np.linalg.norm(problem.J @ x - problem.xdot_task)),
        active_limits=tuple(active),
        solver=sol.solver,
        solve_time=total,
        distance=problem.distance,
    )


def nullspace_tracking_qp(
    robot: RobotModel,
    q: Any,
    xdot_task: Any,
    M_target: Any,
    gain: Any = 1.0,
    rows: Sequence[int] | None = None,
    *,
    dt: float,
    solver: str | None = None,
    **options: Any,
) -> TrackingQPResult:
    """One null-space tracking step as a QP with joint limits (module docstring).

    The same leading arguments, in the same order, as
    :func:`da3c_opt.manipulability.tracking.nullspace_tracking_velocity`.

    Args:
        robot: the robot.
        q: (n,) joint positions [rad].
        xdot_task: (m,) task velocity ẋ [m/s] (rows ``rows``).
        M_target: (m, m) SPD nominal task ellipsoid (``eqn:nominal_task_ellipsoid``).
        gain: K_M, scalar or (k,) >= 0 [1/s with ``metric="affine"``].
        rows: task rows of the 6×n Jacobian (default ``robot.task_rows``).
        dt: step over which the position limits must hold [s].
        solver: one of :data:`QP_SOLVERS` (default: :func:`default_qp_solver`, daqp when
            installed, else clarabel).
        options: ``damping_weight``, ``margin`` [rad], ``task_weight``, ``tracking_weight``,
            ``scale``, ``metric``, ``jacobian_backend`` (see :func:`build_tracking_qp`).

    Raises:
        InvalidInputError: bad shapes / values (names the argument); UnknownNameError: unknown
        solver; SolverError: the solver failed.
    """
    if solver is not None and solver not in QP_SOLVERS:
        raise UnknownNameError("solver", str(solver), list(QP_SOLVERS))
    unknown = set(options) - {
        "damping_weight",
        "margin",
        "task_weight",
        "tracking_weight",
        "scale",
        "metric",
        "jacobian_backend",
    }
    if unknown:
        raise InvalidInputError("options", f"known keyword arguments, got {sorted(unknown)}")
    problem = build_tracking_qp(robot, q, xdot_task, M_target, gain, rows, dt=dt, **options)
    return solve_tracking_qp(problem, solver)


__all__ = [
    "QP_SOLVERS",
    "ActiveLimit",
    "QPData",
    "QPSolution",
    "TrackingQP",
    "TrackingQPResult",
    "available_qp_solvers",
    "build_tracking_qp",
    "default_qp_solver",
    "nullspace_tracking_qp",
    "solve_qp",
    "solve_tracking_qp",
    "velocity_bounds",
]
