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
import threading
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_positive_scalar
from da3c_opt.errors import UnboundedError, UnknownNameError
from da3c_opt.geometry.spd import mandel_unchecked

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
def _check_singular(A: FloatArray, lam: float) -> None:
    eig = np.linalg.eigvalsh(A)
    if not (eig[0] > SINGULAR_TOL * max(1.0, float(eig[-1]))) and lam == 0.0:
        raise UnboundedError(
            "q",
            "J W² Jᵀ is singular at this configuration: M^f is undefined "
            "(pass damping > 0 to regularise)",
        )
    if not np.isfinite(eig).all() or eig[0] <= 0.0:
        raise UnboundedError("q", "J W² Jᵀ + damping² I is not positive definite")


def _from_dJ(
    J: FloatArray, dJ: FloatArray, tau: FloatArray, lam: float
) -> tuple[FloatArray, FloatArray]:
    """M^f (m, m) and 𝒥 (k, n) from the task Jacobian J (m, n) and ∂J/∂q (n, m, n)."""
    m = J.shape[0]
    JW2 = J / (tau * tau)  # J W²   (m, n)
    A = J @ JW2.T
    if lam > 0.0:
        A = A + lam * lam * np.eye(m)
    A = 0.5 * (A + A.T)
    _check_singular(A, lam)
    M = np.linalg.inv(A)
    M = 0.5 * (M + M.T)
    dA = dJ @ JW2.T  # (n, m, m): ∂J/∂q_j W² Jᵀ
    dA = dA + np.swapaxes(dA, 1, 2)
    dM = -(M @ dA @ M)
    return M, mandel_unchecked(dM).T


_SERIAL: weakref.WeakKeyDictionary[Any, bool] = weakref.WeakKeyDictionary()


def _is_serial(robot: Any) -> bool:
    """True if joint i's parent is joint i-1 for every joint and all joints are 1-DoF R/P."""
    try:
        return _SERIAL[robot]
    except (KeyError, TypeError):
        pass
    model = robot.model
    parents = list(model.parents)
    ok = all(parents[i] == i - 1 for i in range(1, model.njoints))
    for i in range(1, model.njoints):
        nm = model.joints[i].shortname()
        if not (
            nm in ("JointModelRX", "JointModelRY", "JointModelRZ")
            or nm in ("JointModelPX", "JointModelPY", "JointModelPZ")
            or nm in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned")
        ):
            ok = False
    try:
        _SERIAL[robot] = ok
    except TypeError:  # pragma: no cover - unhashable robot object
        pass
    return ok


def jacobian_derivatives_serial(J6: FloatArray) -> FloatArray:
    """∂J/∂q_j (n, 6, n) of a serial chain's world-aligned point Jacobian J6 (6, n).

    Columns J_i = [v_i; ω_i] (ω_i = 0 for prismatic joints). For j <= i:
    ∂v_i/∂q_j = ω_j × v_i, ∂ω_i/∂q_j = ω_j × ω_i; for j > i: ∂v_i/∂q_j = ω_i × v_j, ∂ω_i/∂q_j = 0.
    """
    n = J6.shape[1]
    v = J6[:3].T  # (n, 3)
    w = J6[3:].T
    cvv = np.cross(w[:, None, :], v[None, :, :])  # [j, i] = ω_j × v_i     (n, n, 3)
    cww = np.cross(w[:, None, :], w[None, :, :])  # [j, i] = ω_j × ω_i
    lower = np.tri(n, dtype=bool).T[:, :, None]  # [j, i] True where j <= i
    dv = np.where(lower, cvv, np.swapaxes(cvv, 0, 1))  # j > i: ω_i × v_j = cvv[i, j]
    dw = np.where(lower, cww, 0.0)
    out = np.empty((n, 6, n))
    out[:, :3, :] = np.swapaxes(dv, 1, 2)  # [j, comp, i]
    out[:, 3:, :] = np.swapaxes(dw, 1, 2)
    return out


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
    dJ6 = jacobian_derivatives_serial(J6)
    r = list(rows)
    J = J6[r]
    M, Jm = _from_dJ(J, dJ6[:, r, :], robot.tau_max, lam)
    return M, Jm, J


def _pinocchio(
    robot: Any, q: FloatArray, rows: tuple[int, ...], lam: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r = list(rows)
    J = robot.jacobian(q)[r]
    dJ = robot.jacobian_derivatives(q)[:, r, :]
    M, Jm = _from_dJ(J, dJ, robot.tau_max, lam)
    return M, Jm, J


# symbolic backends: built lazily (casadi import and the chain build happen on first use)
_FUNCS: dict[tuple[str, str, tuple[int, ...], bool], Any] = {}
_FUNCS_LOCK = threading.Lock()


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


def force_manipulability_function(robot: Any, rows: Sequence[int] | None = None) -> Any:
    """The CasADi function ``(q (n), tau_max (n), damping (1)) -> (J (m,n), A (m,m), M (m,m),
    Jm (k,n))`` with A = J W² Jᵀ + λ² I, M = A⁻¹ and Jm the force-manipulability Jacobian,
    built symbolically (SX) from the robot's URDF. Cached per :func:`symbolic_key`."""
    r = robot.rows(rows)
    return _function(robot, r, generated=False)


def _function(robot: Any, rows: tuple[int, ...], generated: bool) -> Any:
    key = (symbolic_key(robot, rows), robot.ee_frame, rows, generated)
    f = _FUNCS.get(key)
    if f is not None:
        return f
    with _FUNCS_LOCK:
        f = _FUNCS.get(key)
        if f is not None:
            return f
        if generated:
            from da3c_opt.symbolic.codegen import compile_function

            f = compile_function(_function(robot, rows, False))
        else:
            from da3c_opt.symbolic.kinematics import build_force_manipulability_function

            f = build_force_manipulability_function(robot, rows, name=f"da3c_fmj_{key[0]}")
        _FUNCS[key] = f
    return f


def _symbolic(generated: bool) -> BackendFn:
    def run(
        robot: Any, q: FloatArray, rows: tuple[int, ...], lam: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        f = _function(robot, rows, generated)
        J, A, M, Jm = f(q, robot.tau_max, lam)
        A = np.array(A, dtype=float)
        _check_singular(0.5 * (A + A.T), lam)
        M = np.array(M, dtype=float)
        Jm = np.array(Jm, dtype=float)
        if not (np.isfinite(M).all() and np.isfinite(Jm).all()):  # pragma: no cover
            raise UnboundedError("q", "M^f is not finite at this configuration")
        return 0.5 * (M + M.T), Jm, np.array(J, dtype=float)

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
    """
    return force_manipulability(robot, q, rows, backend, damping).jacobian


__all__ = [
    "ForceManipulability",
    "available_backends",
    "force_manipulability",
    "force_manipulability_function",
    "force_manipulability_jacobian",
    "jacobian_derivatives_serial",
    "symbolic_key",
]
