"""Object model, grasp maps, reference model, Lyapunov equation, ideal gains, RBF features."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control import (
    ObjectParams,
    RBFConfig,
    ReferenceModel,
    grasp_wrench_map,
    ideal_gains,
    input_matrix,
    lyapunov_function,
    planar_object_accel,
    rbf_features,
    solve_lyapunov,
    spatial_object_accel,
    team_matrices,
)
from da3c_opt.control.object_model import nonlinear_term
from da3c_opt.errors import InfeasibleError, InvalidInputError

TRUE = ObjectParams(20.0, 20.0, 0.2, 0.2)


def test_planar_accel_equals_spatial_restricted(rng):
    spatial = ObjectParams(20.0, np.diag([3.0, 4.0, 20.0]), 0.2, 0.2, gravity=(0.0, 0.0, 0.0))
    for _ in range(20):
        v = rng.normal(size=3)
        w = rng.normal(size=3)
        a2 = planar_object_accel(TRUE, v, w)
        a6 = spatial_object_accel(spatial, [v[0], v[1], 0, 0, 0, v[2]], [w[0], w[1], 0, 0, 0, w[2]])
        np.testing.assert_allclose(a2, a6[[0, 1, 5]], atol=1e-14)
        np.testing.assert_allclose(a6[[2, 3, 4]], 0.0, atol=1e-14)


def test_spatial_dynamics_free_fall_and_euler_equation(rng):
    obj = ObjectParams(2.0, np.diag([1.0, 2.0, 3.0]), 0.0, 0.0)
    np.testing.assert_allclose(spatial_object_accel(obj, np.zeros(6), np.zeros(6))[:3], obj.gravity)
    # torque-free Euler equations I ω̇ + ω × I ω = 0 conserve |I ω| and the energy ωᵀ I ω / 2
    om = np.array([0.3, -0.2, 0.5])
    inertia = obj.inertia_matrix
    L0, E0 = np.linalg.norm(inertia @ om), om @ inertia @ om
    dt = 1e-4
    for _ in range(2000):  # RK2 on ω̇
        k1 = spatial_object_accel(obj, np.r_[0, 0, 0, om], np.zeros(6))[3:]
        k2 = spatial_object_accel(obj, np.r_[0, 0, 0, om + 0.5 * dt * k1], np.zeros(6))[3:]
        om = om + dt * k2
    assert abs(np.linalg.norm(inertia @ om) - L0) < 1e-8
    assert abs(om @ inertia @ om - E0) < 1e-8
    assert np.linalg.norm(om - np.array([0.3, -0.2, 0.5])) > 1e-2  # it did precess


def test_grasp_map_is_dual_to_velocity_constraint(rng):
    """G_k F is the object wrench of force F at r_k, and G_kᵀ ẋ_o = v_o + ω_o × r_k."""
    for _ in range(20):
        r = rng.normal(size=3)
        F = rng.normal(size=3)
        G = grasp_wrench_map(r, planar=False)
        np.testing.assert_allclose(G @ F, np.r_[F, np.cross(r, F)], atol=1e-14)
        xo = rng.normal(size=6)
        np.testing.assert_allclose(G.T @ xo, xo[:3] + np.cross(xo[3:], r), atol=1e-14)
        G6 = grasp_wrench_map(r, planar=False, wrench=True)
        tau = rng.normal(size=3)
        np.testing.assert_allclose(G6 @ np.r_[F, tau], np.r_[F, np.cross(r, F) + tau], atol=1e-14)
        r2 = r[:2]
        G2 = grasp_wrench_map(r2, planar=True)
        tau_z = np.cross(np.r_[r2, 0.0], np.r_[F[:2], 0.0])[2]
        np.testing.assert_allclose(G2 @ F[:2], [F[0], F[1], tau_z], atol=1e-14)
    with pytest.raises(InvalidInputError):
        grasp_wrench_map([1.0, 2.0, 3.0], planar=True)


def test_reference_model_matrices_and_input():
    nominal = TRUE.scaled(0.8)
    ref = ReferenceModel.from_params(nominal, planar=True)
    np.testing.assert_allclose(np.diag(ref.A_star), [-0.16 / 16, -0.16 / 16, -0.16 / 16])
    np.testing.assert_allclose(np.diag(ref.B_star), [1 / 16, 1 / 16, 1 / 16])
    v, a = np.array([0.1, -0.2, 0.05]), np.array([0.01, 0.02, -0.03])
    np.testing.assert_allclose(ref.accel(v, ref.reference_input(v, a)), a, atol=1e-15)
    sp = ReferenceModel.from_params(ObjectParams(2.0, np.diag([1.0, 2.0, 3.0]), 0.5, 0.1), False)
    x = np.array([0.1, 0.2, 0.3, 0.4, -0.5, 0.6])
    a6 = np.array([0.1, 0.0, -0.1, 0.2, 0.0, 0.1])
    F = sp.reference_input(x, a6)
    np.testing.assert_allclose(sp.accel(x, F, sp.n_cg(x)), a6, atol=1e-13)
    # N_cg = [−m g; ω × I ω]
    np.testing.assert_allclose(sp.n_cg(x)[:3], [0.0, 0.0, 2.0 * 9.81])
    # the nominal model with its N_cg is the physical object (gravity, gyroscopic term)
    np.testing.assert_allclose(
        sp.accel(x, F, sp.n_cg(x)),
        spatial_object_accel(sp.nominal, x, F),
        atol=1e-13,
    )


def test_non_hurwitz_and_bad_params():
    with pytest.raises(InvalidInputError) as info:
        ReferenceModel.from_params(ObjectParams(1.0, 1.0, 0.0, 0.1), True)
    assert info.value.argument == "nominal.mu_l"
    with pytest.raises(InvalidInputError) as info:
        ReferenceModel.from_params(ObjectParams(1.0, 1.0, 0.1, 0.0), True)
    assert info.value.argument == "nominal.mu_r"
    with pytest.raises(InvalidInputError) as info:
        solve_lyapunov(np.diag([-1.0, 0.5]), np.eye(2))
    assert info.value.argument == "A_star"
    for kwargs, name in [
        (dict(mass=0.0, inertia=1.0, mu_l=0.1, mu_r=0.1), "mass"),
        (dict(mass=1.0, inertia=-1.0, mu_l=0.1, mu_r=0.1), "inertia"),
        (dict(mass=1.0, inertia=np.diag([1.0, -1.0, 1.0]), mu_l=0.1, mu_r=0.1), "inertia"),
        (dict(mass=1.0, inertia=1.0, mu_l=-0.1, mu_r=0.1), "mu_l"),
        (dict(mass=np.nan, inertia=1.0, mu_l=0.1, mu_r=0.1), "mass"),
    ]:
        with pytest.raises(InvalidInputError) as info:
            ObjectParams(**kwargs)
        assert info.value.argument == name


def test_lyapunov_solution(rng):
    for d in (3, 6):
        M = rng.normal(size=(d, d))
        A = -(M @ M.T) - 0.1 * np.eye(d) + 0.3 * (M - M.T)
        Q = np.eye(d) + 0.1 * np.ones((d, d))
        P = solve_lyapunov(A, Q)
        np.testing.assert_allclose(P @ A + A.T @ P, -Q, atol=1e-10)
        assert np.all(np.linalg.eigvalsh(P) > 0)
    e = np.array([1.0, 2.0])
    K = np.array([[1.0, 0.0], [0.0, 2.0]])
    assert lyapunov_function(e, np.eye(2), [(K, 2.0)]) == pytest.approx(5.0 + 2.5)


def test_ideal_gains_satisfy_matching_conditions():
    nominal = TRUE.scaled(0.8)
    grasps = [[0.5, 0.0], [-0.25, 0.4], [-0.25, -0.4]]
    A, Bk = team_matrices(TRUE, grasps, planar=True)
    ref = ReferenceModel.from_params(nominal, True)
    gains = ideal_gains(A, Bk, ref.A_star, ref.B_star)
    As, Bs = ref.A_star, ref.B_star
    np.testing.assert_allclose(
        A + sum(B @ g.K_x.T for B, g in zip(Bk, gains, strict=True)), As, atol=1e-14
    )
    np.testing.assert_allclose(
        sum(B @ g.K_r.T for B, g in zip(Bk, gains, strict=True)), Bs, atol=1e-14
    )
    np.testing.assert_allclose(
        -sum(B @ g.K_n.T for B, g in zip(Bk, gains, strict=True)), Bs, atol=1e-14
    )
    for B, g in zip(Bk, gains, strict=True):
        np.testing.assert_allclose(Bs @ g.K_f.T, B, atol=1e-14)
    np.testing.assert_allclose(Bk[0], input_matrix(TRUE, grasps[0], True))
    # a single planar robot cannot produce an arbitrary wrench: no ideal gains
    with pytest.raises(InfeasibleError):
        ideal_gains(A, Bk[:1], ref.A_star, ref.B_star)


def test_rbf_features_formula():
    cfg = RBFConfig(centres=[[0.0, 0.0], [0.1, -0.1]], widths=[0.05, 0.2], input_indices=(0, 1))
    x = np.array([0.02, -0.03, 0.7])
    expect = [
        np.exp(-(0.02**2 + 0.03**2) / (2 * 0.05**2)),
        np.exp(-((0.02 - 0.1) ** 2 + (-0.03 + 0.1) ** 2) / (2 * 0.2**2)),
        1.0,
    ]
    np.testing.assert_allclose(rbf_features(cfg, x), expect, rtol=1e-14)
    grid = RBFConfig.grid([-0.1, -0.1], [0.1, 0.1], [3, 3], input_indices=(0, 1))
    assert grid.n_features == 10 and grid.centres.shape == (9, 2)
    with pytest.raises(InvalidInputError) as info:
        RBFConfig(centres=[[0.0, 0.0]], widths=0.0)
    assert info.value.argument == "rbf.widths"


def test_nonlinear_term_planar_is_zero():
    assert np.all(nonlinear_term(TRUE, [1.0, 2.0, 3.0], planar=True) == 0.0)
