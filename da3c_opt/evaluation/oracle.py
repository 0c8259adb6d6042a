"""The optimal-control lower bound ("oracle"): the best any controller can do with the limits.

For a scenario and its *true* plant (mass, inertia, friction and their events known), the oracle
solves, over the whole horizon at the simulator's own rate,

    min_F  Σ_k ℓ(ẋ_k − ẋ_des,k)     over k = 0 … N−1 (the samples the metrics use)
    s.t.   v_{k+1} = φ_k v_k + γ_k Σ_j f_jk          (per axis x, y; v_0 given)
           |f_jk| <= F_max,jk  per axis              (every robot's box at every step)

with ℓ = |·| (an LP, bounding ``deviation_from_desired.mean_abs``) or (·)² (a QP, bounding
``rms``). Why this is exact and convex:

* The translational part of ``eqn:target_dynamic_equation`` on the plane is
  m v̇ = Σ_j f_j − µ_l v: linear, and independent of θ and ω because the robots' forces are in
  the world frame and the friction is viscous. Rotation never enters the x, y deviation.
* The simulator holds each step's forces constant (zero-order hold) and integrates with RK4;
  for this linear ODE one RK4 step is the exact linear map v ↦ φ v + γ f. φ_k, γ_k are taken
  from the simulator's own plant (:class:`~da3c_opt.team.plant.PlanarObjectPlant`), per step,
  after the mass/friction events due by t_k (exactly as the team loop applies them).
* Every controller run in that simulator applies piecewise-constant forces on the same grid,
  each robot inside its box, so its applied forces are a feasible point of this problem: the
  oracle's optimum is a lower bound on its deviation (same metric, same samples). A coarser
  control grid would *restrict* the oracle (an upper bound on the optimum, not a lower bound),
  so the problem is solved at full rate (E2: 30 000 steps; sparse, Clarabel).
* The sum of boxes is a box, so the problem decouples per axis into the total force
  u_k ∈ [−Σ_j F_max,jk, Σ_j F_max,jk]. Sharing u_k in proportion to the robots' limits keeps
  every robot in its box: the bound is *achieved* by feasible forces (the orientation is left
  free). ``hold_orientation=True`` adds the two linear constraints Σ_j r_j × f_j = 0 and
  Σ_j r_j · f_j = 0 (zero moment at every θ), so θ stays at 0: an achievable trajectory of the
  full plant that also holds the desired orientation; its cost minus the bound's is the price
  of the orientation (zero when all robots have equal limits and the grasp points are centred).

The solution is re-simulated through the true plant (RK4, the same events) and its velocities
checked against the solver's (feasibility), and the limits against the forces. The solver's
optimality tolerance (Clarabel: duality gap ≤ 1e-8 absolute + 1e-8 relative, on the problem it
is given, whose errors are in units of max(1 mm/s, max|ẋ_des|/10) and summed over the samples)
is reported as ``gap_tol``; the
certified bound is ``value − gap_tol``.

Box limits only: the forces of a polytope run may leave the box, so this oracle is no bound for
it — :mod:`da3c_opt.evaluation.oracle_polytope` solves the same programme
(:func:`solve_program`) on polygons. For arms under box saturation, whose limits depend on the
trajectory, the oracle takes the per-step limits *logged in the run it is compared with*
(``limits_from_run``), i.e. it answers "the best with this run's limit schedule".
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array
from da3c_opt.errors import InfeasibleError, InvalidInputError, SolverError

OBJECTIVES = ("abs", "rms")
#: Clarabel's default absolute and relative duality-gap tolerances
_GAP_ABS = 1e-8
_GAP_REL = 1e-8
#: [m/s] smallest velocity unit inside the solver (mm/s)
_SCALE = 1e-3


@dataclass(frozen=True)
class OracleResult:
    """One oracle solve.

    Attributes:
        objective: ``"abs"`` (mean |·|) or ``"rms"``.
        hold_orientation: zero-moment constraints on (θ held at 0) or off (orientation free).
        status: the solver's status (``"optimal"``).
        value: the optimal objective, mean over the N samples of Σ_axes ℓ [m/s] or [m²/s²].
        gap_tol: [same unit] the solver's duality-gap tolerance at this value.
        forces: (N, K, 2) [N] per-robot forces (last row zero: it acts after the last sample).
        xdot: (N, 3) true object velocity re-simulated under ``forces``; pose: (N, 3).
        t: (N,) [s]; xdot_des: (N, 3); F_max: (N, K, 2) the limits used.
        solve_time: [s] wall clock of the solver (machine-dependent).
        solver: the CVXPY solver that solved it.
        tau, tau_max: arms only — the joint torques the forces need along the oracle's own
            path and their limits (``torque_ratio_max`` of the metrics), else ``None``.
    """

    objective: str
    hold_orientation: bool
    status: str
    value: float
    gap_tol: float
    forces: FloatArray
    xdot: FloatArray
    pose: FloatArray
    t: FloatArray
    xdot_des: FloatArray
    F_max: FloatArray
    solve_time: float
    solver: str = "CLARABEL"
    #: arms only: (N, K, n) [N m] τ = bias + Jᵀ F along the oracle's own path, (K, n) τmax
    tau: FloatArray | None = None
    tau_max: FloatArray | None = None

    # the fields controller_metrics reads, so the oracle is scored like any controller
    @property
    def xdot_team_ref(self) -> FloatArray:
        return self.xdot_des

    @property
    def F_nominal(self) -> FloatArray:
        return self.forces

    @property
    def F_applied(self) -> FloatArray:
        return self.forces

    @property
    def active(self) -> Any:
        return np.ones(self.forces.shape[:2], dtype=bool)

    messages = 0  # centralised: no bus (it knows everything in advance)
    bytes = 0


def _plant_params_per_step(sc: Any, n: int, k0: int = 0) -> list[Any]:
    """The true plant's PhysicalParams in force during steps k0 … k0+n−1 (events due by t_k)."""
    from da3c_opt.team.plant import PlanarObjectPlant

    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points)
    events = [e for e in sc.events if e.kind in ("mass", "inertia", "friction")]
    out, i = [], 0
    for k in range(k0, k0 + n):
        while i < len(events) and events[i].t <= k * sc.dt + 1e-12:
            plant.set_param(events[i].kind, events[i].value)
            i += 1
        out.append(plant.params)
    return out


def translational_maps(sc: Any, n_steps: int, k0: int = 0) -> tuple[FloatArray, FloatArray]:
    """Per-step (φ_k, γ_k) (n_steps − 1,) of v_{k+1} = φ_k v_k + γ_k u_k, k = k0 …, either axis.

    Probed from the simulator's own plant step (RK4, zero-order hold) with v = 1, u = 0 and
    v = 0, u = 1: exact for the linear translational dynamics (not a re-derivation).
    """
    from dataclasses import replace

    from da3c_opt.team.plant import PlanarObjectPlant

    params = _plant_params_per_step(sc, n_steps - 1, k0)
    cache: dict[Any, tuple[float, float]] = {}
    phi = np.empty(n_steps - 1)
    gam = np.empty(n_steps - 1)
    zero = np.zeros((2, 2))  # two robots at the object origin (no moment)
    for k, p in enumerate(params):
        if p not in cache:
            plant = PlanarObjectPlant(sc.object, np.zeros((2, 2)))
            plant.params = replace(p)
            plant.xdot = np.array([1.0, 0.0, 0.0])
            plant.step(zero, sc.dt)
            f_phi = float(plant.xdot[0])
            plant.xdot = np.zeros(3)
            plant.pose = np.zeros(3)
            plant.step(np.array([[0.5, 0.0], [0.5, 0.0]]), sc.dt)
            cache[p] = (f_phi, float(plant.xdot[0]))
        phi[k], gam[k] = cache[p]
    return phi, gam


def limits_from_run(run: Any) -> FloatArray:
    """(N, K, 2) [N] per-step limits of a run: its logged F_max, zero where a robot is off."""
    act = np.asarray(run.active, dtype=bool)[:, :, None]
    return np.where(act, np.asarray(run.F_max, dtype=float), 0.0)


def solve_oracle(
    sc: Any,
    xdot_des: FloatArray,
    F_max: FloatArray,
    xdot0: FloatArray | None,
    objective: str = "abs",
    hold_orientation: bool = False,
    solver: str = "CLARABEL",
    k0: int = 0,
) -> OracleResult:
    """Solve the oracle problem (module docstring) for scenario ``sc``.

    Args:
        sc: the scenario (true object, events, dt, grasp points).
        xdot_des: (N, 3) desired velocity on the run's samples t_k = k dt.
        F_max: (N, K, 2) [N] per-robot, per-axis limits at each step (0: robot off).
        xdot0: (3,) initial object velocity (the run's ``xdot[0]``); ``None``: free (the
            oracle picks it too — a lower bound for a window that starts mid-run, whatever
            state a controller reaches it in).
        k0: index of the first sample (t = k0 dt; the events are at absolute times).
        objective: ``"abs"`` (LP, mean |·|) or ``"rms"`` (QP, mean square).
        hold_orientation: add the zero-moment constraints (θ ≡ 0).
        solver: a CVXPY solver name (default Clarabel).

    Raises:
        InvalidInputError: bad objective or shapes. SolverError: the solver did not reach
        optimality. InfeasibleError: the re-simulated plant disagrees with the solver's model.
    """
    import cvxpy as cp

    d_full = as_array(xdot_des, "xdot_des", ndim=2, shape=(None, 3))
    N = d_full.shape[0]
    L = as_array(F_max, "F_max", ndim=3, shape=(N, None, 2))
    if np.any(L < 0.0):
        raise InvalidInputError("F_max", "non-negative limits")
    K = L.shape[1]
    g = np.asarray(sc.team.grasp_points, dtype=float)
    if g.shape != (K, 2):
        raise InvalidInputError("F_max", f"{g.shape[0]} robots (the scenario's), got {K}")

    def forces_program(_: int) -> tuple[Any, list[Any], Any]:
        if hold_orientation:
            fx, fy = cp.Variable((N - 1, K)), cp.Variable((N - 1, K))
            tot: Any = cp.hstack(
                [cp.sum(fx, axis=1, keepdims=True), cp.sum(fy, axis=1, keepdims=True)]
            )
            cons = [
                cp.abs(fx) <= L[:-1, :, 0],
                cp.abs(fy) <= L[:-1, :, 1],
                fy @ g[:, 0] - fx @ g[:, 1] == 0.0,
                fx @ g[:, 0] + fy @ g[:, 1] == 0.0,
            ]
            return tot, cons, lambda: np.stack([np.asarray(fx.value), np.asarray(fy.value)], -1)
        u = cp.Variable((N - 1, 2))
        tot = np.maximum(L[:-1].sum(axis=1), 1e-300)
        share = L[:-1] / tot[:, None, :]  # proportional sharing keeps every robot in its box
        return u, [cp.abs(u) <= L[:-1].sum(axis=1)], lambda: share * np.asarray(u.value)[:, None]

    def project(F: FloatArray) -> FloatArray:
        return np.clip(F, -L, L)  # the solver's bounds hold to its tolerance

    return solve_program(
        sc, d_full, xdot0, forces_program, project, objective, solver, k0, L, hold_orientation
    )


def solve_program(
    sc: Any,
    d_full: FloatArray,
    xdot0: FloatArray | None,
    forces_program: Any,
    project: Any,
    objective: str,
    solver: str,
    k0: int,
    F_max: FloatArray,
    hold_orientation: bool,
    weights: tuple[float, float] = (1.0, 1.0),
) -> OracleResult:
    """The oracle's programme on any convex per-step force set: the one implementation of the
    dynamics, the objective, the solve, the re-simulation check and the result.

    ``forces_program(N)`` returns ``(u, constraints, forces)``: the total force expression
    (N − 1, 2) [N], the force-set constraints and a callable giving the per-robot forces
    (N − 1, K, 2) after the solve; ``project`` maps those onto the force sets (the solver's
    constraints hold to its tolerance). ``weights`` (2,) weigh the axes x, y in the objective
    (``(1, 0)``: the bound on x alone). ``F_max`` (N, K, 2) [N] is stored for the metrics.
    """
    import cvxpy as cp

    if objective not in OBJECTIVES:
        raise InvalidInputError("objective", f"one of {OBJECTIVES}", objective)
    N = d_full.shape[0]
    v0 = None if xdot0 is None else as_array(xdot0, "xdot0", ndim=1, shape=(3,))
    w = np.asarray(weights, dtype=float)
    if w.shape != (2,) or np.any(w < 0.0) or not np.any(w > 0.0):
        raise InvalidInputError("weights", "two non-negative axis weights, not both 0", weights)
    phi, gam = translational_maps(sc, N, k0)
    d = d_full[:, :2]
    v = cp.Variable((N, 2))
    u, cons, forces_of = forces_program(N)
    cons = ([] if v0 is None else [v[0] == v0[:2]]) + list(cons)
    cons.append(v[1:] == cp.multiply(phi[:, None], v[:-1]) + cp.multiply(gam[:, None], u))
    # velocity unit inside the solver: mm/s, or a tenth of the largest desired speed if larger,
    # so the objective is neither tiny (against the absolute tolerance) nor huge (conditioning)
    scale = max(_SCALE, 0.1 * float(np.max(np.abs(d))))
    e = (v - d) / scale
    if np.any(w != 1.0):  # (equal weights: the very problem of the box oracle, unweighted)
        e = cp.multiply(e, np.tile(w if objective == "abs" else np.sqrt(w), (N, 1)))
    cost = cp.sum(cp.abs(e)) if objective == "abs" else cp.sum_squares(e)
    prob = cp.Problem(cp.Minimize(cost), cons)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise SolverError(f"oracle: {exc}", backend="cvxpy", solver=solver) from None
    dt_solve = time.perf_counter() - t0
    if prob.status != cp.OPTIMAL or prob.value is None:
        raise SolverError(
            f"oracle: solver status {prob.status}",
            backend="cvxpy",
            solver=solver,
            status=prob.status,
        )
    K = F_max.shape[1]
    forces = np.zeros((N, K, 2))
    forces[:-1] = np.asarray(forces_of())
    forces = project(forces)
    start = np.zeros(3)
    start[:2] = np.asarray(v.value)[0] if v0 is None else v0[:2]
    if v0 is not None:
        start[2] = v0[2]
    xdot, pose = resimulate(sc, forces, start, k0)
    err = float(np.max(np.abs(xdot[:, :2] - np.asarray(v.value))))
    # the solver meets its equality constraints to ~1e-8 (relative); over tens of thousands of
    # steps of a slow plant (viscous friction: time constant 100 s) that adds up to ~1e-6
    if err > 1e-6 + 1e-5 * float(np.max(np.abs(xdot[:, :2]))):
        raise InfeasibleError("oracle", f"re-simulated velocity differs by {err:.3g} m/s")
    unit = (scale if objective == "abs" else scale**2) / N
    value = float(prob.value) * unit
    return OracleResult(
        objective=objective,
        hold_orientation=hold_orientation,
        status=str(prob.status),
        value=value,
        gap_tol=(_GAP_ABS + _GAP_REL * abs(float(prob.value))) * unit,
        forces=forces,
        xdot=xdot,
        pose=pose,
        t=(k0 + np.arange(N)) * sc.dt,
        xdot_des=d_full,
        F_max=F_max,
        solve_time=dt_solve,
        solver=solver,
    )


def resimulate(
    sc: Any, forces: FloatArray, xdot0: FloatArray, k0: int = 0
) -> tuple[FloatArray, FloatArray]:
    """True-plant velocity and pose (N, 3) under the forces (N, K, 2) from step k0, events as
    in the run (the pose starts at 0: only its offsets are used)."""
    from da3c_opt.team.plant import PlanarObjectPlant

    N = forces.shape[0]
    plant = PlanarObjectPlant(sc.object, sc.team.grasp_points, xdot0=xdot0)
    params = _plant_params_per_step(sc, N, k0)
    xdot = np.empty((N, 3))
    pose = np.empty((N, 3))
    for k in range(N):
        plant.params = params[k]
        xdot[k] = plant.xdot
        pose[k] = plant.pose
        plant.step(forces[k], sc.dt)
    return xdot, pose


def oracle_for_run(
    sc: Any,
    run: Any,
    objective: str = "abs",
    hold_orientation: bool = False,
    t_from: float | None = None,
    t_to: float | None = None,
) -> OracleResult:
    """The oracle on the same samples, desired reference, start and limits as ``run``.

    With a window [t_from, t_to) [s] the oracle covers only those samples and its start
    velocity is free: a lower bound on any controller's deviation over that window.
    """
    if t_from is None and t_to is None:
        return solve_oracle(
            sc,
            run.xdot_des,
            limits_from_run(run),
            run.xdot[0],
            objective=objective,
            hold_orientation=hold_orientation,
        )
    t = np.asarray(run.t)
    sel = np.flatnonzero((t >= (t_from or 0.0) - 1e-12) & (t < (t_to or np.inf) - 1e-12))
    if sel.size < 2:
        raise InvalidInputError("t_from", "a window of at least two samples", t_from)
    a, b = int(sel[0]), int(sel[-1]) + 1
    return solve_oracle(
        sc,
        run.xdot_des[a:b],
        limits_from_run(run)[a:b],
        None,
        objective=objective,
        hold_orientation=hold_orientation,
        k0=a,
    )
