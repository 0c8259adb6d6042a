"""Null-space force-manipulability tracking, velocity law (``eqn:null_space_geometry_tracking``).

The paper (Sec. III-B) writes

    q̇ = J⁺ ẋ + (I − J⁺ J) (𝒥^{f†})ᵀ K_M vec(Log_{M^f}(M_t))

with 𝒥^f the (k, n) force-manipulability Jacobian (column j = mandel(∂M^f/∂q_j), k = m(m+1)/2).
``(𝒥^†)ᵀ`` is (k, n) and cannot multiply the (k,) vector vec(Log): the dimensions require 𝒥^†
(n, k), which is also what the descent direction asks for — to first order δM ≈ 𝒥 δq, so
δq = 𝒥^† vec(Log) is the least-squares joint step that moves M^f toward M_t along the geodesic
(Jaquier et al.'s code uses 𝒥^† as well). This module implements 𝒥^†.

Choices where the paper is silent (see ``docs/manipulability.md``):

* **Target scale** (``scale``). The nominal ellipsoid is unitless (l_x = 1) while M^f carries N².
  Default ``"volume"``: the target is rescaled at every call to the current WFME's determinant,
  M_t ← (det M^f / det M_t)^{1/m} M_t, so only the *shape* (orientation and aspect ratio) is
  tracked and the null-space motion is not asked for volume it cannot deliver. The affine-invariant
  distance to that rescaled target is then the shape distance min_s δ(M^f, s M_t) (the rescaling
  minimises it over s), and the step descends it. A float ``scale`` demands a force instead: the
  target's longest semi-axis is set to ``scale`` [N]. ``"none"`` uses M_t as given [N²].
* **Metric** (``metric``). Default ``"affine"``: the error and the Jacobian are expressed in the
  affine-invariant metric at M^f (whitened by M^{f −1/2}):
  error v = mandel(log(M^{-1/2} M_t M^{-1/2})), column j = mandel(M^{-1/2} ∂M/∂q_j M^{-1/2}).
  Then vᵀ 𝒥 q̇ is exactly −½ d/dt δ²(M^f, M_t), so the step is a descent direction of the
  affine-invariant distance, and the gain is unitless
  per second for any robot (N² or kN² alike). ``"euclidean"`` is the paper's literal form (plain
  Mandel vectors of Log and ∂M/∂q), whose gain carries 1/N².
* **Null-space step** (``projection``). ``"projected"`` (default): q̇_N = N (𝒥 N)^† K v — the
  least-squares step restricted to the null space, which guarantees vᵀ 𝒥 q̇_N >= 0 (no increase of
  the distance to first order from the null-space term). ``"paper"``: q̇_N = N 𝒥^† K v, the literal
  equation, which projects an unconstrained step and can lose the descent property.
* **Damping**: every pseudo-inverse is damped (SVD, σ / (σ² + λ²)) so a singular J or 𝒥 gives a
  finite step, never NaN. ``damping`` [m] applies to J; ``manip_damping`` (relative to σ_max of the
  matrix being inverted) to 𝒥 and 𝒥 N.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_positive_scalar, as_spd, as_vector
from da3c_opt.errors import Da3cError, InvalidInputError, UnknownNameError
from da3c_opt.geometry.spd import _distance, _log_map, _mandel, mandel_index_arrays
from da3c_opt.linalg import damped_pinv
from da3c_opt.manipulability.jacobian import force_manipulability
from da3c_opt.robots.model import RobotModel

METRICS = ("affine", "euclidean")
PROJECTIONS = ("projected", "paper")


#: default λ_f [1/N] of the WFME M^f = (J W² Jᵀ + λ_f² I)⁻¹ (singular J stays finite)
WFME_DAMPING = 1e-4


def _check_robot(robot: Any) -> RobotModel:
    if not isinstance(robot, RobotModel):
        raise UnknownNameError("robot", type(robot).__name__, ["RobotModel"])
    return robot


def _sqrt_inv(M: FloatArray) -> FloatArray:
    w, V = np.linalg.eigh(M)
    return np.asarray((V / np.sqrt(w)) @ V.T, dtype=float)


def scale_target(M_target: Any, M_current: Any, scale: str | float = "volume") -> FloatArray:
    """The nominal task ellipsoid M_t (unitless) scaled to carry N² like the WFME.

    Args:
        M_target: (m, m) SPD nominal task ellipsoid (``eqn:nominal_task_ellipsoid``).
        M_current: (m, m) SPD current WFME M^f [N²].
        scale: ``"volume"`` — (det M^f / det M_t)^{1/m} M_t, same volume as the WFME, only the
            shape is tracked; a positive float F [N] — the longest semi-axis becomes F
            (M_t · F² / λ_max(M_t)); ``"none"`` — M_t unchanged (already in N²).

    Returns:
        (m, m) SPD scaled target [N²].
    """
    Mc = as_spd(M_current, "M_current")
    Mt = as_spd(M_target, "M_target", Mc.shape[0])
    return _scale_target(Mt, Mc, _check_scale(scale))


def _check_scale(scale: Any) -> str | float:
    """``"volume"``, ``"none"`` or a positive force [N] (validated)."""
    if isinstance(scale, str):
        if scale in ("volume", "none"):
            return scale
        raise UnknownNameError("scale", scale, ["volume", "none", "<force [N]>"])
    return as_positive_scalar(scale, "scale")


# SPD handling for matrices this module built itself: ``as_spd`` of a valid SPD matrix returns
# its symmetrised copy 0.5 (A + Aᵀ); the kernels (``_scale_target`` and the geometry module's
# ``_log_map``, ``_distance``, ``_mandel``) take that copy as given (computed once per step,
# ``_sym``) and skip the symmetry / eigenvalue checks.
def _sym(A: FloatArray) -> FloatArray:
    """0.5 (A + Aᵀ): what :func:`as_spd` returns for a valid (m, m) SPD matrix A."""
    return 0.5 * (A + A.T)


def _scale_target(Mt: FloatArray, Mc: FloatArray, scale: str | float) -> FloatArray:
    """The kernel of :func:`scale_target` for symmetric SPD Mt, Mc (symmetrised, as
    ``as_spd`` returns them) and a validated ``scale``."""
    if scale == "volume":
        m = Mt.shape[0]
        _, ld_c = np.linalg.slogdet(Mc)
        _, ld_t = np.linalg.slogdet(Mt)
        return np.asarray(Mt * np.exp((ld_c - ld_t) / m), dtype=float)
    if scale == "none":
        return Mt
    F = float(scale)
    return np.asarray(Mt * (F * F / np.linalg.eigvalsh(Mt)[-1]), dtype=float)


@dataclass(frozen=True)
class TrackingTerms:
    """Everything one tracking step needs, evaluated at one configuration.

    Attributes:
        J: (m, n) task Jacobian [m/rad].
        J_pinv: (n, m) damped pseudo-inverse of J (``None`` when not asked for: the QP).
        null_projector: (n, n) I − J⁺J (``None`` with it).
        M: (m, m) WFME M^f [N²].
        M_target: (m, m) scaled target [N²] (see :func:`scale_target`).
        manip_jacobian: (k, n) force-manipulability Jacobian in the chosen metric
            (``"affine"``: unitless per rad; ``"euclidean"``: N²/rad).
        error: (k,) Mandel vector of Log_{M^f}(M_t) in the chosen metric.
        distance: affine-invariant distance δ(M^f, M_t) (unitless).
        metric: ``"affine"`` or ``"euclidean"``.
    """

    J: FloatArray
    J_pinv: FloatArray | None
    null_projector: FloatArray | None
    M: FloatArray
    M_target: FloatArray
    manip_jacobian: FloatArray
    error: FloatArray
    distance: float
    metric: str


def tracking_terms(
    robot: RobotModel,
    q: Any,
    M_target: Any,
    damping: float = 1e-3,
    rows: Sequence[int] | None = None,
    *,
    scale: str | float = "volume",
    metric: str = "affine",
    jacobian_backend: str = "numeric",
    wfme_damping: float = WFME_DAMPING,
) -> TrackingTerms:
    """Evaluate J, J⁺, I − J⁺J, M^f, the scaled target, 𝒥 and the error at q.

    Args:
        robot: the robot.
        q: (n,) joint positions [rad].
        M_target: (m, m) SPD nominal task ellipsoid (unitless unless ``scale="none"``).
        damping: damping λ [m] of J⁺ = Jᵀ(J Jᵀ + λ² I)⁻¹ (>= 0).
        rows: task rows of the 6×n Jacobian (default ``robot.task_rows``).
        scale, metric: see the module docstring.
        jacobian_backend: backend of :func:`force_manipulability`.
        wfme_damping: λ_f [1/N] of M^f = (J W² Jᵀ + λ_f² I)⁻¹, so a singular J gives a large but
            finite WFME (never NaN); 1e-4 changes M^f by < 0.5 % at the built-in robots' home poses.
    """
    rb = _check_robot(robot)
    qv = as_vector(q, "q", rb.n)
    lam = as_positive_scalar(damping, "damping", allow_zero=True)
    if metric not in METRICS:
        raise UnknownNameError("metric", str(metric), list(METRICS))
    r = rb.rows(rows)
    Mt0 = as_spd(M_target, "M_target", len(r))
    lam_f = as_positive_scalar(wfme_damping, "wfme_damping", allow_zero=True)
    sc = _check_scale(scale)
    return _tracking_terms(rb, qv, Mt0, lam, r, sc, metric, jacobian_backend, lam_f)


def _tracking_terms(
    rb: RobotModel,
    qv: FloatArray,
    Mt0: FloatArray,
    lam: float | None,
    r: tuple[int, ...],
    scale: str | float,
    metric: str,
    jacobian_backend: str,
    lam_f: float,
) -> TrackingTerms:
    """:func:`tracking_terms` on validated arguments (Mt0 symmetrised SPD, as ``as_spd``
    returns it; ``scale`` from :func:`_check_scale`), with no re-validation of the
    matrices built here (M^f, the scaled target). ``lam=None``: no pseudo-inverse (and no SVD),
    for callers that do not read it (the QP)."""
    m = len(r)
    fm = force_manipulability(rb, qv, rows=r, backend=jacobian_backend, damping=lam_f)
    J = np.asarray(fm.task_jacobian, dtype=float)
    Jp = N = None
    if lam is not None:
        Jp = damped_pinv(J, lam)
        N = np.eye(rb.n) - Jp @ J
    M = np.asarray(fm.matrix, dtype=float)
    Ms = _sym(M)  # as_spd(M), once
    Mt = _scale_target(Mt0, Ms, scale)
    jac = np.asarray(fm.jacobian, dtype=float)
    L = _log_map(Ms, _sym(Mt))
    if metric == "affine":
        S = _sqrt_inv(M)
        err = _mandel(S @ L @ S)  # = mandel(logm(M^-½ M_t M^-½))
        rr, cc, w = mandel_index_arrays(m)
        dM = np.zeros((rb.n, m, m))  # ∂M/∂q_j, unmandel of every column at once
        vals = jac.T / w
        dM[:, rr, cc] = vals
        dM[:, cc, rr] = vals
        jac = _mandel(S @ dM @ S).T
        dist = float(np.linalg.norm(err))  # δ(M, M_t) = ‖logm(M^-½ M_t M^-½)‖_F
    else:
        err = _mandel(_sym(L))  # = mandel(L)
        dist = _distance(Ms, _sym(Mt))
    if not math.isfinite(float(err @ err)):  # an ill-conditioned M^f (never NaN downstream)
        raise Da3cError(
            f"force-manipulability tracking at q = {qv.tolist()}: the WFME is numerically "
            "singular (non-finite ellipsoid error); raise wfme_damping"
        )
    return TrackingTerms(
        J=J,
        J_pinv=Jp,
        null_projector=N,
        M=M,
        M_target=Mt,
        manip_jacobian=np.asarray(jac, dtype=float),
        error=np.asarray(err, dtype=float),
        distance=dist,
        metric=metric,
    )


def gain_vector(gain: Any, k: int) -> FloatArray:
    """K_M as a (k,) diagonal: a scalar >= 0 or a (k,) vector of entries >= 0."""
    g = as_array(gain, "gain")
    if g.ndim == 0:
        g = np.full(k, float(g))
    elif g.shape != (k,):
        raise InvalidInputError("gain", f"a scalar or shape ({k},), got {g.shape}", gain)
    if np.any(g < 0):
        raise InvalidInputError("gain", "non-negative entries", gain)
    return np.asarray(g, dtype=float)


@dataclass(frozen=True)
class TrackingStep:
    """One evaluation of the velocity law.

    Attributes:
        dq: (n,) joint velocity q̇ = q̇_task + q̇_null [rad/s].
        dq_task: (n,) J⁺ ẋ [rad/s].
        dq_null: (n,) null-space term [rad/s].
        distance: affine-invariant distance δ(M^f, M_t) before the step (unitless).
        M: (m, m) WFME [N²]; M_target: (m, m) scaled target [N²].
        task_residual: ‖J q̇ − ẋ‖ [m/s] (non-zero only through damping).
    """

    dq: FloatArray
    dq_task: FloatArray
    dq_null: FloatArray
    distance: float
    M: FloatArray
    M_target: FloatArray
    task_residual: float


def null_space_step(
    terms: TrackingTerms, gain_k: FloatArray, projection: str, manip_damping: float
) -> FloatArray:
    """The null-space term q̇_N of ``eqn:null_space_geometry_tracking`` (see module docstring)."""
    N = terms.null_projector
    assert N is not None
    jac = terms.manip_jacobian
    v = gain_k * terms.error
    if projection == "projected":
        A = jac @ N
    elif projection == "paper":
        A = jac
    else:
        raise UnknownNameError("projection", str(projection), list(PROJECTIONS))
    smax = float(np.linalg.norm(A, 2)) if A.size else 0.0
    if smax <= 1e-300:
        return np.zeros(N.shape[0])
    return np.asarray(N @ (damped_pinv(A, manip_damping * smax) @ v), dtype=float)


def tracking_velocity_step(
    robot: RobotModel,
    q: Any,
    xdot_task: Any,
    M_target: Any,
    gain: Any,
    damping: float = 1e-3,
    rows: Sequence[int] | None = None,
    *,
    scale: str | float = "volume",
    metric: str = "affine",
    projection: str = "projected",
    manip_damping: float = 0.05,
    jacobian_backend: str = "numeric",
    wfme_damping: float = WFME_DAMPING,
) -> TrackingStep:
    """Velocity law ``eqn:null_space_geometry_tracking`` with its diagnostics.

    q̇ = J⁺ ẋ + (I − J⁺J) 𝒥^† K_M vec(Log_{M^f}(M_t))   (𝒥^†, not (𝒥^†)ᵀ: module docstring).

    Args:
        robot: the robot.
        q: (n,) joint positions [rad].
        xdot_task: (m,) task velocity ẋ [m/s] (rows ``rows``).
        M_target: (m, m) SPD nominal task ellipsoid (``eqn:nominal_task_ellipsoid``).
        gain: K_M, scalar or (k,) diagonal, >= 0 [1/s with ``metric="affine"``].
        damping: λ [m] of the damped J⁺ (>= 0).
        rows: task rows (default ``robot.task_rows``).
        scale: target scaling (:func:`scale_target`).
        metric: ``"affine"`` (default) or ``"euclidean"`` (paper's literal vectors).
        projection: ``"projected"`` (default, N (𝒥N)^†) or ``"paper"`` (N 𝒥^†).
        manip_damping: relative damping of 𝒥's pseudo-inverse (>= 0).
        jacobian_backend: backend of :func:`force_manipulability`.
        wfme_damping: λ_f [1/N] of the WFME (see :func:`tracking_terms`).

    Raises:
        InvalidInputError: wrong shapes, non-finite values, non-SPD target, negative gain.
    """
    rb = _check_robot(robot)
    terms = tracking_terms(
        rb,
        q,
        M_target,
        damping,
        rows,
        scale=scale,
        metric=metric,
        jacobian_backend=jacobian_backend,
        wfme_damping=wfme_damping,
    )
    xd = as_vector(xdot_task, "xdot_task", terms.J.shape[0])
    g = gain_vector(gain, terms.error.size)
    md = as_positive_scalar(manip_damping, "manip_damping", allow_zero=True)
    return _velocity_step(terms, xd, g, projection, md)


def _tracking_velocity_step(
    robot: RobotModel,
    q: FloatArray,
    xdot_task: FloatArray,
    M_target: FloatArray,
    gain_k: FloatArray,
    damping: float,
    rows: tuple[int, ...],
    *,
    scale: str | float = "volume",
    metric: str = "affine",
    projection: str = "projected",
    manip_damping: float = 0.05,
    jacobian_backend: str = "numeric",
    wfme_damping: float = WFME_DAMPING,
) -> TrackingStep:
    """The kernel of :func:`tracking_velocity_step` (``eqn:null_space_geometry_tracking``) on
    validated arguments, for callers that validated them once (the E5 loop): nothing is
    checked and the SPD matrices built inside are not re-validated.

    Args:
        robot: a :class:`RobotModel`.
        q: (n,) finite float64 joint positions [rad].
        xdot_task: (m,) finite float64 task velocity [m/s].
        M_target: (m, m) symmetric SPD target, e.g. ``as_spd(M)`` (the symmetrised copy).
        gain_k: (k,) float64 K_M diagonal >= 0 (:func:`gain_vector`).
        damping: λ >= 0 [m]; rows: validated task rows (``robot.rows(...)``).
        scale, metric, projection, manip_damping, jacobian_backend, wfme_damping: valid values
            (see :func:`tracking_velocity_step`).

    Raises:
        Da3cError: the WFME is numerically singular (non-finite error; never NaN).
    """
    terms = _tracking_terms(
        robot, q, M_target, damping, rows, scale, metric, jacobian_backend, wfme_damping
    )
    return _velocity_step(terms, xdot_task, gain_k, projection, manip_damping)


def _velocity_step(
    terms: TrackingTerms, xd: FloatArray, g: FloatArray, projection: str, md: float
) -> TrackingStep:
    assert terms.J_pinv is not None
    dq_task = terms.J_pinv @ xd
    dq_null = null_space_step(terms, g, projection, md)
    dq = dq_task + dq_null
    return TrackingStep(
        dq=dq,
        dq_task=dq_task,
        dq_null=dq_null,
        distance=terms.distance,
        M=terms.M,
        M_target=terms.M_target,
        task_residual=float(np.linalg.norm(terms.J @ dq - xd)),
    )


def nullspace_tracking_velocity(
    robot: RobotModel,
    q: Any,
    xdot_task: Any,
    M_target: Any,
    gain: Any = 1.0,
    rows: Sequence[int] | None = None,
    *,
    damping: float = 1e-3,
    **options: Any,
) -> FloatArray:
    """Joint velocity q̇ (n,) [rad/s] of ``eqn:null_space_geometry_tracking``.

    The same leading arguments, in the same order, as
    :func:`da3c_opt.manipulability.qp.nullspace_tracking_qp`; ``damping`` [m] is λ of
    J⁺ = Jᵀ(J Jᵀ + λ² I)⁻¹ and ``options`` are those of :func:`tracking_velocity_step`
    (``scale``, ``metric``, ``projection``, ``manip_damping``, ``jacobian_backend``,
    ``wfme_damping``); returns only q̇.
    """
    return tracking_velocity_step(robot, q, xdot_task, M_target, gain, damping, rows, **options).dq


__all__ = [
    "TrackingStep",
    "TrackingTerms",
    "gain_vector",
    "null_space_step",
    "nullspace_tracking_velocity",
    "scale_target",
    "tracking_terms",
    "tracking_velocity_step",
]
