"""The true plant and the desired references against independent ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control import ObjectParams, planar_object_accel
from da3c_opt.team.desired import circle_velocity, desired_reference
from da3c_opt.team.plant import PlanarObjectPlant
from da3c_opt.team.scenario import ObjectSpec, PhysicalParams, ReferenceSpec

GRASP = np.array([[0.25, 0.0], [-0.125, 0.2165], [-0.125, -0.2165]])


def _obj(mass: float = 20.0, inertia: float = 20.0, c: float = 0.2) -> ObjectSpec:
    return ObjectSpec(mass, inertia, c, "viscous", np.zeros(3))


def test_plant_accel_matches_control_object_model() -> None:
    rng = np.random.default_rng(1)
    plant = PlanarObjectPlant(_obj(), GRASP)
    params = ObjectParams(mass=20.0, inertia=20.0, mu_l=0.2, mu_r=0.2)
    for _ in range(20):
        v = rng.normal(size=3)
        f = rng.normal(size=(3, 2))
        th = rng.uniform(-np.pi, np.pi)
        w = plant.wrench(f, th)
        # independent moment: Σ r × f with r rotated by θ
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        r = GRASP @ R.T
        tau = float(np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]))
        np.testing.assert_allclose(w, [f[:, 0].sum(), f[:, 1].sum(), tau], atol=1e-12)
        np.testing.assert_allclose(plant.accel(v, w), planar_object_accel(params, v, w), atol=1e-12)


def test_plant_step_matches_analytic_solution() -> None:
    # constant total force through the centre (opposite moments cancel): v(t) exact
    m, mu = 20.0, 3.0
    plant = PlanarObjectPlant(_obj(m, 20.0, mu), np.zeros((2, 2)), xdot0=np.array([0.1, -0.2, 0.0]))
    f = np.array([[1.0, 0.5], [0.5, -0.25]])
    F = f.sum(axis=0)
    dt, n = 0.002, 2500
    for _ in range(n):
        plant.step(f, dt)
    t = n * dt
    v_exact = F / mu + (np.array([0.1, -0.2]) - F / mu) * np.exp(-mu * t / m)
    np.testing.assert_allclose(plant.xdot[:2], v_exact, rtol=1e-9, atol=1e-12)
    x_exact = F / mu * t + (np.array([0.1, -0.2]) - F / mu) * m / mu * (1 - np.exp(-mu * t / m))
    np.testing.assert_allclose(plant.pose[:2], x_exact, rtol=1e-8, atol=1e-12)


def test_plant_rotation_energy_free_spin() -> None:
    # no friction, no force: ω constant, θ grows linearly
    plant = PlanarObjectPlant(_obj(c=0.0), GRASP, xdot0=np.array([0.0, 0.0, 0.3]))
    for _ in range(1000):
        plant.step(np.zeros((3, 2)), 0.002)
    assert plant.xdot[2] == pytest.approx(0.3, abs=1e-14)
    assert plant.pose[2] == pytest.approx(0.6, rel=1e-12)


def test_set_param_and_load_friction() -> None:
    obj = ObjectSpec(20.0, 20.0, 0.2, "load", np.zeros(3))
    plant = PlanarObjectPlant(obj, GRASP)
    plant.set_param("mass", 30.0)
    assert plant.params.mu_l == pytest.approx(0.2 * 9.81 * 30.0)  # friction follows the load
    plant.set_param("friction", 0.1)
    assert plant.params.mu_l == pytest.approx(0.1 * 9.81 * 30.0)


def test_circle_reference_input_reproduces_circle() -> None:
    spec = ReferenceSpec(kind="circle", radius=0.1, rate=np.pi / 6)
    nom = PhysicalParams(16.0, 16.0, 25.0, 25.0)
    ref = desired_reference(spec, nom, 0.002, 6001, np.zeros(3))
    # integrate the nominal reference model x'' = A* x' + B* F* with RK4-free fine Euler
    M = np.array([16.0, 16.0, 16.0])
    D = np.array([25.0, 25.0, 25.0])
    v = ref.xdot_des[0].copy()
    for k in range(6000):
        v = v + 0.002 * (ref.F_ref[k] - D * v) / M
    assert np.max(np.abs(v - ref.xdot_des[-1])) < 5e-5
    # the pose is the integral of the velocity (finite differences)
    pos, vel, acc = circle_velocity(spec, ref.t)
    np.testing.assert_allclose(np.gradient(pos[:, 0], ref.t)[1:-1], vel[1:-1, 0], atol=1e-7)
    np.testing.assert_allclose(np.gradient(vel[:, 1], ref.t)[1:-1], acc[1:-1, 1], atol=1e-7)
    assert np.max(np.abs(np.hypot(pos[:, 0] + 0.1, pos[:, 1]) - 0.1)) < 1e-12


def test_force_reference_closed_form_matches_rk4() -> None:
    spec = ReferenceSpec(
        kind="force",
        amplitude=np.array([4.0, 4.0, 0.0]),
        omega=np.array([0.4, 0.3, 0.0]),
        phase=np.array([0.0, 0.3, 0.0]),
    )
    nom = PhysicalParams(16.0, 16.0, 31.4, 0.0)  # µ_r = 0: the frictionless branch too
    dt, n = 0.01, 2001
    ref = desired_reference(spec, nom, dt, n, np.array([0.05, 0.0, 0.01]))
    M = np.array([16.0, 16.0, 16.0])
    D = np.array([31.4, 31.4, 0.0])

    def f(t: float, v: np.ndarray) -> np.ndarray:
        F = spec.amplitude * np.sin(spec.omega * t + spec.phase)
        return (F - D * v) / M

    v = np.array([0.05, 0.0, 0.01])
    for k in range(n - 1):
        t = k * dt
        k1 = f(t, v)
        k2 = f(t + dt / 2, v + dt / 2 * k1)
        k3 = f(t + dt / 2, v + dt / 2 * k2)
        k4 = f(t + dt, v + dt * k3)
        v = v + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(ref.xdot_des[-1], v, atol=1e-9)
