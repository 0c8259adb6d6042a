"""Team capability: the object wrenches a team of robots can produce together.

Robot k applies a force (or wrench) F_k inside its force polytope P_k = {F : A_k F <= b_k}
(``eqn:torque_limit`` with the bias of ``eqn:dynamics_constraint``); through its grasp map G_k
(``grasp_wrench_map``, the actuated columns of the grasp matrix of ``eqn:pre vel constraint
between target and arms``) it adds G_k F_k to the object wrench. The team's wrench set is the
Minkowski sum

    W = G_1 P_1 ⊕ G_2 P_2 ⊕ ... ⊕ G_K P_K      (d = 3 planar: fx, fy, mz; d = 6 spatial).

- :func:`team_wrench_polytope` — W exactly (vertices and irredundant H-representation, with each
  robot's image G_k P_k);
- :func:`team_max_wrench_along` — the largest object wrench α d (α >= 0) in W, with each robot's
  share F_k: the LP  max α  s.t.  Σ_k G_k F_k = α d,  A_k F_k <= b_k, by HiGHS' simplex
  (``exact``), by the ray test on W's facets (``polytope``), by CVXPY with any installed LP
  solver (``cvxpy``), by CasADi's ``conic`` with HiGHS (``casadi``), or by the closed-form
  ratio test for one robot with a square grasp map (``closed_form``);
- :func:`team_max_box` — the largest centred box {|w_j| <= t ω_j} inside W (exact from W's facets).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_direction, as_positive_vector
from da3c_opt.errors import InfeasibleError, InvalidInputError, SolverError, UnknownNameError
from da3c_opt.geometry.polytope_ops import Polytope, hull, minkowski_sum

#: team directional-maximum backends
TEAM_BACKENDS = ("exact", "polytope", "cvxpy", "casadi", "closed_form")
#: CasADi conic plugins that take the team LP (zero Hessian): HiGHS' simplex
CASADI_LP_PLUGINS = ("highs",)


@dataclass(frozen=True)
class TeamMember:
    """One robot of the team: its force polytope {A F <= b} (vertices V) and grasp map G (d, f)."""

    A: FloatArray
    b: FloatArray
    vertices: FloatArray
    G: FloatArray

    @property
    def f(self) -> int:
        """Dimension of the robot's force (or wrench)."""
        return int(self.G.shape[1])


def team_members(members: Any) -> list[TeamMember]:
    """Validate ``members``: a non-empty sequence of (force polytope, G_k) pairs.

    The polytope is a :class:`~da3c_opt.geometry.ForcePolytope` or a
    :class:`~da3c_opt.geometry.polytope_ops.Polytope` (anything with ``A``, ``b``, ``vertices``);
    G_k is (d, f_k) with f_k the polytope's dimension and the same d for every robot.

    Raises:
        InvalidInputError: not a sequence of pairs, mismatched shapes, d outside 1..6.
    """
    if isinstance(members, (str, bytes)) or not isinstance(members, Sequence) or not members:
        raise InvalidInputError("members", "a non-empty sequence of (force polytope, G_k) pairs")
    out: list[TeamMember] = []
    d: int | None = None
    for k, item in enumerate(members):
        name = f"members[{k}]"
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise InvalidInputError(name, "a (force polytope, G_k) pair", item)
        poly, G = item
        if not all(hasattr(poly, a) for a in ("A", "b", "vertices")):
            raise InvalidInputError(f"{name}[0]", "a ForcePolytope or Polytope", poly)
        A = as_array(poly.A, f"{name}[0].A", ndim=2)
        Gm = as_array(G, f"{name}[1]", ndim=2)
        if Gm.shape[1] != A.shape[1]:
            raise InvalidInputError(
                f"{name}[1]", f"a grasp map with {A.shape[1]} columns (the force dimension)", G
            )
        if d is None:
            d = int(Gm.shape[0])
            if not 1 <= d <= 6:
                raise InvalidInputError(f"{name}[1]", "a (d, f) grasp map with 1 <= d <= 6", G)
        elif Gm.shape[0] != d:
            raise InvalidInputError(f"{name}[1]", f"{d} rows like members[0]'s grasp map", G)
        V = as_array(poly.vertices, f"{name}[0].vertices", ndim=2)
        out.append(TeamMember(A=A, b=np.asarray(poly.b, dtype=float), vertices=V, G=Gm))
    return out


@dataclass(frozen=True)
class TeamPolytope:
    """The team's object-wrench polytope W = ⊕_k G_k P_k.

    Attributes:
        polytope: W (vertices (k, d), irredundant A (p, d), b (p,)) [N, N·m].
        image_vertices: per robot, G_k V_k (the images of its vertices) in wrench space.
    """

    polytope: Polytope
    image_vertices: tuple[FloatArray, ...]
    _images: list[tuple[Polytope, ...]] = field(default_factory=list, repr=False, compare=False)

    @property
    def images(self) -> tuple[Polytope, ...]:
        """Each robot's share G_k P_k as a :class:`Polytope` (computed on first use)."""
        if not self._images:
            self._images.append(tuple(hull(V) for V in self.image_vertices))
        return self._images[0]

    @property
    def vertices(self) -> FloatArray:
        return self.polytope.vertices

    @property
    def A(self) -> FloatArray:
        return self.polytope.A

    @property
    def b(self) -> FloatArray:
        return self.polytope.b

    @property
    def volume(self) -> float:
        return self.polytope.volume


def team_wrench_polytope(members: Any) -> TeamPolytope:
    """The exact team wrench polytope W = ⊕_k G_k P_k (module doc).

    Args:
        members: sequence of (force polytope, G_k (d, f_k)) pairs.

    Raises:
        InvalidInputError: bad members (see :func:`team_members`).
    """
    ms = team_members(members)
    images = tuple(m.vertices @ m.G.T for m in ms)
    return TeamPolytope(polytope=minkowski_sum(*images), image_vertices=images)


@dataclass(frozen=True)
class TeamCapabilityResult:
    """Largest object wrench along a direction that the team can apply.

    Attributes:
        wrench: (d,) α* d [N, N·m]; magnitude: α* (d is a unit vector).
        forces: per robot, its force F_k (f_k,) at the optimum (one optimal split; the split
            is not unique in general).
        shares: per robot, G_k F_k (d,), summing to ``wrench``.
        backend, solver, solve_time [s]: how it was solved.
    """

    wrench: FloatArray
    magnitude: float
    forces: tuple[FloatArray, ...]
    shares: tuple[FloatArray, ...]
    backend: str
    solver: str | None
    solve_time: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary."""
        return {
            "wrench": self.wrench.tolist(),
            "magnitude": self.magnitude,
            "forces": [f.tolist() for f in self.forces],
            "shares": [s.tolist() for s in self.shares],
            "backend": self.backend,
            "solver": self.solver,
            "solve_time": self.solve_time,
        }


def _lp_data(ms: list[TeamMember], d: FloatArray, alpha: float | None) -> dict[str, Any]:
    """linprog data of max α s.t. Σ G_k F_k = α d, A_k F_k <= b_k (α fixed when given)."""
    sizes = [m.f for m in ms]
    nF = sum(sizes)
    nx = nF + (1 if alpha is None else 0)
    A_ub = np.zeros((sum(m.A.shape[0] for m in ms), nx))
    r = c0 = 0
    for m in ms:
        A_ub[r : r + m.A.shape[0], c0 : c0 + m.f] = m.A
        r += m.A.shape[0]
        c0 += m.f
    A_eq = np.zeros((d.shape[0], nx))
    A_eq[:, :nF] = np.hstack([m.G for m in ms])
    if alpha is None:
        A_eq[:, nF] = -d
        b_eq = np.zeros(d.shape[0])
        cost = np.zeros(nx)
        cost[nF] = -1.0
        bounds = [(None, None)] * nF + [(0.0, None)]
    else:
        b_eq = float(alpha) * d
        cost = np.zeros(nx)
        bounds = [(None, None)] * nF
    b_ub = np.concatenate([m.b for m in ms])
    return {"c": cost, "A_ub": A_ub, "b_ub": b_ub, "A_eq": A_eq, "b_eq": b_eq, "bounds": bounds}


def _split(ms: list[TeamMember], x: FloatArray) -> tuple[tuple[FloatArray, ...], ...]:
    forces, shares, c0 = [], [], 0
    for m in ms:
        F = np.asarray(x[c0 : c0 + m.f], dtype=float)
        forces.append(F)
        shares.append(m.G @ F)
        c0 += m.f
    return tuple(forces), tuple(shares)


def _linprog(ms: list[TeamMember], d: FloatArray, alpha: float | None) -> FloatArray:
    from scipy.optimize import linprog

    res = linprog(method="highs", **_lp_data(ms, d, alpha))
    if res.status == 2:
        raise InfeasibleError(
            "members", "the zero object wrench is outside the team's set (some bias is too large)"
        )
    if res.status != 0:
        raise SolverError(f"team LP failed: {res.message}", "exact", "highs", res.status)
    return np.asarray(res.x, dtype=float)


def _solve_cvxpy(
    ms: list[TeamMember], d: FloatArray, solver: str | None
) -> tuple[float, FloatArray]:
    import cvxpy as cp

    from da3c_opt.capability.cvxpy_backend import installed_lp_solvers

    name = (solver or "CLARABEL").upper()
    if name not in installed_lp_solvers():
        raise UnknownNameError("solver", name, [str(s) for s in installed_lp_solvers()])
    Fs = [cp.Variable(m.f) for m in ms]
    alpha = cp.Variable(nonneg=True)
    scale = max(1.0, max(float(np.abs(m.b).max()) for m in ms))
    cons = [m.A @ F <= m.b / scale for m, F in zip(ms, Fs, strict=True)]
    cons.append(sum(m.G @ F for m, F in zip(ms, Fs, strict=True)) == alpha * d)
    prob = cp.Problem(cp.Maximize(alpha), cons)
    try:
        prob.solve(solver=name)
    except Exception as exc:  # cvxpy's SolverError and interface errors
        raise SolverError(f"cvxpy/{name} failed: {exc}", "cvxpy", name, "error") from None
    if prob.status == cp.INFEASIBLE:
        raise InfeasibleError("members", "the zero object wrench is outside the team's set")
    if prob.status != cp.OPTIMAL or alpha.value is None:
        raise SolverError(f"cvxpy/{name} returned {prob.status!r}", "cvxpy", name, prob.status)
    x = np.concatenate([np.asarray(F.value, dtype=float).reshape(-1) for F in Fs]) * scale
    return float(alpha.value) * scale, x


def _solve_casadi(
    ms: list[TeamMember], d: FloatArray, solver: str | None
) -> tuple[float, FloatArray]:
    """The team LP through ``casadi.conic`` (plugin ``solver``, default highs)."""
    import casadi as ca

    name = solver or "highs"
    if name not in CASADI_LP_PLUGINS or not ca.has_conic(name):
        raise UnknownNameError("solver", name, [p for p in CASADI_LP_PLUGINS if ca.has_conic(p)])
    data = _lp_data(ms, d, None)
    A = np.vstack([data["A_ub"], data["A_eq"]])
    lba = np.concatenate([np.full(data["A_ub"].shape[0], -np.inf), data["b_eq"]])
    uba = np.concatenate([data["b_ub"], data["b_eq"]])
    nx = A.shape[1]
    lbx = np.full(nx, -np.inf)
    lbx[-1] = 0.0
    opts: dict[str, Any] = {"error_on_fail": False, "highs": {"output_flag": False}}
    qp = ca.conic("da3c_team_lp", name, {"a": ca.DM(A).sparsity()}, opts)
    r = qp(g=data["c"], a=A, lba=lba, uba=uba, lbx=lbx, ubx=np.full(nx, np.inf))
    if not qp.stats().get("success", False):
        status = qp.stats().get("return_status")
        if "nfeasible" in str(status):
            raise InfeasibleError("members", "the zero object wrench is outside the team's set")
        raise SolverError(f"casadi/{name} returned {status!r}", "casadi", name, status)
    x = np.asarray(r["x"], dtype=float).reshape(-1)
    return float(x[-1]), x[:-1]


def _solve_closed_form(ms: list[TeamMember], d: FloatArray) -> tuple[float, FloatArray]:
    m = ms[0]
    if len(ms) != 1 or m.G.shape[0] != m.G.shape[1]:
        raise InvalidInputError(
            "backend", "'closed_form' only for one robot with a square grasp map (use 'exact')"
        )
    try:
        u = np.linalg.solve(m.G, d)  # F = α u gives G F = α d
    except np.linalg.LinAlgError:
        raise InvalidInputError(
            "members[0][1]", "an invertible grasp map for 'closed_form'"
        ) from None
    ad = m.A @ u
    pos = ad > 1e-15 * float(np.abs(m.A).max()) * float(np.abs(u).max())
    if np.any(m.b < 0):
        raise InfeasibleError("members", "the zero object wrench is outside the team's set")
    alpha = float(np.min(m.b[pos] / ad[pos]))
    return alpha, np.asarray(alpha * u, dtype=float)


def team_max_wrench_along(
    members: Any, direction: Any, backend: str = "exact", solver: str | None = None
) -> TeamCapabilityResult:
    """Largest object wrench α d (α >= 0, d = direction / ‖direction‖) the team can apply.

    The team analogue of ``eq:maximum_force``: max α s.t. Σ_k G_k F_k = α d, F_k ∈ P_k.

    Args:
        members: sequence of (force polytope, G_k) pairs (see :func:`team_members`).
        direction: (d,) object-wrench direction (normalised; mixed units for wrenches).
        backend: ``"exact"`` (HiGHS simplex LP, default), ``"polytope"`` (ray test on the
            facets of :func:`team_wrench_polytope`), ``"cvxpy"`` (any installed LP solver,
            ``solver``, default CLARABEL), ``"casadi"`` (``casadi.conic`` with HiGHS),
            ``"closed_form"`` (one robot, square G).

    Raises:
        InvalidInputError, UnknownNameError, InfeasibleError (the zero wrench is infeasible),
        SolverError.
    """
    ms = team_members(members)
    d = as_direction(direction, "direction", ms[0].G.shape[0])
    if backend not in TEAM_BACKENDS:
        raise UnknownNameError("backend", str(backend), list(TEAM_BACKENDS))
    t0 = time.perf_counter()
    if backend == "exact":
        x = _linprog(ms, d, None)
        alpha, x = float(x[-1]), x[:-1]
        used = "highs"
    elif backend == "polytope":
        alpha = team_wrench_polytope(members).polytope.ray_max(d)
        x = _linprog(ms, d, alpha)  # one optimal split of the wrench between the robots
        used = None
    elif backend == "cvxpy":
        alpha, x = _solve_cvxpy(ms, d, solver)
        used = (solver or "CLARABEL").upper()
    elif backend == "casadi":
        alpha, x = _solve_casadi(ms, d, solver)
        used = solver or "highs"
    else:
        alpha, x = _solve_closed_form(ms, d)
        used = None
    dt = time.perf_counter() - t0
    forces, shares = _split(ms, x)
    return TeamCapabilityResult(
        wrench=alpha * d,
        magnitude=alpha,
        forces=forces,
        shares=shares,
        backend=backend,
        solver=used,
        solve_time=dt,
    )


@dataclass(frozen=True)
class TeamBox:
    """Largest centred box {|w_j| <= t ω_j} inside the team's wrench set.

    Attributes:
        half_widths: (d,) t* ω [N, N·m]; scale: t*; limiting_facet: the row of W's H-rep reached.
    """

    half_widths: FloatArray
    scale: float
    limiting_facet: int


def team_max_box(members: Any, weights: Any = None) -> TeamBox:
    """Largest centred box of aspect ``weights`` (d,) inside W (exact: t* = min_i b_i / |a_i|·ω).

    Raises:
        InfeasibleError: the zero wrench is not strictly inside W (e.g. W is lower-dimensional).
    """
    W = team_wrench_polytope(members).polytope
    w = np.ones(W.dim) if weights is None else as_positive_vector(weights, "weights", W.dim)
    if W.rank < W.dim or np.any(W.b <= 0.0):
        raise InfeasibleError(
            "members", "the zero wrench is not strictly inside the team's wrench set"
        )
    t = W.b / (np.abs(W.A) @ w)
    i = int(np.argmin(t))
    return TeamBox(half_widths=float(t[i]) * w, scale=float(t[i]), limiting_facet=i)


__all__ = [
    "TEAM_BACKENDS",
    "TeamBox",
    "TeamCapabilityResult",
    "TeamMember",
    "TeamPolytope",
    "team_max_box",
    "team_max_wrench_along",
    "team_members",
    "team_wrench_polytope",
]
