"""Force-manipulability Jacobian: the derivative of Mandel(M^f) with respect to q.

The WFME matrix (paper ``M^f_k``, the equation after ``eqn:null_space_geometry_tracking``) is

    M^f = (J W² Jᵀ)⁻¹,   W = diag(1 / tau_max)                       [N²]

and the force-manipulability Jacobian (the paper's unlabelled ``\\mathcal{J}^f_{M_k}`` equation,
written there with n-mode tensor products) is, column by column,

    ∂(M^f)⁻¹/∂q_j = ∂J/∂q_j W² Jᵀ + J W² ∂Jᵀ/∂q_j
    ∂M^f/∂q_j     = −M^f (∂(M^f)⁻¹/∂q_j) M^f
    𝒥[:, j]       = mandel(∂M^f/∂q_j)                               (k, n), k = m(m+1)/2

with the project's Mandel order (:func:`da3c_opt.geometry.spd.mandel`). Units: [N²/rad] (or
[N²/m] for a prismatic joint).

Backends (a registry, :func:`available_backends`):

* ``"numeric"`` (default): one pinocchio Jacobian, then ∂J/∂q_j in closed form from the columns
  of J (serial chain, world-aligned frame: for j <= i, ∂v_i/∂q_j = ω_j × v_i and
  ∂ω_i/∂q_j = ω_j × ω_i; for j > i, ∂v_i/∂q_j = ω_i × v_j and ∂ω_i/∂q_j = 0; prismatic joints
  have ω = 0), all vectorised. Falls back to ``"pinocchio"`` for non-serial trees.
* ``"pinocchio"``: ∂J/∂q_j from :meth:`RobotModel.jacobian_derivatives` (pinocchio's Jacobian time
  variation along e_j, n calls): slower, kept as the reference.
* ``"casadi"``: symbolic kinematics from the robot's URDF (:mod:`da3c_opt.symbolic.kinematics`),
  M^f and the formula above in CasADi SX, evaluated interpreted.
* ``"generated"``: the same CasADi function emitted as C, compiled and cached
  (:func:`da3c_opt.symbolic.codegen.compile_function`); interpreted, with one warning, when no C
  compiler is available.

Singular J W² Jᵀ (M^f undefined) raises :class:`UnboundedError` unless ``damping`` λ > 0 is
given, in which case M^f = (J W² Jᵀ + λ² I)⁻¹ (the same damping as
:func:`da3c_opt.geometry.ellipsoids.wfme_matrix`). No path ever returns NaN.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import InvalidInputError, UnboundedError, UnknownNameError
from da3c_opt.geometry.spd import mandel_index_arrays
from da3c_opt.robots.model import RobotModel

#: Relative eigenvalue threshold below which J W² Jᵀ counts as singular (as in ``wfme_matrix``).
SINGULAR_TOL = 1e-14


@dataclass(frozen=True)
class ForceManipulability:
    """M^f and its Jacobian at one configuration.

    Attributes:
        matrix: (m, m) WFME matrix M^f [N²].
        jacobian: (k, n) force-manipulability Jacobian 𝒥, column j = mandel(∂M^f/∂q_j).
        task_jacobian: (m, n) task rows of the world-aligned Jacobian.
        rows: the task rows used.
        damping: the damping λ used [1/N] (0: none).
        backend: the backend that computed it.
    """

    matrix: FloatArray
    jacobian: FloatArray
    task_jacobian: FloatArray
    rows: tuple[int, ...]
    damping: float
    backend: str


# ----------------------------------------------------------------------------- helpers
def _sqnorm(X: FloatArray) -> float:
    x = X.ravel()
    return float(x @ x)


def _check_singular(A: FloatArray, M: FloatArray, lam: float) -> None:
    """Raise :class:`UnboundedError` unless A = J W² Jᵀ + λ² I (PSD by construction) is safely
    positive definite.

    Fast certificate: cond₂(A) <= ‖A‖_F ‖A⁻¹‖_F < 1/SINGULAR_TOL accepts; otherwise the smallest
    eigenvalue decides (relative to the largest).
    """
    cert = _sqnorm(A) * _sqnorm(M) * SINGULAR_TOL * SINGULAR_TOL  # Python floats: inf, no trap
    if math.isfinite(cert) and cert < 1.0:
        return
    eig = np.linalg.eigvalsh(0.5 * (A + A.T))
    if not np.isfinite(eig).all():
        raise UnboundedError("q", "J W² Jᵀ is not finite at this configuration")
    if eig[0] <= SINGULAR_TOL * max(float(eig[-1]), 0.0):
        what = "J W² Jᵀ + damping² I" if lam > 0.0 else "J W² Jᵀ"
        raise UnboundedError(
            "q",
            f"{what} is singular at this configuration: M^f is undefined "
            "(pass damping > 0 to regularise)",
        )
    if not (np.isfinite(M).all()):  # pragma: no cover - eigenvalues fine but inverse failed
        raise UnboundedError("q", "M^f is not finite at this configuration")


def _from_dJ(
    J: FloatArray, dJ: FloatArray, tau: FloatArray, lam: float
) -> tuple[FloatArray, FloatArray]:
    """M^f (m, m) and 𝒥 (k, n) from the task Jacobian J (m, n) and dJ (m, n, n) with
    dJ[r, j, i] = ∂J[r, i]/∂q_j.

    With B = M^f J W² (m, n): M^f (∂J/∂q_j W² Jᵀ) M^f = (M^f ∂J/∂q_j) Bᵀ =: P_j, and
    ∂M^f/∂q_j = −(P_j + P_jᵀ); 𝒥[:, j] = mandel of that, read straight from P. Both products
    are single 2-D matrix products (no batched small matmuls).
    """
    m, n = J.shape
    JW2 = J / (tau * tau)  # J W²   (m, n)
    A = J @ JW2.T
    if lam > 0.0:
        A = A + lam * lam * np.eye(m)
    A = 0.5 * (A + A.T)
    M: FloatArray
    try:
        M = np.asarray(np.linalg.inv(A), dtype=np.float64)
    except np.linalg.LinAlgError:
        M = np.full(A.shape, np.inf)
    _check_singular(A, M, lam)
    M = 0.5 * (M + M.T)
    B = M @ JW2  # (m, n)
    MdJ = M @ dJ.reshape(m, n * n)  # (m, n*n): [r, (j, i)]
    P = (MdJ.reshape(m * n, n) @ B.T).reshape(m, n, m)  # [r, j, s] = (M dJ_j Bᵀ)[r, s]
    r, c, w = mandel_index_arrays(m)
    Jm = (P[r, :, c] + P[c, :, r]) * (-w[:, None])  # (k, n)
    return M, Jm


_SERIAL: dict[int, tuple[Any, bool]] = {}


def _is_serial(robot: Any) -> bool:
    """True if joint i's parent is joint i-1 for every joint and all joints are 1-DoF R/P."""
    model = robot.model
    hit = _SERIAL.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    parents = list(model.parents)
    ok = all(parents[i] == i - 1 for i in range(1, model.njoints))
    kinds = ("RX", "RY", "RZ", "PX", "PY", "PZ", "RevoluteUnaligned", "PrismaticUnaligned")
    for i in range(1, model.njoints):
        if model.joints[i].shortname() not in {"JointModel" + k for k in kinds}:
            ok = False
    _SERIAL[id(model)] = (model, ok)  # the reference keeps id(model) from being reused
    return ok


_C1 = np.array([1, 2, 0])
_C2 = np.array([2, 0, 1])


@cache
def _row_plan(n: int, rows: tuple[int, ...]) -> tuple[Any, Any, Any, Any, Any]:
    r = np.array(rows)
    lin_pos = np.flatnonzero(r < 3)
    ang_pos = np.flatnonzero(r >= 3)
    up = np.triu(np.ones((n, n), dtype=bool))  # [j, i] True where j <= i
    return r[lin_pos], r[ang_pos] - 3, lin_pos, ang_pos, up


def task_jacobian_derivatives_serial(J6: FloatArray, rows: tuple[int, ...]) -> FloatArray:
    """∂J/∂q for rows ``rows`` of a serial chain's world-aligned Jacobian, shape (m, n, n) with
    entry [r, j, i] = ∂J[rows[r], i]/∂q_j (m = len(rows)).

    J6 (6, n) has columns J_i = [v_i; ω_i] (ω_i = 0 for prismatic joints). For j <= i:
    ∂v_i/∂q_j = ω_j × v_i, ∂ω_i/∂q_j = ω_j × ω_i; for j > i: ∂v_i/∂q_j = ω_i × v_j,
    ∂ω_i/∂q_j = 0 (joint j lies beyond joint i and moves only the point, not axis i).
    """
    n = J6.shape[1]
    lin, ang, lin_pos, ang_pos, up = _row_plan(n, rows)
    v = J6[:3]
    w = J6[3:]
    out = np.empty((len(rows), n, n))  # [row, j, i]
    if lin.size:
        X = w[_C1[lin]][:, :, None] * v[_C2[lin]][:, None, :]
        X -= w[_C2[lin]][:, :, None] * v[_C1[lin]][:, None, :]  # (ω_j × v_i)_row
        out[lin_pos] = np.where(up, X, X.transpose(0, 2, 1))  # j > i: (ω_i × v_j) = X[i, j]
    if ang.size:
        Y = w[_C1[ang]][:, :, None] * w[_C2[ang]][:, None, :]
        Y -= w[_C2[ang]][:, :, None] * w[_C1[ang]][:, None, :]  # (ω_j × ω_i)_row
        out[ang_pos] = np.where(up, Y, 0.0)
    return out


def jacobian_derivatives_serial(J6: FloatArray) -> FloatArray:
    """∂J/∂q_j of all six rows, shape (n, 6, n) with [j] = ∂J/∂q_j (the layout of
    :meth:`RobotModel.jacobian_derivatives`)."""
    return task_jacobian_derivatives_serial(J6, (0, 1, 2, 3, 4, 5)).transpose(1, 0, 2)


# ----------------------------------------------------------------------------- backends
BackendFn = Callable[
    [Any, FloatArray, tuple[int, ...], float], tuple[FloatArray, FloatArray, FloatArray]
]


def _numeric(
    robot: Any, q: FloatArray, rows: tuple[int, ...], lam: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    if not _is_serial(robot):
        return _pinocchio(robot, q, rows, lam)
    J6 = robot.jacobian(q)
    J = J6[list(rows)]
    M, Jm = _from_dJ(J, task_jacobian_derivatives_serial(J6, rows), robot.tau_max, lam)
    return M, Jm, J


def _pinocchio(
    robot: Any, q: FloatArray, rows: tuple[int, ...], lam: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r = list(rows)
    J = robot.jacobian(q)[r]
    dJ = robot.jacobian_derivatives(q)[:, r, :].transpose(1, 0, 2)  # (m, n, n)
    M, Jm = _from_dJ(J, np.ascontiguousarray(dJ), robot.tau_max, lam)
    return M, Jm, J


# symbolic backends: built lazily (casadi import and the chain build happen on first use)
_FUNCS: dict[tuple[str, tuple[int, ...], bool], Any] = {}
_EVALS: dict[tuple[int, str, tuple[int, ...], bool], tuple[str, _Evaluator]] = {}
_FUNCS_LOCK = threading.RLock()


def symbolic_key(robot: Any, rows: tuple[int, ...]) -> str:
    """Cache key of a robot's symbolic function: hash of URDF text + end-effector frame + rows.

    ``tau_max`` and the damping are *inputs* of the function, so robots that differ only in
    their torque limits (:meth:`RobotModel.with_tau_max`) share one function.
    """
    h = hashlib.sha256()
    h.update(robot.urdf_text.encode())
    h.update(b"\0" + robot.ee_frame.encode())
    h.update(b"\0" + ",".join(str(i) for i in rows).encode())
    return h.hexdigest()[:16]


def force_manipulability_function(
    robot: Any, rows: Sequence[int] | None = None, generated: bool = False
) -> Any:
    """The CasADi function ``(q (n), tau_max (n), damping (1)) -> (J (m,n), A (m,m), M (m,m),
    Jm (k,n))`` with A = J W² Jᵀ + λ² I, M = A⁻¹ and Jm the force-manipulability Jacobian,
    built symbolically (SX) from the robot's URDF; with ``generated`` its compiled C copy.
    Cached per :func:`symbolic_key`."""
    r = robot.rows(rows)
    return _function(symbolic_key(robot, r), robot, r, generated)


def _function(key: str, robot: Any, rows: tuple[int, ...], generated: bool) -> Any:
    fkey = (key, rows, generated)
    f = _FUNCS.get(fkey)
    if f is not None:
        return f
    with _FUNCS_LOCK:
        f = _FUNCS.get(fkey)
        if f is not None:
            return f
        if generated:
            from da3c_opt.symbolic.codegen import compile_function

            f = compile_function(_function(key, robot, rows, False))
        else:
            from da3c_opt.symbolic.kinematics import build_force_manipulability_function

            f = build_force_manipulability_function(robot, rows, name=f"da3c_fmj_{key}")
        _FUNCS[fkey] = f
    return f


class _Evaluator:
    """Low-overhead evaluation of a CasADi function through ``Function.buffer()``: inputs are
    copied into preallocated arrays, outputs written into preallocated arrays (one set per
    thread), avoiding the DM conversions of ``f(...)`` (tens of µs)."""

    def __init__(self, f: Any) -> None:
        self.f = f
        self.shapes = [tuple(f.size_out(i)) for i in range(f.n_out())]
        self.local = threading.local()

    def _slots(self) -> Any:
        slots = getattr(self.local, "slots", None)
        if slots is None:
            f = self.f
            sizes = [f.nnz_in(i) for i in range(f.n_in())] + [
                f.nnz_out(i) for i in range(f.n_out())
            ]
            # one contiguous slab, inputs then outputs (disjoint views): one dot product over
            # it checks that everything in and out of the call is finite
            slab = np.zeros(sum(sizes))
            views = np.split(slab, np.cumsum(sizes)[:-1])
            ins, outs = views[: f.n_in()], views[f.n_in() :]
            buf, trigger = f.buffer()
            for i, a in enumerate(ins):
                buf.set_arg(i, a.data)
            for i, a in enumerate(outs):
                buf.set_res(i, a.data)
            slots = (buf, trigger, ins, outs, slab)
            self.local.slots = slots
        return slots

    def __call__(self, *args: Any) -> list[FloatArray]:
        _buf, trigger, ins, outs, _slab = self._slots()
        for a, x in zip(ins, args, strict=True):
            a[:] = x
        trigger()
        return [o.reshape(s, order="F").copy() for o, s in zip(outs, self.shapes, strict=True)]

    def jacobian_only(self, q: FloatArray, tau: FloatArray, lam: float) -> FloatArray | None:
        """The force-manipulability Jacobian alone, (k, n) (:func:`force_manipulability_jacobian`).

        q (n,), tau (n,) and lam are copied into the input buffers (no validation: the caller
        checked type and shape). Returns ``None`` — and the caller takes the fully checked
        path — unless everything in and out of the call (q, tau, J, A = J W² Jᵀ + λ² I,
        M = A⁻¹, the Jacobian) is finite and the conditioning certificate of
        :func:`_check_singular` accepts A. The checks are three dot products on the buffers
        (an overflow in them only sends a valid call to the slow path, never lets a bad one
        through).
        """
        _buf, trigger, ins, outs, slab = self._slots()
        ins[0][:] = q
        ins[1][:] = tau
        ins[2][0] = lam
        trigger()
        A = outs[1]
        M = outs[2]
        cert = float(A.dot(A)) * float(M.dot(M)) * (SINGULAR_TOL * SINGULAR_TOL)  # no trap
        if not (math.isfinite(slab.dot(slab)) and cert < 1.0):  # cert NaN: not < 1
            return None
        return outs[3].reshape(self.shapes[3], order="F").copy()


def _evaluator(robot: Any, rows: tuple[int, ...], generated: bool) -> _Evaluator:
    text = robot.urdf_text
    ekey = (id(text), robot.ee_frame, rows, generated)
    hit = _EVALS.get(ekey)
    if hit is not None and hit[0] is text:
        return hit[1]
    ev = _Evaluator(_function(symbolic_key(robot, rows), robot, rows, generated))
    _EVALS[ekey] = (text, ev)  # holding the text keeps its id from being reused
    return ev


def _symbolic(generated: bool) -> BackendFn:
    def run(
        robot: Any, q: FloatArray, rows: tuple[int, ...], lam: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        J, A, M, Jm = _evaluator(robot, rows, generated)(q, robot.tau_max, lam)
        _check_singular(A, M, lam)
        if not np.isfinite(Jm).all():  # pragma: no cover - M finite implies Jm finite
            raise UnboundedError("q", "the force-manipulability Jacobian is not finite here")
        return 0.5 * (M + M.T), Jm, J

    return run


_BACKENDS: dict[str, BackendFn] = {
    "numeric": _numeric,
    "pinocchio": _pinocchio,
    "casadi": _symbolic(False),
    "generated": _symbolic(True),
}


def available_backends() -> list[str]:
    """Names accepted by ``backend``: numeric, pinocchio, casadi, generated."""
    return list(_BACKENDS)


# ----------------------------------------------------------------------------- public API
def force_manipulability(
    robot: Any,
    q: Any,
    rows: Sequence[int] | None = None,
    backend: str = "numeric",
    damping: float = 0.0,  # [1/N]
) -> ForceManipulability:
    """M^f and the force-manipulability Jacobian 𝒥 at ``q`` (see module doc).

    Args:
        robot: a :class:`da3c_opt.robots.RobotModel`.
        q: (n,) joint configuration [rad] / [m].
        rows: task rows of the 6×n world-aligned Jacobian (default ``robot.task_rows``:
            x, y for planar arms, x, y, z otherwise).
        backend: ``"numeric"`` (default), ``"pinocchio"``, ``"casadi"`` or ``"generated"``.
        damping: λ >= 0 [1/N]; M^f = (J W² Jᵀ + λ² I)⁻¹. 0: raise at singularities.

    Raises:
        InvalidInputError: q of the wrong size or not finite, bad rows, negative damping.
        UnknownNameError: unknown backend.
        UnboundedError: J W² Jᵀ singular and ``damping`` is 0.
    """
    if not isinstance(backend, str) or backend not in _BACKENDS:
        raise UnknownNameError("backend", str(backend), list(_BACKENDS))
    if not isinstance(robot, RobotModel):
        raise InvalidInputError("robot", "a da3c_opt.robots.RobotModel", robot)
    qv = robot._q(q)
    r = robot.rows(rows)
    lam = as_positive_scalar(damping, "damping", allow_zero=True)
    M, Jm, J = _BACKENDS[backend](robot, qv, r, lam)
    return ForceManipulability(
        matrix=M, jacobian=Jm, task_jacobian=J, rows=r, damping=lam, backend=backend
    )


def force_manipulability_jacobian(
    robot: Any,
    q: Any,
    rows: Sequence[int] | None = None,
    backend: str = "numeric",
    damping: float = 0.0,  # [1/N]
) -> FloatArray:
    """The force-manipulability Jacobian 𝒥 (k, n), k = m(m+1)/2 (paper ``\\mathcal{J}^f_{M_k}``).

    Column j is ``mandel(∂M^f/∂q_j)`` with M^f = (J W² Jᵀ)⁻¹ [N²]. Arguments and errors as in
    :func:`force_manipulability`.

    For ``"casadi"`` and ``"generated"`` a lean path skips what the Jacobian alone does not
    need (the copies of J, A, M and the :class:`ForceManipulability` record): q, given as a
    float ndarray of length n, goes straight into the function's input buffer and its
    finiteness, with the singularity certificate, is checked by scalar products on the
    buffers (:meth:`_Evaluator.jacobian_only`). Anything that does not pass — q of another
    type, shape or not finite, explicit rows, an ill-conditioned A — takes the
    full path of :func:`force_manipulability`, which raises the same errors as before. Same
    numbers either way (the same compiled function).
    """
    if (
        rows is None
        and type(backend) is str
        and (backend == "generated" or backend == "casadi")
        and type(damping) is float
        and 0.0 <= damping < math.inf
        and type(q) is np.ndarray
        and q.dtype == np.float64
        and isinstance(robot, RobotModel)
        and q.shape == (robot.n,)
    ):
        rr = robot.task_rows
        ev = _EVALS.get((id(robot.urdf_text), robot.ee_frame, rr, backend == "generated"))
        if ev is not None and ev[0] is robot.urdf_text:
            Jm = ev[1].jacobian_only(q, robot.tau_max, damping)
            if Jm is not None:
                return Jm
    return force_manipulability(robot, q, rows, backend, damping).jacobian


__all__ = [
    "ForceManipulability",
    "available_backends",
    "force_manipulability",
    "force_manipulability_function",
    "force_manipulability_jacobian",
    "jacobian_derivatives_serial",
    "task_jacobian_derivatives_serial",
    "symbolic_key",
]
