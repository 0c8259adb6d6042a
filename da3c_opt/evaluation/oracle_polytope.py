"""The oracle on polytope force sets: fixed polygons (exact) and the arms' posture-dependent ones.

The programme of :mod:`da3c_opt.evaluation.oracle` with each robot's force f_jk in its own
polygon {f : A_jk f <= b_jk} at every step instead of a box:

    min_F  Σ_k Σ_axes w_a ℓ(ẋ_k − ẋ_des,k)_a
    s.t.   v_{k+1} = φ_k v_k + γ_k Σ_j f_jk,   A_jk f_jk <= b_jk   (every robot, every step)

**Fixed polygons** (``saturation = "polytope"`` on robots without arms; E2's polytope is the box
itself, a reliability case's :class:`~da3c_opt.reliability.FixedLimit` a torque polygon): the
constraints are linear, the problem is an exact LP (ℓ = |·|) or QP (ℓ = (·)²), and every run of
the polytope saturation applies forces inside these sets on the same grid, so its forces are a
feasible point and the optimum is a lower bound on its deviation. The sets follow the
``force_scale`` / ``robot_off`` events exactly as the team loop applies them
(:func:`~da3c_opt.team.force_sets.force_set`).

**Per axis.** A polygon couples the axes: the optimum of the summed objective bounds the *sum*
of the axes' deviations, not each axis. So where some facet is not axis-aligned the bound on
axis x is solved with weights (1, 0) and on y with (0, 1) (:func:`polytope_oracle_metrics`);
with axis-aligned facets only (boxes) the problem separates and one solve gives both.

**Arms** (E3): each arm's polygon −τmax <= bias + Jᵀ f <= τmax depends on its posture q, q̇,
q̈, i.e. on the object's path, which depends on the forces: the problem is not convex. The
oracle convexifies it sequentially (:func:`arm_oracle`): iteration 0 evaluates the polygons
along the *desired* path (the arms replayed along the desired object pose and velocity, with
the arms' own kinematics and null-space law, :func:`arm_polytopes`); each iteration solves the
convex problem on the last polygons, re-simulates the plant, replays the arms along the
oracle's own path and measures how far its forces leave *those* polygons (the torque excess,
max (|bias + Jᵀ f| − τmax)/τmax). It stops when the excess is below ``tol`` (the forces are
feasible on their own path: an achievable trajectory) or after ``iterations``. Why this and not
only the desired-path polygons: the oracle's path differs from the desired one exactly where
the limits bind, so the first solve's forces can leave the polygons of the path they produce;
the iteration measures and removes that. What it is not: a certified global bound — a fixed
point of the iteration is a feasible, locally optimal trajectory of a non-convex problem. The
object's orientation is held (zero moment, θ ≡ θ0: the desired orientation), because the
postures depend on θ; a controller that turned the object could in principle use other
polygons. Whether the result bounds the controllers is checked, not assumed (tests, docs).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from da3c_opt._validate import FloatArray, as_array
from da3c_opt.errors import InfeasibleError, InvalidInputError
from da3c_opt.evaluation.oracle import OracleResult, solve_program


@dataclass(frozen=True)
class PolytopeLimits:
    """Which force sets the polytope oracle uses.

    Attributes:
        kind: ``"fixed"`` (robots without arms: ``force_sets``, default the scenario's boxes)
            or ``"arms"`` (the arms' posture-dependent polygons).
        optimise: arms only — the null-space manipulability optimisation of the arms replayed.
        force_sets: fixed sets, one per robot (objects with ``F_max`` and ``polytope(scale)``,
            e.g. :class:`~da3c_opt.reliability.FixedLimit`); ``None``: the box ``team.F_max``.
        iterations: arms only — most sequential convexification steps.
        tol: arms only — [-] torque excess (fraction of τmax) at which the iteration stops.
    """

    kind: str = "fixed"
    optimise: bool = False
    force_sets: tuple[Any, ...] | None = None
    iterations: int = 3
    tol: float = 1e-3

    def __post_init__(self) -> None:
        if self.kind not in ("fixed", "arms"):
            raise InvalidInputError("kind", '"fixed" or "arms"', self.kind)
        if int(self.iterations) < 1:
            raise InvalidInputError("iterations", "at least 1", self.iterations)


def _pad(sets: list[list[tuple[FloatArray, FloatArray]]]) -> tuple[FloatArray, FloatArray]:
    """(N, K, p, 2), (N, K, p) from per-step, per-robot H-reps (rows 0 ≤ 1 pad to p)."""
    p = max(a.shape[0] for row in sets for a, _ in row)
    N, K = len(sets), len(sets[0])
    A = np.zeros((N, K, p, 2))
    b = np.ones((N, K, p))
    for k, row in enumerate(sets):
        for j, (a, bb) in enumerate(row):
            A[k, j, : a.shape[0]] = a
            b[k, j, : a.shape[0]] = bb
    return A, b


_OFF = (np.vstack([np.eye(2), -np.eye(2)]), np.zeros(4))  # a switched-off robot: f = 0


def fixed_polytopes(
    sc: Any, n_steps: int, k0: int = 0, force_sets: Any = None
) -> tuple[FloatArray, FloatArray]:
    """Per-step force sets (A (N, K, p, 2), b (N, K, p)) of robots without arms, steps k0 …:
    each robot's fixed set (or box) after the ``force_scale`` / ``robot_off`` events due by t_k,
    built by the team loop's own :func:`~da3c_opt.team.force_sets.force_set`."""
    from types import SimpleNamespace

    from da3c_opt.team.force_sets import force_set
    from da3c_opt.team.logs import apply_due_events
    from da3c_opt.team.plant import PlanarObjectPlant

    if sc.arms is not None:
        raise InvalidInputError("sc", "a scenario without arms (arms: PolytopeLimits('arms'))")
    K = sc.n_robots
    F_lim0 = (
        np.array(sc.team.F_max, dtype=float)
        if force_sets is None
        else np.array([fs.F_max for fs in force_sets], dtype=float)
    )
    setup = cast(Any, SimpleNamespace(force_sets=None if force_sets is None else force_sets))
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points)
    scale, on = np.ones(K), np.ones(K, dtype=bool)
    events, ev_i = list(sc.events), 0
    cache: dict[tuple[Any, ...], list[tuple[FloatArray, FloatArray]]] = {}
    out = []
    for k in range(k0 + n_steps):
        ev_i = apply_due_events(events, ev_i, k * sc.dt, plant, sc.team.names, scale, on)
        if k < k0:
            continue
        key = (*scale, *on)
        if key not in cache:
            F_lim = F_lim0 * scale[:, None]
            cache[key] = [
                force_set(setup, None, j, F_lim, scale) if on[j] else _OFF for j in range(K)
            ]
        out.append(cache[key])
    return _pad(out)


@dataclass(frozen=True)
class ArmPolygons:
    """The arms' polygons along one object path: A (N, K, 2n, 2), b (N, K, 2n) of
    −τmax <= bias + Jᵀ f <= τmax (``eqn:dynamics_constraint``), J (N, K, 2, n), bias (N, K, n)
    [N m], tau_max (K, n) [N m], scale (N, K) the force-limit scales of the events."""

    A: FloatArray
    b: FloatArray
    J: FloatArray
    bias: FloatArray
    tau_max: FloatArray
    scale: FloatArray

    def torques(self, forces: FloatArray) -> FloatArray:
        """(N, K, n) [N m] τ = bias + Jᵀ f for forces (N, K, 2)."""
        return self.bias + np.einsum("nkij,nki->nkj", self.J, forces)

    def excess(self, forces: FloatArray) -> float:
        """[-] largest torque beyond the (scaled) limit, max (|τ| − s τmax) / τmax (≤ 0: inside)."""
        lim = self.scale[:, :, None] * self.tau_max[None]
        return float(np.max((np.abs(self.torques(forces)) - lim) / self.tau_max[None]))


def arm_polytopes(sc: Any, pose: FloatArray, xdot: FloatArray, optimise: bool) -> ArmPolygons:
    """Replay the arms of ``sc`` along the object path pose, xdot (N, 3) — their kinematics,
    null-space law and dynamics bias exactly as the team loop samples and advances them — and
    return their polygons. Force-limit events scale the polygons as in the loop (``robot_off``:
    the force is 0).

    Raises:
        InfeasibleError: an arm's bias exceeds its torque limits along the path (no force is
            feasible there), naming the time.
    """
    from da3c_opt.team.arms import PlanarArmTeam
    from da3c_opt.team.force_sets import torque_force_set
    from da3c_opt.team.logs import apply_due_events
    from da3c_opt.team.plant import PlanarObjectPlant

    P = as_array(pose, "pose", ndim=2, shape=(None, 3))
    V = as_array(xdot, "xdot", ndim=2, shape=(P.shape[0], 3))
    if sc.arms is None:
        raise InvalidInputError("sc", "a scenario with arms")
    N, K, dt = P.shape[0], sc.n_robots, sc.dt
    arms = PlanarArmTeam(sc.arms, sc.team.grasp_points, P[0], optimise=optimise)
    n = arms.robots[0].n
    J = np.empty((N, K, 2, n))
    bias = np.empty((N, K, n))
    scales = np.ones((N, K))
    sets = []
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points)
    scale, on = np.ones(K), np.ones(K, dtype=bool)
    events, ev_i = list(sc.events), 0
    for k in range(N):
        ev_i = apply_due_events(events, ev_i, k * dt, plant, sc.team.names, scale, on)
        samples = arms.sample(P[k], V[k], dt, capability=False)
        row = []
        for j, s in enumerate(samples):
            if np.any(np.abs(s.bias) >= s.tau_max):
                raise InfeasibleError(
                    f"oracle arms at t = {k * dt:.3f} s",
                    f"arm {j}'s bias exceeds its torque limits (no force is feasible)",
                )
            J[k, j], bias[k, j] = s.J, s.bias
            row.append(torque_force_set(s.J, s.tau_max, s.bias, scale[j]) if on[j] else _OFF)
        scales[k] = np.where(on, scale, 0.0)
        sets.append(row)
        arms.advance(samples, dt)
    A, b = _pad(sets)
    return ArmPolygons(A, b, J, bias, np.array(arms.tau_max), scales)


def separable(A: FloatArray) -> bool:
    """True when every facet of every set is axis-aligned (boxes): the axes decouple."""
    return bool(np.all(np.count_nonzero(A, axis=-1) <= 1))


def _intervals(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) (N, K, 2) [N] of axis-aligned sets {A f <= b} (every row one nonzero entry)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(A != 0.0, b[..., None] / A, np.nan)  # (N, K, p, 2) the rows' bounds
    hi = np.nanmin(np.where(A > 0.0, r, np.nan), axis=2, initial=np.inf)
    lo = np.nanmax(np.where(A < 0.0, r, np.nan), axis=2, initial=-np.inf)
    if not (np.all(np.isfinite(hi)) and np.all(np.isfinite(lo))):
        raise InvalidInputError("A", "force sets bounded along both axes")
    return lo, hi


def _reach_box(A: FloatArray, b: FloatArray) -> FloatArray:
    """(N, K, 2) [N] the per-axis reach max |f_a| over each polygon (its vertices: the pairwise
    intersections of facet lines inside it), the F_max the metrics compare the forces with."""
    p = A.shape[2]
    out = np.zeros(A.shape[:2] + (2,))
    for i in range(p):
        for m in range(i + 1, p):
            M = np.stack([A[:, :, i], A[:, :, m]], axis=-2)  # (N, K, 2, 2)
            det = np.linalg.det(M)
            ok = np.abs(det) > 1e-12
            rhs = np.stack([b[:, :, i], b[:, :, m]], axis=-1)
            Ms = np.where(ok[..., None, None], M, np.eye(2))
            vtx = np.linalg.solve(Ms, rhs[..., None])[..., 0]
            inside = ok & np.all(np.einsum("nkpi,nki->nkp", A, vtx) <= b + 1e-9, axis=-1)
            out = np.where(inside[..., None], np.maximum(out, np.abs(vtx)), out)
    return out


def solve_oracle_polytope(
    sc: Any,
    xdot_des: FloatArray,
    A: FloatArray,
    b: FloatArray,
    xdot0: FloatArray | None,
    objective: str = "abs",
    weights: tuple[float, float] = (1.0, 1.0),
    hold_orientation: bool = False,
    solver: str = "CLARABEL",
    k0: int = 0,
    decouple: bool = True,
) -> OracleResult:
    """The oracle (module docstring) with per-step, per-robot polygons.

    Args:
        sc: the scenario (true object, events, dt, grasp points).
        xdot_des: (N, 3) desired velocity on the samples t_k = (k0 + k) dt.
        A, b: (N, K, p, 2), (N, K, p) robot j's set at step k is {f : A[k, j] f <= b[k, j]}
            (b >= 0: the zero force inside; rows of zeros are padding).
        xdot0: (3,) initial velocity, or ``None`` (free start, as :func:`solve_oracle`).
        objective: ``"abs"`` (LP) or ``"rms"`` (QP); weights: (2,) axis weights.
        hold_orientation: zero moment about the object's centre (Σ r_j × f_j = 0 at θ0 = 0),
            so θ stays 0 from ω0 = 0.
        solver: a CVXPY solver name.
        decouple: axis-aligned sets (boxes) without ``hold_orientation`` are solved on the
            total force per axis, as the box oracle (an exact reformulation, ~50× faster on
            E2); ``False``: per-robot forces and facets always.

    Raises:
        InvalidInputError: shapes, b < 0, an axis-aligned set unbounded along an axis.
        SolverError, InfeasibleError: as :func:`solve_oracle`.
    """
    import cvxpy as cp

    d_full = as_array(xdot_des, "xdot_des", ndim=2, shape=(None, 3))
    N = d_full.shape[0]
    Am = as_array(A, "A", ndim=4, shape=(N, None, None, 2))
    K, p = Am.shape[1], Am.shape[2]
    bm = as_array(b, "b", ndim=3, shape=(N, K, p))
    if np.any(bm < 0.0):
        raise InvalidInputError("b", "b >= 0 (the zero force in every set)")
    g = np.asarray(sc.team.grasp_points, dtype=float)
    if g.shape != (K, 2):
        raise InvalidInputError("A", f"{g.shape[0]} robots (the scenario's), got {K}")
    Ac, bc = Am[:-1], bm[:-1]

    def intervals(_: int) -> tuple[Any, list[Any], Any]:
        # axis-aligned sets: each robot's set is an interval per axis [lo, hi] ∋ 0, their sum is
        # [Σ lo, Σ hi], and f_j = lo_j + (hi_j − lo_j) s with one s ∈ [0, 1] per step and axis
        # keeps every robot in its interval (the box oracle's programme, with offsets)
        lo, hi = _intervals(Ac, bc)
        u = cp.Variable((N - 1, 2))
        L, H = lo.sum(axis=1), hi.sum(axis=1)

        def forces() -> FloatArray:
            s = (np.asarray(u.value) - L) / np.maximum(H - L, 1e-300)
            return lo + (hi - lo) * np.clip(s, 0.0, 1.0)[:, None, :]

        return u, [u >= L, u <= H], forces

    def forces_program(_: int) -> tuple[Any, list[Any], Any]:
        fx, fy = cp.Variable((N - 1, K)), cp.Variable((N - 1, K))
        cons = [
            cp.multiply(Ac[:, :, i, 0], fx) + cp.multiply(Ac[:, :, i, 1], fy) <= bc[:, :, i]
            for i in range(p)
            if np.any(Ac[:, :, i])
        ]
        if hold_orientation:
            cons.append(fy @ g[:, 0] - fx @ g[:, 1] == 0.0)
        u = cp.hstack([cp.sum(fx, axis=1, keepdims=True), cp.sum(fy, axis=1, keepdims=True)])
        return u, cons, lambda: np.stack([np.asarray(fx.value), np.asarray(fy.value)], axis=-1)

    def project(F: FloatArray) -> FloatArray:
        # the solver's constraints hold to its tolerance: shrink each force towards 0 (inside
        # every set) until it is in its set
        Af = np.einsum("nkpi,nki->nkp", Am, F)
        ratio = np.where(Af > bm, bm / np.where(Af > 0.0, Af, 1.0), 1.0).min(axis=-1)
        return F * np.clip(ratio, 0.0, 1.0)[..., None]

    fast = decouple and not hold_orientation and separable(Am)
    return solve_program(
        sc,
        d_full,
        xdot0,
        intervals if fast else forces_program,
        project,
        objective,
        solver,
        k0,
        _reach_box(Am, bm),
        hold_orientation,
        weights,
    )


def desired_pose(sc: Any, xdot_des: FloatArray, pose0: FloatArray) -> FloatArray:
    """(N, 3) the desired object pose: pose0 + trapezoidal integral of ẋ_des (θ included)."""
    d = np.asarray(xdot_des, dtype=float)
    out = np.zeros_like(d)
    out[1:] = np.cumsum(0.5 * sc.dt * (d[1:] + d[:-1]), axis=0)
    return out + np.asarray(pose0, dtype=float)


def arm_oracle(
    sc: Any,
    xdot_des: FloatArray,
    xdot0: FloatArray,
    limits: PolytopeLimits,
    objective: str = "abs",
    weights: tuple[float, float] = (1.0, 1.0),
    solver: str = "CLARABEL",
    polygons: ArmPolygons | None = None,
) -> tuple[OracleResult, ArmPolygons, list[float]]:
    """Sequential convexification of the arms' oracle (module docstring), whole run from rest
    pose 0 (the team loop's start) and velocity ``xdot0`` (3,).

    ``polygons``: the first iteration's polygons (default: along the desired path). Returns the
    last solve (with ``tau``/``tau_max`` along its own path), the polygons it was solved on, and
    the torque excess of each iteration's forces on the polygons of its own path (≤ ``tol``:
    feasible there).
    """
    d = as_array(xdot_des, "xdot_des", ndim=2, shape=(None, 3))
    if polygons is None:
        polygons = arm_polytopes(sc, desired_pose(sc, d, np.zeros(3)), d, limits.optimise)
    history: list[float] = []
    for _ in range(int(limits.iterations)):
        solved_on = polygons
        res = solve_oracle_polytope(
            sc, d, solved_on.A, solved_on.b, xdot0, objective, weights, True, solver
        )
        own = arm_polytopes(sc, res.pose, res.xdot, limits.optimise)
        history.append(own.excess(res.forces))
        if history[-1] <= limits.tol:
            break
        polygons = own
    out = replace(res, tau=own.torques(res.forces), tau_max=own.tau_max)
    return out, solved_on, history


__all__ = [
    "ArmPolygons",
    "PolytopeLimits",
    "arm_oracle",
    "arm_polytopes",
    "desired_pose",
    "fixed_polytopes",
    "separable",
    "solve_oracle_polytope",
]
