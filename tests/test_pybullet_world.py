"""PyBullet world and spring-damper coupling: the measured force is what the physics transmits."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.bullet.coupling import SpringDamperCoupling  # noqa: E402
from da3c_opt.bullet.robot import PyBulletRobot  # noqa: E402
from da3c_opt.bullet.world import (  # noqa: E402
    PyBulletMissingError,
    PyBulletWorld,
    WorldConfig,
)
from da3c_opt.errors import Da3cError, InvalidInputError  # noqa: E402
from da3c_opt.robots import load  # noqa: E402


def test_viscous_friction_decays_velocity_as_the_paper_model():
    """With Coulomb friction off, a pushed object slows down as m v̇ = −µ_l v."""
    cfg = WorldConfig(object_mass=5.0, lateral_friction=0.0, viscous_linear=20.0)
    with PyBulletWorld(cfg) as w:
        p = w.pybullet
        for _ in range(50):  # let it settle on the surface
            w.step()
        p.resetBaseVelocity(w.object_id, [0.2, -0.1, 0.0], [0, 0, 0], physicsClientId=w.client)
        v0 = w.object_state().velocity[:2]
        n = 250
        for _ in range(n):
            w.apply_viscous_friction()
            w.step()
        v = w.object_state().velocity[:2]
    t = n * cfg.dt
    expected = v0 * (1.0 - cfg.dt * cfg.viscous_linear / cfg.object_mass) ** n  # explicit
    np.testing.assert_allclose(v, expected, rtol=1e-3, atol=1e-5)
    assert np.allclose(expected, v0 * np.exp(-20.0 / 5.0 * t), rtol=0.05)


def test_object_state_reports_pose_and_point_velocity():
    with PyBulletWorld(WorldConfig(object_start=(0.1, -0.2))) as w:
        s = w.object_state()
        np.testing.assert_allclose(s.position[:2], [0.1, -0.2], atol=1e-9)
        assert abs(s.position[2] - w.config.object_center_height) < 1e-9
        p = w.pybullet
        p.resetBaseVelocity(w.object_id, [0.1, 0, 0], [0, 0, 0.5], physicsClientId=w.client)
        s = w.object_state()
        np.testing.assert_allclose(s.point_velocity([0.2, 0.0, 0.0]), [0.1, 0.1, 0.0], atol=1e-9)
        np.testing.assert_allclose(s.planar_velocity, [0.1, 0.0, 0.5], atol=1e-9)
        assert w.contains_local_point([0.2, 0.0, 0.05])
        assert not w.contains_local_point([0.25, 0.0, 0.0])


def test_coupling_force_is_spring_plus_damper_and_equal_opposite():
    """A free object (no gravity, no friction) pulled by a fixed-pose arm through the coupling:
    the object's momentum change equals the applied (measured) force, and the arm receives −F
    (its joint torques from the coupling equal Jᵀ(−F))."""
    cfg = WorldConfig(gravity=(0.0, 0.0, 0.0), lateral_friction=0.0, viscous_linear=0.0)
    with PyBulletWorld(cfg) as w:
        p = w.pybullet
        robot = load("panda")
        r = PyBulletRobot(w.client, robot, (-0.75, 0.0, 0.0), 0.0)
        r.disable_collisions()
        p.setCollisionFilterGroupMask(w.object_id, -1, 0, 0, physicsClientId=w.client)
        r.reset(robot.q_home)
        c = SpringDamperCoupling(w, r, (-0.2, 0.0, 0.0))
        s = w.object_state()
        xe, ve = r.ee_world()
        cf = c.compute(s)
        d = xe - s.world_point(c.grasp)
        np.testing.assert_allclose(cf.force, 5000.0 * d + 500.0 * (ve - s.point_velocity(c.grasp)))
        assert np.linalg.norm(cf.force) > 1.0  # the arm's home pose is away from the grasp point
        m = cfg.object_mass
        v_before = s.velocity.copy()
        cf = c.apply(s)
        # hold the arm exactly against gravity-free dynamics: it only feels -F
        w.step()
        v_after = w.object_state().velocity
        np.testing.assert_allclose(
            m * (v_after - v_before) / cfg.dt, cf.force, rtol=1e-6, atol=1e-6
        )
        st = r.state()
        ddq = st.dq / cfg.dt  # from rest
        H = robot.mass_matrix(robot.q_home)
        J = robot.jacobian(robot.q_home)[:3]
        tau_ext = H @ ddq  # no gravity, no velocity: H q̈ = Jᵀ f_ext
        np.testing.assert_allclose(tau_ext, J.T @ (-cf.force), rtol=1e-5, atol=1e-6)


def test_grasp_outside_object_is_named():
    with PyBulletWorld() as w:
        r = PyBulletRobot(w.client, load("panda"), (-0.75, 0.0, 0.0))
        with pytest.raises(InvalidInputError, match="grasp"):
            SpringDamperCoupling(w, r, (-0.5, 0.0, 0.0))


def test_bad_world_config_is_named():
    with pytest.raises(InvalidInputError, match="object_mass"):
        WorldConfig(object_mass=0.0)
    with pytest.raises(InvalidInputError, match="dt"):
        WorldConfig(dt=-1.0)


def test_gui_without_display_is_an_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InvalidInputError, match="gui"):
        PyBulletWorld(WorldConfig(gui=True))


def test_missing_pybullet_says_how_to_install(monkeypatch):
    import builtins

    import da3c_opt.bullet.world as pw

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "pybullet":
            raise ImportError("No module named 'pybullet'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(PyBulletMissingError, match="pip install pybullet") as info:
        pw.import_pybullet()
    assert isinstance(info.value, Da3cError)


# ------------------------------------------------------------------ the E5 loop's fast paths
def _moving_setup(w, name="iiwa14", steps=20, collision_shapes=True):
    """A robot coupled to the object, driven by a non-trivial torque for a few steps."""
    robot = load(name)
    pb = PyBulletRobot(w.client, robot, (-0.7, 0.1, 0.0), 0.4, collision_shapes=collision_shapes)
    pb.disable_collisions()
    q0 = robot.q_home + 0.1
    pb.reset(q0, np.linspace(-0.2, 0.2, robot.n))
    for k in range(steps):
        pb.apply_torques(
            robot.gravity_torque(pb.state().q) + 0.5 * np.sin(0.3 * k + np.arange(robot.n))
        )
        w.apply_object_force((3.0, -2.0, 0.0), w.object_state().world_point((0.1, 0.05, 0.0)))
        w.step()
    return robot, pb


def test_fast_state_and_end_effector_reads_equal_the_checked_ones():
    with PyBulletWorld(WorldConfig()) as w:
        _robot, pb = _moving_setup(w)
        st = pb.state()
        q, dq, tau = pb.read_state()
        np.testing.assert_array_equal(q, st.q)
        np.testing.assert_array_equal(dq, st.dq)
        np.testing.assert_array_equal(tau, st.tau)
        assert q.flags.c_contiguous and dq.flags.c_contiguous
        pos, vel = pb.ee_world()
        fast = pb.ee_point_velocity()
        assert all(isinstance(x, float) for x in fast)
        np.testing.assert_allclose(fast[:3], pos, rtol=0, atol=1e-15)
        np.testing.assert_allclose(fast[3:], vel, rtol=0, atol=1e-15)
        assert np.linalg.norm(vel) > 1e-3  # really moving


def test_coupling_apply_at_equals_compute_and_applies_both_forces():
    """apply_at (the loop's path: grasp kinematics given) gives the force of compute(); applied,
    it changes the object's and the arm's motion exactly as apply() does (two identical worlds)."""
    results = []
    for fast in (False, True):
        with PyBulletWorld(WorldConfig()) as w:
            _robot, pb = _moving_setup(w)
            g = np.array([-0.2, 0.0, 0.0])
            cp = SpringDamperCoupling(w, pb, g, 5000.0, 500.0)
            obj = w.object_state()
            cf = cp.compute(obj)
            if fast:
                F = cp.apply_at(
                    tuple(obj.world_point(g).tolist()), tuple(obj.point_velocity(g).tolist())
                )
                np.testing.assert_allclose(F, cf.force, rtol=1e-14, atol=1e-12)
            else:
                F = cp.apply(obj).force
            assert np.linalg.norm(F) > 1.0
            w.step()
            after = w.object_state()
            results.append((F, after.velocity, after.omega, pb.state().dq))
            cp.enabled = False
            np.testing.assert_array_equal(cp.apply_at((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.0)
    for a, b in zip(results[0], results[1], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_robot_without_collision_shapes_has_the_same_dynamics():
    """collision_shapes=False (the E5 robots) keeps masses and inertias from the URDF: the
    same motion, step for step, as the robot with its (disabled) collision geometry."""
    traj = []
    for shapes in (True, False):
        with PyBulletWorld(WorldConfig()) as w:
            robot, pb = _moving_setup(w, "panda", steps=30, collision_shapes=shapes)
            traj.append(np.concatenate(pb.read_state()[:2]))
            np.testing.assert_allclose(
                pb.pybullet_mass_matrix(robot.q_home), robot.mass_matrix(robot.q_home), atol=1e-8
            )
    np.testing.assert_allclose(traj[0], traj[1], rtol=0, atol=1e-12)
