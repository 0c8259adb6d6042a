"""The null-space manipulability term of a planar arm (m = 2) as a CasADi SX function.

The symbolic twin of :meth:`da3c_opt.team.arms.PlanarArmTeam._null_space`, i.e. of
:func:`da3c_opt.manipulability.tracking.nullspace_tracking_velocity` with zero task velocity, a
spherical nominal ellipsoid M_t = I and the options arms.py uses (``scale="volume"``,
``metric="affine"``, ``projection="projected"``, ``wfme_damping=1e-4`` and the relative damping
``manip_damping`` of (𝒥 N)'s pseudo-inverse that arms.py passes, ``PlanarArmTeam.MANIP_DAMPING``):
the second term of ``eqn:null_space_geometry_tracking``,

    q̇_N = N (𝒥_a N)^†_damped K_M e,     N = I − J⁺J,  J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹,

where, for the WFME M = A⁻¹, A = J W² Jᵀ + λ_f² I (W = diag(1/τmax)), tracking.py's eigen-
decompositions reduce to 2×2 closed forms (identical in exact arithmetic, accurate in floating
point):

* error e = mandel(logm(M^-½ M_t' M^-½)) with the volume-scaled target M_t' = √det M · I, i.e.
  logm(B), B = A / √det A (det B = 1). With dev(X) = X − tr(X)/2 I and
  h = ‖eigenvalue of dev(B)‖ = sinh r (B's eigenvalues e^±r): logm(B) = asinh(h)/h · dev(B);
* whitened Jacobian 𝒥_a[:, j] = mandel(M^-½ ∂M/∂q_j M^-½) = mandel(−M^½ ∂A/∂q_j M^½),
  ∂A/∂q_j = ∂J/∂q_j W² Jᵀ + J W² ∂Jᵀ/∂q_j (∂J/∂q by CasADi AD of the symbolic chain), and
  M^½ = (M + √det M I) / √(tr M + 2 √det M) (2×2 SPD);
* damped pseudo-inverse with λ_N = manip_damping · σ_max(𝒥_a N), σ_max² the largest
  eigenvalue of the 3×3 G = (𝒥_a N)(𝒥_a N)ᵀ by the trigonometric closed form; q̇_N = 0 when
  σ_max <= 1e-300.

``ok`` is 0 where tracking.py raises (a non-finite ellipsoid error).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from da3c_opt.geometry.spd import SQRT2
from da3c_opt.manipulability.tracking import WFME_DAMPING
from da3c_opt.symbolic.kinematics import build_chain


def _inv_sym2(a: Any, b: Any, c: Any) -> tuple[Any, Any, Any]:
    """Inverse (a', b', c') of the symmetric [[a, b], [b, c]] by the adjugate."""
    det = a * c - b * b
    return c / det, -b / det, a / det


def _lambda_max3(G: Any) -> Any:
    """Largest eigenvalue of a symmetric 3×3 SX matrix (trigonometric closed form)."""
    p1 = G[0, 1] * G[0, 1] + G[0, 2] * G[0, 2] + G[1, 2] * G[1, 2]
    q = (G[0, 0] + G[1, 1] + G[2, 2]) / 3.0
    d0, d1, d2 = G[0, 0] - q, G[1, 1] - q, G[2, 2] - q
    p = ca.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0)
    ps = ca.if_else(p > 0, p, 1.0)
    B = (G - q * ca.SX.eye(3)) / ps
    r = ca.fmin(ca.fmax(ca.det(B) / 2.0, -1.0), 1.0)
    return ca.if_else(p > 0, q + 2.0 * p * ca.cos(ca.acos(r) / 3.0), q)


def null_space_function(robot: Any, manip_damping: float, name: str = "da3c_arm_null_space") -> Any:
    """``(q (n), tau_max (n), damping, gain) -> (dq_N (n), ok)`` of a planar ``robot`` (a
    :class:`RobotModel` with task rows (0, 1)): q [rad], τmax [N m], λ [m] of J⁺, K_M [1/s];
    ``manip_damping`` [-] the relative damping of (𝒥 N)'s pseudo-inverse (module docstring)."""
    chain = build_chain(robot.urdf_text, robot.ee_frame)
    n = chain.n
    q = chain.q
    tau = ca.SX.sym("tau_max", n)
    lam = ca.SX.sym("damping")
    gain = ca.SX.sym("gain")
    J = chain.jacobian[0:2, :]
    W2 = 1.0 / (tau * tau)
    JW2 = J @ ca.diag(W2)
    lf2 = WFME_DAMPING * WFME_DAMPING
    A = JW2 @ J.T
    a, b, c = A[0, 0] + lf2, A[0, 1], A[1, 1] + lf2
    # error: logm(A / √det A) = asinh(h)/h · dev(A)/√det A (module docstring)
    dev0 = 0.5 * (a - c)
    rad = ca.sqrt(dev0 * dev0 + b * b)  # = h √det A
    sdet = ca.sqrt(a * c - b * b)
    h = rad / sdet
    k = ca.if_else(rad > 0, ca.asinh(h) / ca.if_else(rad > 0, rad, 1.0), 1.0 / sdet)
    err = [k * dev0, -k * dev0, SQRT2 * (k * b)]  # Mandel order (0,0), (1,1), (0,1)
    # M^½ of M = A⁻¹
    m0, m1, m2 = _inv_sym2(a, b, c)
    sm = ca.sqrt(m0 * m2 - m1 * m1)
    den = ca.sqrt(m0 + m2 + 2.0 * sm)
    Sh = ca.vertcat(ca.horzcat(m0 + sm, m1), ca.horzcat(m1, m2 + sm)) / den
    dJ = ca.jacobian(ca.vec(J), q)  # (2n, n), column-major vec
    cols = []
    for j in range(n):
        dJj = ca.reshape(dJ[:, j], 2, n)
        dA = dJj @ JW2.T
        dA = dA + dA.T
        W = -(Sh @ dA @ Sh)
        cols.append(ca.vertcat(W[0, 0], W[1, 1], SQRT2 * W[0, 1]))
    Ja = ca.horzcat(*cols)  # (3, n)
    # N = I − J⁺J, J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹
    G2 = J @ J.T
    i0, i1, i2 = _inv_sym2(G2[0, 0] + lam * lam, G2[0, 1], G2[1, 1] + lam * lam)
    Jp = J.T @ ca.vertcat(ca.horzcat(i0, i1), ca.horzcat(i1, i2))
    Nul = ca.SX.eye(n) - Jp @ J
    Am = Ja @ Nul
    G = Am @ Am.T
    smax = ca.sqrt(ca.fmax(_lambda_max3(G), 0.0))
    lamN = manip_damping * smax
    v = ca.vertcat(*err) * gain
    y = ca.solve(G + lamN * lamN * ca.SX.eye(3), v)  # (𝒥N)(𝒥N)ᵀ + λ_N² I is SPD
    dqN = ca.if_else(smax > 1e-300, Nul @ (Am.T @ y), ca.SX.zeros(n))
    e2 = err[0] * err[0] + err[1] * err[1] + err[2] * err[2]
    ok = e2 < float("inf")
    return ca.Function(
        name,
        [q, tau, lam, gain],
        [ca.densify(dqN), ok],
        ["q", "tau_max", "damping", "gain"],
        ["dq_null", "ok"],
    )


__all__ = ["null_space_function"]
