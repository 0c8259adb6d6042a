"""The private kernels equal the validated public functions bit for bit, and the public
functions still validate: observations built without validation (``Observation._trusted``)
through the DA3C controller and ``step_team``, ``capability.box._max_box``,
``manipulability.tracking._tracking_velocity_step`` and the SPD kernels, and the E5 stack
wired to them."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from da3c_opt._validate import as_spd
from da3c_opt.capability.box import _max_box, max_box
from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    CommunicationBus,
    ObjectParams,
    Observation,
    RBFConfig,
    step_team,
)
from da3c_opt.control.bus import DeficiencyMessage
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError
from da3c_opt.geometry.polytopes import torque_bounds
from da3c_opt.geometry.spd import _distance, _log_map, distance, log_map
from da3c_opt.manipulability import tracking as trk
from da3c_opt.robots import load

NOMINAL = ObjectParams(16.0, 16.0, 0.16, 0.16)
DT = 0.002


def _same(a, b) -> bool:
    """Bit-for-bit equality of two arrays (same shape, same values; NaN never expected)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b))


def _assert_outputs_equal(o1, o2) -> None:
    assert o1.t == o2.t
    for name in (
        "F_nominal",
        "F_bar",
        "F_applied",
        "deficiency",
        "xdot_ref",
        "error",
        "deficiency_wrench",
    ):
        assert _same(getattr(o1, name), getattr(o2, name)), name
    assert (o1.message is None) == (o2.message is None)
    if o1.message is not None:
        assert o1.message.sender == o2.message.sender and o1.message.t == o2.message.t
        assert _same(o1.message.deficiency, o2.message.deficiency)
        assert _same(o1.message.wrench, o2.message.wrench)


def _assert_states_equal(c1, c2) -> None:
    s1, s2 = c1.state, c2.state
    assert s1.steps == s2.steps
    assert _same(s1.xdot_ref, s2.xdot_ref)
    for g1, g2 in zip(s1.gains.as_tuple(), s2.gains.as_tuple(), strict=True):
        assert _same(g1, g2)


def _random_polytope(rng, f: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    A = rng.normal(size=(p, f))
    A = np.vstack([A, -A])  # bounded, zero strictly inside
    b = rng.uniform(0.5, 2.0, size=2 * p)
    return A, b


# (label, planar, config, force limit) — saturating cases use a limit below the inputs
CASES = [
    ("box_aware", True, AdaptiveConfig(gamma_x=3.0, gamma_r=3.0, gamma_f=2.0), 1.5),
    ("box_inside", True, AdaptiveConfig(), 100.0),
    ("box_agnostic", True, AdaptiveConfig(aware=False), 1.5),
    ("box_explicit", True, AdaptiveConfig(integration="explicit", gamma_x=2.0), 1.5),
    ("box_leakage", True, AdaptiveConfig(leakage=0.5, delta=[0.3, 0.2]), 1.5),
    ("box_frozen", True, AdaptiveConfig(adapt=False), 1.5),
    (
        "box_rbf",
        True,
        AdaptiveConfig(
            rbf=RBFConfig(centres=[[0.0, 0.0], [0.05, 0.05]], widths=0.05, input_indices=(0, 1)),
            gamma_phi=2.0,
        ),
        1.5,
    ),
    ("polytope_aware", True, AdaptiveConfig(saturation="polytope", delta=[0.1, 0.1]), None),
    ("polytope_agnostic", True, AdaptiveConfig(saturation="polytope", aware=False), None),
    ("spatial_box", False, AdaptiveConfig(force_dim=3, gamma_x=2.0), 1.5),
    ("spatial_wrench", False, AdaptiveConfig(force_dim=6), 1.5),
]


@pytest.mark.parametrize("label, planar, cfg, f_lim", CASES, ids=[c[0] for c in CASES])
def test_controller_trusted_equals_validated(label, planar, cfg, f_lim):
    """Two identical controllers on the same random observations (and foreign bus messages),
    one validated from Python lists, one built with ``Observation._trusted`` from float64
    arrays: the same outputs and states, bit for bit."""
    rng = np.random.default_rng(abs(hash(label)) % 2**32)
    grasp = np.array([0.3, -0.1]) if planar else np.array([0.3, -0.1, 0.05])
    c1 = AdaptiveController("A", grasp, NOMINAL, cfg, 3)
    c2 = AdaptiveController("A", grasp, NOMINAL, cfg, 3)
    d, f = c1.d, c1.f
    poly = _random_polytope(rng, f, 4) if cfg.saturation == "polytope" else None
    saturated = 0
    for k in range(150):
        t = k * DT
        x = 0.05 * np.sin(0.7 * t + np.arange(d)) + 0.01 * rng.normal(size=d)
        F_ref = 12.0 * np.sin(0.4 * t + np.arange(d)) + 0.5 * rng.normal(size=d)
        F_max = None if f_lim is None else f_lim * rng.uniform(0.8, 1.2, size=f)
        obs = Observation(
            t,
            x.tolist(),
            F_ref.tolist(),
            (),
            F_max=None if F_max is None else F_max.tolist(),
            polytope=None if poly is None else (poly[0].tolist(), poly[1].tolist()),
        )
        o1 = c1.compute(obs, DT)
        o2 = c2.compute(Observation._trusted(t, x, F_ref, (), F_max=F_max, polytope=poly), DT)
        _assert_outputs_equal(o1, o2)
        saturated += bool((o1.deficiency != 0.0).any())
        msgs = ()
        if k % 3 == 0:  # a foreign robot's deficiency (and our own, which is skipped)
            w = 0.1 * rng.normal(size=d)
            msgs = (DeficiencyMessage("B", t, rng.normal(size=f), w),)
            if o1.message is not None:
                msgs += (o1.message,)
        c1.advance(o1, msgs, DT)
        c2.advance(o2, msgs, DT)
        _assert_states_equal(c1, c2)
    # the saturating cases went through the deficiency path, the inside case never did
    assert (saturated > 0) == (f_lim is None or f_lim < 10), saturated


def test_step_team_trusted_equals_validated():
    """A 3-robot team on the bus: ``step_team`` on trusted observations = on validated ones."""
    grasps = [np.array([0.4, 0.0]), np.array([-0.2, 0.35]), np.array([-0.2, -0.35])]
    cfg = AdaptiveConfig(gamma_x=3.0, gamma_r=3.0, gamma_f=2.0, delta_fraction=0.2)
    teams = [
        [AdaptiveController(n, g, NOMINAL, cfg, 3) for n, g in zip("ABC", grasps, strict=True)]
        for _ in range(2)
    ]
    buses = [CommunicationBus(receivers="ABC") for _ in range(2)]
    limits = {"A": np.array([2.0, 2.0]), "B": np.array([0.6, 0.8]), "C": np.array([0.5, 0.5])}
    rng = np.random.default_rng(7)
    saturated = 0
    for k in range(200):
        t = k * DT
        x = np.array([0.03 * np.sin(t), 0.02 * np.cos(t), 0.0]) + 0.002 * rng.normal(size=3)
        F_ref = np.array([4 * np.sin(0.4 * t) + 2, 4 * np.sin(0.3 * t) + 2, 0.1])
        obs = [Observation(t, list(x), list(F_ref), F_max=list(limits[c.name])) for c in teams[0]]
        trusted = [Observation._trusted(t, x, F_ref, F_max=limits[c.name]) for c in teams[1]]
        outs1 = step_team(teams[0], obs, buses[0], DT)
        outs2 = step_team(teams[1], trusted, buses[1], DT)
        for o1, o2 in zip(outs1, outs2, strict=True):
            _assert_outputs_equal(o1, o2)
            saturated += o1.message is not None
    for c1, c2 in zip(*teams, strict=True):
        _assert_states_equal(c1, c2)
    assert saturated > 0 and buses[0].messages == buses[1].messages


def test_controller_public_paths_still_validate():
    """Observations validate where they are built; ``compute``/``step`` check that the shapes
    fit the robot; a trusted observation still refuses a missing F_max, a δ >= F_max, a
    wrong shape; ``advance`` refuses another dt and an output that is not the last one."""
    c = AdaptiveController("A", [0.3, 0.0], NOMINAL, AdaptiveConfig(delta=[0.5, 0.5]), 3)
    good = Observation(0.0, np.zeros(3), np.ones(3), F_max=np.array([2.0, 2.0]))
    for bad in (
        dict(xdot_o=np.array([np.nan, 0.0, 0.0])),
        dict(F_ref=np.ones(2)),
        dict(F_max=np.array([-1.0, 2.0])),
        dict(t=float("inf")),
        dict(polytope=(np.eye(2), np.array([1.0, np.inf]))),
    ):
        with pytest.raises(InvalidInputError):
            replace(good, **bad)
    with pytest.raises(InvalidInputError, match="dt"):
        c.compute(good, -DT)
    x, F = np.zeros(3), np.ones(3)
    with pytest.raises(InvalidInputError, match="F_max"):
        c.compute(Observation._trusted(0.0, x, F), DT)
    with pytest.raises(InvalidInputError, match="delta"):
        c.compute(Observation._trusted(0.0, x, F, F_max=np.array([0.4, 2.0])), DT)
    with pytest.raises(InvalidInputError, match="xdot_o"):
        c.compute(Observation._trusted(0.0, np.zeros(2), np.ones(2), F_max=np.ones(2)), DT)
    out = c.compute(Observation._trusted(0.0, x, F, F_max=np.array([2.0, 2.0])), DT)
    with pytest.raises(InvalidInputError, match="dt"):
        c.advance(out, (), 2 * DT)  # dt must match compute()'s
    other = c.compute(good, DT)
    with pytest.raises(InvalidInputError, match="output"):
        c.advance(out, (), DT)  # not the last compute()'s output
    c.advance(other, (), DT)


# ----------------------------------------------------------------------------- max_box


def test_max_box_kernel_equals_max_box():
    """Random Jacobians, limits (symmetric and not), biases, weights: same result bit for bit;
    the same errors for an infeasible bias and J = 0."""
    rng = np.random.default_rng(3)
    for trial in range(300):
        m, n = int(rng.integers(1, 7)), int(rng.integers(1, 10))
        J = rng.normal(size=(m, n))
        if trial % 7 == 0 and n > 1:
            J[:, rng.integers(n)] = 0.0  # a joint the force does not load
        tau = rng.uniform(0.5, 50.0, size=n)
        tau_min = None if trial % 2 else -tau * rng.uniform(0.2, 1.0, size=n)
        lo_, hi_, _ = torque_bounds(n, tau, None, tau_min)
        bias = rng.uniform(0.9 * lo_, 0.9 * hi_)
        w = None if trial % 3 == 0 else rng.uniform(0.1, 3.0, size=m)
        r1 = max_box(J, tau, bias, tau_min, weights=w)
        lo, hi, b = torque_bounds(n, tau, bias, tau_min)
        r2 = _max_box(J, lo, hi, b, np.ones(m) if w is None else w)
        assert _same(r1.half_widths, r2.half_widths)
        assert r1.scale == r2.scale and r1.limiting_joint == r2.limiting_joint
        assert r1.scale > 0.0
    J = rng.normal(size=(2, 3))
    tau = np.ones(3)
    bad_bias = np.array([0.2, 1.5, 0.0])
    for call in (
        lambda: max_box(J, tau, bad_bias),
        lambda: _max_box(J, -tau, tau, bad_bias, np.ones(2)),
    ):
        with pytest.raises(InfeasibleError):
            call()
    for call in (
        lambda: max_box(np.zeros((2, 3)), tau),
        lambda: _max_box(np.zeros((2, 3)), -tau, tau, np.zeros(3), np.ones(2)),
    ):
        with pytest.raises(UnboundedError):
            call()
    for bad in (
        lambda: max_box(J, -tau),
        lambda: max_box(J, tau, np.ones(2)),
        lambda: max_box(J, tau, weights=[1.0, 0.0]),
        lambda: max_box(np.full((2, 3), np.nan), tau),
    ):
        with pytest.raises(InvalidInputError):
            bad()


# ----------------------------------------------------------------------------- tracking


def _random_spd(rng, m: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(m, m))
    M = scale * (A @ A.T + 0.3 * np.eye(m))
    M[0, -1] += 1e-13 * scale  # not exactly symmetric (as computed matrices are)
    return M


def test_spd_kernels_equal_geometry_functions():
    """log map, distance and scale_target on matrices symmetrised once = the validated ones."""
    rng = np.random.default_rng(11)
    for m in (2, 3):
        for _ in range(30):
            A, B = _random_spd(rng, m, 100.0), _random_spd(rng, m)
            As, Bs = trk._sym(A), trk._sym(B)
            assert _same(as_spd(A, "A"), As)
            assert _same(log_map(A, B), _log_map(As, Bs))
            assert distance(A, B) == _distance(As, Bs)
            for scale in ("volume", "none", 2.5):
                ref = trk.scale_target(B, A, scale)
                assert _same(ref, trk._scale_target(Bs, As, scale))


@pytest.mark.parametrize("robot_name", ["iiwa14", "panda"])
def test_tracking_kernel_equals_public(robot_name):
    """``_tracking_velocity_step`` = ``tracking_velocity_step`` on random
    configurations, targets and options (every field, bit for bit)."""
    robot = load(robot_name)
    rng = np.random.default_rng(5)
    options = [
        {},
        {"metric": "euclidean"},
        {"scale": "none", "projection": "paper"},
        {"scale": 3.0, "manip_damping": 0.1},
        {"wfme_damping": 0.0},
    ]
    rows = robot.rows((0, 1, 2))
    for k in range(10):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        xd = rng.normal(scale=0.05, size=3)
        Mt = np.eye(3) if k % 2 == 0 else _random_spd(rng, 3)
        opts = options[k % len(options)]
        gain = 0.5 if k % 3 else rng.uniform(0.0, 2.0, size=6)
        s1 = trk.tracking_velocity_step(robot, q, xd, Mt, gain, 1e-3, (0, 1, 2), **opts)
        s2 = trk._tracking_velocity_step(
            robot, q, xd, as_spd(Mt, "M"), trk.gain_vector(gain, 6), 1e-3, rows, **opts
        )
        for f in fields(s1):
            a, b = getattr(s1, f.name), getattr(s2, f.name)
            if isinstance(a, float):
                assert a == b, f.name
            else:
                assert _same(a, b), f.name
        assert np.isfinite(s1.dq).all()


def test_tracking_public_path_still_validates():
    robot = load("iiwa14")
    q = robot.q_home
    bad_target = np.diag([1.0, -1.0, 1.0])
    with pytest.raises(InvalidInputError):
        trk.tracking_velocity_step(robot, q, np.zeros(3), bad_target, 0.5, rows=(0, 1, 2))
    with pytest.raises(InvalidInputError):
        trk.tracking_velocity_step(robot, q[:3], np.zeros(3), np.eye(3), 0.5, rows=(0, 1, 2))
    with pytest.raises(InvalidInputError):
        trk.scale_target(np.eye(3), bad_target)


# ----------------------------------------------------------------------------- E5 wiring


def test_e5_stack_fast_paths_equal_checked_run(monkeypatch):
    """A short E5 run through the stack's kernels and trusted observations equals the same run
    with each of them replaced by its validated public counterpart (all logs bit for bit)."""
    pytest.importorskip("pybullet")
    from da3c_opt.bullet import stack as e5_stack
    from da3c_opt.capability import max_box as public_max_box
    from da3c_opt.experiments.e5 import E5Config, run_e5

    cfg = replace(E5Config(), duration=0.4, manipulability_every=25, capability_every=5)
    fast = run_e5(cfg, engine="python")  # the stack's Python kernels (not the compiled engine)

    calls = {"obs": 0, "box": 0, "track": 0}

    def validated_observation(t, xdot_o, F_ref, messages=(), F_max=None, polytope=None):
        calls["obs"] += 1
        return Observation(t, xdot_o, F_ref, messages, F_max=F_max, polytope=polytope)

    def checked_box(J, lo, hi, bias, w):
        calls["box"] += 1
        return public_max_box(J, hi, bias, lo, weights=w)

    def checked_track(robot, q, xd, Mt, g, damping, rows, **kw):
        calls["track"] += 1
        return trk.tracking_velocity_step(robot, q, xd, Mt, g, damping, rows, **kw)

    monkeypatch.setattr(Observation, "_trusted", staticmethod(validated_observation))
    monkeypatch.setattr(e5_stack, "_max_box", checked_box)
    monkeypatch.setattr(e5_stack, "_tracking_velocity_step", checked_track)
    slow = run_e5(cfg, engine="python")
    assert calls["obs"] == 3 * 200 and calls["box"] == 3 * 40 and calls["track"] == 2 * 8
    for name in ("position", "velocity", "xdot_ref"):
        assert _same(getattr(fast, name), getattr(slow, name)), name
    for r1, r2 in zip(fast.robots, slow.robots, strict=True):
        for f in fields(r1):
            v = getattr(r1, f.name)
            if isinstance(v, np.ndarray):
                assert _same(v, getattr(r2, f.name)), (r1.label, f.name)
    assert fast.messages == slow.messages
