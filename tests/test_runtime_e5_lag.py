"""Lag compensation of the E5 robot nodes (da3c_opt.runtime.predict_e5, lag_e5): the
predictions against the physics and closed forms, and the deterministic lag harness."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.experiments.e5_config import E5Config  # noqa: E402
from da3c_opt.runtime import codec_e5  # noqa: E402


def _msg(
    t, q, dq, F=(0.0, 0.0, 0.0), p=(0.0, 0.0, 0.45), yaw=0.0, v=(0.0,) * 3, w=(0.0,) * 3, R=None
):
    c, s = math.cos(yaw), math.sin(yaw)
    return codec_e5.JointsMsg(
        t=t,
        index=0,
        F_meas=np.array(F, dtype=float),
        position=tuple(p),
        rotation=(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0) if R is None else tuple(R),
        velocity=tuple(v),
        omega=tuple(w),
        q=np.asarray(q, dtype=float),
        dq=np.asarray(dq, dtype=float),
        tau=np.zeros(len(q)),
    )


def test_kinematic_prediction_is_exact_at_constant_velocity():
    """An object translating at v and turning at ω about z (and about a tilted axis): the
    prediction equals the closed-form motion; the velocities are held; h = 0 is the sample."""
    from da3c_opt.runtime.predict_e5 import KinematicPredictor, _rotate

    v, w, h = (0.03, -0.02, 0.0), 0.7, 0.008
    js = _msg(1.0, [0.1, 0.2], [0.5, -1.0], p=(0.1, 0.2, 0.45), yaw=0.3, v=v, w=(0.0, 0.0, w))
    pred = KinematicPredictor(0.002)
    out = pred.predict(js, 500, 504)
    np.testing.assert_allclose(out.position, np.add(js.position, np.multiply(v, h)), atol=1e-15)
    ref = _msg(0, [0], [0], yaw=0.3 + w * h).rotation
    np.testing.assert_allclose(out.rotation, ref, atol=1e-15)
    np.testing.assert_allclose(out.q, js.q + h * js.dq, atol=1e-15)
    assert out.velocity == js.velocity and out.omega == js.omega
    np.testing.assert_array_equal(out.dq, js.dq)
    assert pred.predict(js, 500, 500) is js and pred.predict(js, 500, 499) is js
    # Rodrigues about a tilted axis: a rotation (orthonormal, det 1) by the angle |φ|
    phi = (0.2, -0.1, 0.3)
    R = np.array(_rotate(js.rotation, phi)).reshape(3, 3) @ np.array(js.rotation).reshape(3, 3).T
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.isclose((np.trace(R) - 1) / 2, math.cos(np.linalg.norm(phi)), atol=1e-14)
    np.testing.assert_allclose(R @ np.array(phi), phi, atol=1e-14)  # the axis is fixed


def test_arm_predictor_follows_the_physics():
    """The iiwa of E5 in PyBullet, grasping the object through its coupling, under torques
    that change every slot: the Smith predictor's joint velocities 1-4 slots ahead against the
    plant's (ground truth) are 4x closer than the held sample's (1000x at one slot), its
    positions 5x closer than constant-velocity extrapolation's."""
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.runtime.predict_e5 import ArmPredictor

    cfg = E5Config(duration=0.4)
    spec = cfg.robots[0]
    with PyBulletWorld(cfg.world) as world:
        m = RobotStack(spec, cfg, world, None, 1)
        m.attach_log(200)
        pred = ArmPredictor(
            m.model, m.pb.base_position, m.R, m.grasp, cfg.stiffness, cfg.damping, 0.002
        )
        data = m._mdl.createData()
        samples = []
        rng = np.random.default_rng(0)
        for k in range(200):
            obj = world.object_floats()
            q, dq, tau = m.pb.read_state()
            samples.append(
                _msg(
                    k * 0.002,
                    q.copy(),
                    dq.copy(),
                    p=obj.position,
                    v=obj.velocity,
                    w=obj.omega,
                    R=obj.rotation,
                )
            )
            # computed torque on a stiff PD with a changing acceleration input
            a = 16.0 * (m.q0 - q) - 4.0 * dq + 3.0 * np.sin(0.05 * k + np.arange(7)) * rng.random(7)
            u = m._rnea(m._mdl, data, q, dq, a)
            pred.record(k, u)
            m.pb._apply_torques(u)
            m.couple(k, obj)
            world._apply_viscous(obj.position, obj.velocity, obj.omega)
            world.step()
    for h in (1, 2, 4):
        e_pred, e_hold, e_cv = [], [], []
        for k in range(20, 190, 7):
            truth = samples[k + h]
            out = pred.predict(samples[k], k, k + h)
            e_pred.append(np.abs(out.dq - truth.dq).max())
            e_hold.append(np.abs(samples[k].dq - truth.dq).max())
            e_cv.append(
                np.abs(out.q - truth.q).max()
                / max(np.abs(samples[k].q + h * 0.002 * samples[k].dq - truth.q).max(), 1e-12)
            )
        # one slot: the plant's own step (the coupling of the sample's state), exact but for
        # rounding; more: the object is extrapolated at constant velocity (its acceleration
        # is unknown to the robot): measured 0.10 (2 slots), 0.16 (4)
        bound = 1e-3 if h == 1 else 0.25
        assert max(e_pred) < bound * max(e_hold), (h, max(e_pred), max(e_hold))
        assert np.median(e_cv) < 0.2, (h, np.median(e_cv))


def test_harness_without_lag_is_the_in_process_loop():
    """Lag 0, no compensation: the harness's nodes reproduce run_e5's object velocity."""
    from da3c_opt.experiments.e5 import run_e5
    from da3c_opt.runtime.lag_e5 import simulate

    cfg = E5Config(duration=0.3)
    ref = run_e5(cfg, engine="python")
    out = simulate(0, 0.3)
    np.testing.assert_allclose(out["xdot"], ref.velocity, rtol=0, atol=1e-9)


def test_no_capability_left_saturates_instead_of_raising():
    """An arm whose dynamics bias alone exceeds τmax (here: a desired acceleration of 500
    rad/s²; checked with the model's public bias) has no force box left: its limit is the
    controller's smallest, (1 + 1e-6) δ, the update is counted, and DA3C saturates (applies at
    most that, broadcasts the rest as deficiency) instead of raising on δ >= F_max."""
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.adaptive import Observation
    from da3c_opt.control.bus import CommunicationBus

    cfg = E5Config(duration=0.1)
    spec = cfg.robots[0]
    with PyBulletWorld(cfg.world) as world:
        bus = CommunicationBus(0.0, 0.0, 0, receivers=["A"], dt=0.002)
        m = RobotStack(spec, cfg, world, bus, 1)
        q, dq, _ = m.pb.read_state()
        m.ddq_d = np.full(m.model.n, 500.0)
        bias = m.model.bias_torque(q, dq, m.ddq_d)
        assert (np.abs(bias) > m.model.tau_max).any()  # ground truth: infeasible
        J_b = m.model.jacobian(q)[:3]
        cap = m.capability(q, dq, J_b)
        np.testing.assert_array_equal(cap, np.full(2, (1 + 1e-6) * spec.delta))
        assert m.bias_beyond_limits == 1
        m.ddq_d = np.zeros(m.model.n)  # a feasible bias: the box of max_box, capped
        assert (m.capability(q, dq, J_b) > 5.0).all() and m.bias_beyond_limits == 1
        obs = Observation(0.0, np.zeros(3), np.array([40.0, -30.0, 0.0]), (), F_max=cap)
        out = m.ctl.compute(obs, 0.002)
    assert (np.abs(out.F_nominal) > cap).all()
    assert (np.abs(out.F_applied) <= cap + 1e-12).all()
    np.testing.assert_allclose(out.deficiency, out.F_applied - out.F_nominal, atol=1e-12)
    assert out.message is not None
