"""The adaptive controller: ideal-gain fixed point, Lyapunov decrease, information boundary,
saturation in closed loop, bad input."""

from __future__ import annotations

import copy
import gc
import inspect
import types

import numpy as np
import pytest

from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    AgnosticController,
    CommunicationBus,
    Gains,
    ObjectParams,
    Observation,
    RBFConfig,
    grasp_wrench_map,
    ideal_gains_for_team,
    planar_object_accel,
    spatial_object_accel,
    step_team,
)
from da3c_opt.control.adaptive import ControlOutput
from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.geometry.polytopes import force_polytope
from da3c_opt.robots import load

TRUE = ObjectParams(20.0, 20.0, 0.2, 0.2)
NOMINAL = TRUE.scaled(0.8)
GRASPS = {"A": np.array([0.5, 0.0]), "B": np.array([-0.25, 0.4]), "C": np.array([-0.25, -0.4])}
RBF = RBFConfig(
    centres=[[0.0, 0.0], [0.05, 0.05], [-0.05, 0.05]], widths=0.05, input_indices=(0, 1)
)


def e2_input(t: float) -> np.ndarray:
    return np.array([4 * np.sin(0.4 * t), 4 * np.sin(0.3 * t), 0.0])


def team_step(ctrls, bus, t, x, F_ref, dt, limits):
    """Two-phase team step (``step_team``): everyone computes, publishes, then advances with
    the messages delivered at the same t."""
    observations = [Observation(t, x, F_ref, F_max=limits(c.name)) for c in ctrls]
    return step_team(ctrls, observations, bus, dt)


@pytest.mark.parametrize("f_max", [100.0, 1.0])
def test_ideal_gains_are_a_fixed_point(f_max):
    """Plant = model, gains = Appendix B's ideal gains, e(0) = 0: e stays 0 and the gains do
    not move, with and without saturation (then the deficiency terms must match exactly)."""
    ideal = ideal_gains_for_team(TRUE, NOMINAL, list(GRASPS.values()), True, RBF.n_features)
    x0 = np.array([0.03, -0.02, 0.01])
    cfg = AdaptiveConfig(rbf=RBF, gamma_x=5.0, gamma_r=5.0, gamma_f=5.0)
    ctrls = [
        AdaptiveController(k, r, NOMINAL, cfg.with_initial(g), 3, xdot0=x0)
        for (k, r), g in zip(GRASPS.items(), ideal, strict=True)
    ]
    bus = CommunicationBus(receivers=GRASPS)
    x, dt = x0.copy(), 0.002
    saturated = 0
    for i in range(2500):
        t = i * dt
        outs = team_step(ctrls, bus, t, x, e2_input(t), dt, lambda _: np.full(2, f_max))
        for o in outs:
            assert np.max(np.abs(o.error)) < 1e-12
            saturated += o.saturated
        wrench = sum(
            grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    assert (saturated > 0) == (f_max < 10)
    for c, g in zip(ctrls, ideal, strict=True):
        for now, want in zip(c.gains.as_tuple(), g.as_tuple(), strict=True):
            np.testing.assert_allclose(now, want, atol=1e-12)
    # the copies of the modified reference agree exactly across robots
    np.testing.assert_allclose(ctrls[0].xdot_ref, ctrls[1].xdot_ref, atol=1e-15)
    np.testing.assert_allclose(ctrls[0].xdot_ref, x, atol=1e-12)


def test_spatial_fixed_point_with_gravity():
    """Spatial object (d = 6, f = 3) with gravity on a physical plant: the ideal gains
    (K_n* = 0 since the reference model contains the same gravity) are a fixed point."""
    true = ObjectParams(3.0, np.diag([0.2, 0.3, 0.4]), 0.5, 0.05)
    nominal = true.scaled(0.8)
    grasps = [np.array(r) for r in ([0.2, 0, 0], [-0.1, 0.17, 0.05], [-0.1, -0.17, 0], [0, 0, 0.1])]
    ideal = ideal_gains_for_team(true, nominal, grasps, False, gravity_in_plant=True)
    x0 = np.array([0.01, 0.02, -0.01, 0.1, -0.2, 0.3])
    names = "ABCD"
    ctrls = [
        AdaptiveController(n, r, nominal, AdaptiveConfig().with_initial(g), 4, xdot0=x0)
        for n, r, g in zip(names, grasps, ideal, strict=True)
    ]
    bus = CommunicationBus(receivers=names)
    x, dt = x0.copy(), 0.002
    for i in range(1000):
        t = i * dt
        F_ref = np.array([np.sin(t), 0.5 * np.cos(t), nominal.mass * 9.81, 0.1, 0.0, -0.1])
        outs = team_step(ctrls, bus, t, x, F_ref, dt, lambda _: np.full(3, 50.0))
        for o in outs:
            assert np.max(np.abs(o.error)) < 1e-11
        wrench = sum(
            grasp_wrench_map(r, False) @ o.F_applied for r, o in zip(grasps, outs, strict=True)
        )
        x = x + dt * spatial_object_accel(true, x, wrench)
    assert np.linalg.norm(x[3:]) > 0.05  # the object did rotate (gyroscopic term exercised)


def lyapunov_run(integration: str, sabotage: bool = False, steps: int = 2000, dt: float = 5e-4):
    """Unsaturated closed loop with plant = model and B̂_k = B_k (nominal = true).

    Returns V_i (Appendix B) and, per step, the two terms of the exact increment of a
    quadratic V along an Euler step y⁺ = y + dt ẏ: V⁺ − V = dt·V̇ + dt²·(ėᵀPė ± Σ K̇ᵀΓ⁻¹K̇),
    with + for explicit and − for semi-implicit Euler (adaptive.py docstring), where the
    adaptive laws make V̇ = −eᵀ Q e. Returns V, dt·eᵀQe, dt²·ėᵀPė, dt²·Σ tr(K̇ᵀΓ⁻¹K̇)."""
    ideal = ideal_gains_for_team(TRUE, TRUE, list(GRASPS.values()), True, RBF.n_features)
    cfg = AdaptiveConfig(
        rbf=RBF, gamma_x=2.0, gamma_r=0.2, gamma_n=1.0, gamma_phi=2.0, integration=integration
    )
    ctrls = [AdaptiveController(k, r, TRUE, cfg, 3) for k, r in GRASPS.items()]
    if sabotage:
        ctrls[0]._PB = -ctrls[0]._PB  # wrong sign of the adaptive law of robot A
    bus = CommunicationBus(receivers=GRASPS)
    x = np.array([0.08, -0.05, 0.03])
    V, eQe, e_hist, K_hist = [], [], [], []
    P, Q = ctrls[0].P, ctrls[0].Q
    for i in range(steps):
        t = i * dt
        V.append(
            ctrls[0].lyapunov_error_term(x)
            + sum(c.lyapunov_gain_term(g) for c, g in zip(ctrls, ideal, strict=True))
        )
        K_hist.append([c.gains.as_tuple() for c in ctrls])
        outs = team_step(ctrls, bus, t, x, e2_input(t), dt, lambda _: np.full(2, 100.0))
        e = outs[0].error
        e_hist.append(e)
        eQe.append(float(e @ Q @ e))
        wrench = sum(
            grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    assert bus.messages == 0
    gammas = [c.gammas for c in ctrls]
    e_term, k_term = [], []
    for i in range(steps - 1):
        de = (e_hist[i + 1] - e_hist[i]) / dt
        e_term.append(dt * dt * float(de @ P @ de))
        term = 0.0
        for k in range(3):
            for K1, K0, G in zip(K_hist[i + 1][k], K_hist[i][k], gammas[k], strict=True):
                if K1.size:
                    dK = (K1 - K0) / dt
                    term += float(np.trace(dK.T @ np.linalg.solve(G, dK)))
        k_term.append(dt * dt * term)
    return np.array(V), dt * np.array(eQe[:-1]), np.array(e_term), np.array(k_term)


@pytest.mark.parametrize("integration, sign", [("explicit", 1.0), ("semi_implicit", -1.0)])
def test_lyapunov_function_non_increasing_unsaturated(integration, sign):
    V, first, e_term, k_term = lyapunov_run(integration, steps=800)  # an identity per step
    dV = np.diff(V)
    second = e_term + sign * k_term
    # the adaptive laws make V̇ = −eᵀ Q e exactly: the increment is −dt eᵀQe + Euler's dt² terms
    np.testing.assert_allclose(dV, -first + second, atol=1e-10 * V[0])
    # non-increasing within the integration error, which is small against the decrease
    assert np.all(dV <= np.abs(second) + 1e-10 * V[0])
    assert np.sum(np.abs(second)) < 0.05 * np.sum(first)
    assert V[-1] < V[0] - 0.9 * np.sum(first)


def test_lyapunov_detects_a_wrong_adaptive_law():
    """Negative control: a wrong-sign adaptive law breaks V̇ = −eᵀ Q e, so the test can fail."""
    V, first, e_term, k_term = lyapunov_run("explicit", sabotage=True, steps=600)
    dV = np.diff(V)
    second = e_term + k_term
    assert np.max(np.abs(dV - (-first + second))) > 1e-3 * np.max(first)
    assert np.max(dV - second) > 0.0


def reachable(root, limit: int = 20000):
    """Objects reachable from ``root`` (not descending into modules, classes, functions)."""
    seen, stack, out = set(), [root], []
    while stack and len(out) < limit:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, (types.ModuleType, type, types.FunctionType)):
            continue
        seen.add(id(obj))
        out.append(obj)
        stack.extend(gc.get_referents(obj))
    return out


def test_controller_sees_only_what_the_paper_allows():
    params = list(inspect.signature(AdaptiveController.__init__).parameters)
    assert params == ["self", "name", "grasp", "nominal", "config", "n_robots", "xdot0"]
    obs_fields = list(Observation.__dataclass_fields__)
    assert obs_fields == ["t", "xdot_o", "F_ref", "messages", "F_max", "polytope"]
    true = ObjectParams(20.0, 20.0, 0.2, 0.2)
    ctrls = [AdaptiveController(k, r, NOMINAL, AdaptiveConfig(), 3) for k, r in GRASPS.items()]
    bus = CommunicationBus(receivers=GRASPS)
    x = np.zeros(3)
    for i in range(200):
        t = i * 0.002
        outs = team_step(ctrls, bus, t, x, e2_input(t), 0.002, lambda _: np.full(2, 1.0))
        wrench = sum(
            grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + 0.002 * planar_object_accel(true, x, wrench)
    for c in ctrls:
        objs = reachable(c)
        assert not any(o is true for o in objs)
        assert not any(o is bus for o in objs)
        assert not any(isinstance(o, AdaptiveController) and o is not c for o in objs)
        assert not any(isinstance(o, ObjectParams) and o.mass == true.mass for o in objs)


def test_output_is_a_pure_function_of_inputs_and_state():
    c = AdaptiveController("A", GRASPS["A"], NOMINAL, AdaptiveConfig(rbf=RBF), 3)
    rng = np.random.default_rng(0)
    for i in range(50):  # move the state somewhere
        c.step(
            Observation(i * 0.002, rng.normal(size=3) * 0.1, rng.normal(size=3), F_max=[1.0, 1.0]),
            0.002,
        )
    twin = copy.deepcopy(c)
    obs = Observation(
        0.1, np.array([0.05, -0.02, 0.01]), np.array([3.0, -2.0, 0.0]), F_max=[1.0, 1.0]
    )
    first = c.compute(obs, 0.002)
    again = c.compute(obs, 0.002)
    for a, b in zip(first.__dict__.values(), again.__dict__.values(), strict=True):
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
    for i in range(100):
        o = Observation(
            i * 0.002, rng.normal(size=3) * 0.1, rng.normal(size=3) * 5, F_max=[1.0, 1.0]
        )
        oa, ob = c.step(o, 0.002), twin.step(o, 0.002)
        np.testing.assert_array_equal(oa.F_applied, ob.F_applied)
        np.testing.assert_array_equal(oa.xdot_ref, ob.xdot_ref)
    with pytest.raises(InvalidInputError) as info:
        c.advance(first, (), 0.002)  # stale output
    assert info.value.argument == "output"


def test_applied_force_within_limits_and_agnostic_baseline():
    """Short E2 run (10 s): the aware team stays within F_max and tracks its modified reference
    much better than the clipped agnostic team tracks the desired one (measured: the agnostic
    mean error 15x / 26x the aware one on x / y; 27x / 22x at 20 s)."""
    results = {}
    for aware in (True, False):
        cls = AdaptiveController if aware else AgnosticController
        ctrls = [cls(k, r, NOMINAL, AdaptiveConfig(), 3) for k, r in GRASPS.items()]
        bus = CommunicationBus(receivers=GRASPS)
        x, dt, errs = np.zeros(3), 0.002, []
        for i in range(5000):
            t = i * dt
            outs = team_step(ctrls, bus, t, x, e2_input(t), dt, lambda _: np.full(2, 1.0))
            for o in outs:
                assert np.all(np.abs(o.F_applied) <= 1.0)
            errs.append(np.abs(outs[0].error[:2]))
            wrench = sum(
                grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
                for c, o in zip(ctrls, outs, strict=True)
            )
            x = x + dt * planar_object_accel(TRUE, x, wrench)
        results[aware] = (np.mean(errs, axis=0), bus.messages)
    (err_aware, msgs_aware), (err_agn, msgs_agn) = results[True], results[False]
    assert msgs_agn == 0 and msgs_aware > 0
    assert np.all(err_aware < 0.02)
    assert np.all(err_agn > 5 * err_aware)


def test_polytope_variant_keeps_forces_in_the_arm_polytope():
    robot = load("planar4_a")
    q = robot.q_home
    J = robot.task_jacobian(q)
    poly = force_polytope(J, robot.tau_max)
    cfg = AdaptiveConfig(saturation="polytope")
    c = AdaptiveController("A", GRASPS["A"], NOMINAL, cfg, 1)
    x = np.zeros(3)
    for i in range(2000):
        t = i * 0.002
        F_ref = 10.0 * e2_input(t)
        out = c.step(Observation(t, x, F_ref, polytope=(poly.A, poly.b)), 0.002)
        assert np.all(poly.A @ out.F_applied <= poly.b + 1e-9)
        assert out.saturated == (out.message is not None)
        x = x + 0.002 * planar_object_accel(
            TRUE, x, grasp_wrench_map(GRASPS["A"], True) @ out.F_applied
        )


def obs(**kw):
    base = dict(t=0.0, xdot_o=np.zeros(3), F_ref=np.ones(3), F_max=np.ones(2))
    base.update(kw)
    return Observation(**base)


@pytest.mark.parametrize(
    "make, name",
    [
        (
            lambda: AdaptiveController("A", [0.1, 0.2, 0.3, 0.4], NOMINAL, AdaptiveConfig(), 3),
            "grasp",
        ),
        (lambda: AdaptiveController("A", [0.1, 0.2], NOMINAL, AdaptiveConfig(), 0), "n_robots"),
        (lambda: AdaptiveController("", [0.1, 0.2], NOMINAL, AdaptiveConfig(), 3), "name"),
        (
            lambda: AdaptiveController(
                "A", [0.1, 0.2], ObjectParams(1, 1, 0.0, 0.1), AdaptiveConfig(), 3
            ),
            "nominal.mu_l",
        ),
        (lambda: AdaptiveConfig(saturation="ellipsoid"), "saturation"),
        (lambda: AdaptiveConfig(mu=-1.0), "mu"),
        (lambda: AdaptiveConfig(delta=[0.1, -0.1]), "delta"),
        (lambda: AdaptiveConfig(delta_fraction=1.0), "delta_fraction"),
        (
            lambda: AdaptiveController(
                "A", [0.1, 0.2], NOMINAL, AdaptiveConfig(Q=np.diag([1.0, -1.0, 1.0])), 3
            ),
            "Q",
        ),
        (
            lambda: AdaptiveController("A", [0.1, 0.2], NOMINAL, AdaptiveConfig(gamma_x=0.0), 3),
            "gamma_x",
        ),
        (
            lambda: AdaptiveController(
                "A", [0.1, 0.2], NOMINAL, AdaptiveConfig(delta=[0.1, 0.1, 0.1]), 3
            ),
            "delta",
        ),
    ],
)
def test_bad_construction(make, name):
    with pytest.raises(InvalidInputError) as info:
        make()
    assert info.value.argument == name


@pytest.mark.parametrize(
    "config, kw, dt, name",
    [
        (AdaptiveConfig(delta=[1.0, 0.1]), dict(), 0.002, "delta"),
        (AdaptiveConfig(), dict(F_max=[1.0, 0.0]), 0.002, "obs.F_max"),
        (AdaptiveConfig(), dict(F_max=None), 0.002, "obs.F_max"),
        (AdaptiveConfig(), dict(xdot_o=np.zeros(2)), 0.002, "obs.F_ref"),  # F_ref (3,): mismatch
        (AdaptiveConfig(), dict(xdot_o=np.zeros(2), F_ref=np.ones(2)), 0.002, "obs.xdot_o"),
        (AdaptiveConfig(), dict(F_max=np.ones(3)), 0.002, "obs.F_max"),
        (AdaptiveConfig(), dict(xdot_o=np.zeros((3, 1))), 0.002, "obs.xdot_o"),
        (AdaptiveConfig(), dict(F_ref=[np.nan, 0.0, 0.0]), 0.002, "obs.F_ref"),
        (AdaptiveConfig(), dict(F_ref=["a", "b", "c"]), 0.002, "obs.F_ref"),
        (AdaptiveConfig(), dict(xdot_o=np.array([1j, 0, 0])), 0.002, "obs.xdot_o"),
        (AdaptiveConfig(), dict(t=float("nan")), 0.002, "obs.t"),
        (AdaptiveConfig(), dict(F_max="1,1"), 0.002, "obs.F_max"),
        (AdaptiveConfig(saturation="polytope"), dict(), 0.002, "obs.polytope"),
        (
            AdaptiveConfig(saturation="polytope"),
            dict(polytope=(np.eye(2), [1.0, -1.0])),
            0.002,
            "obs.polytope",
        ),
        (
            AdaptiveConfig(saturation="polytope"),
            dict(polytope=(np.eye(3), np.ones(3))),
            0.002,
            "obs.polytope",
        ),
        (AdaptiveConfig(), dict(), 0.0, "dt"),
        (AdaptiveConfig(), dict(), float("nan"), "dt"),
    ],
)
def test_bad_step_input(config, kw, dt, name):
    """Bad values raise where the observation is built, shapes that do not fit the robot in
    step(); either way the error names the field."""
    c = AdaptiveController("A", [0.1, 0.2], NOMINAL, config, 3)
    with pytest.raises(InvalidInputError) as info:
        c.step(obs(**kw), dt)
    assert info.value.argument == name


def test_gains_properties_and_reset():
    c = AdaptiveController("A", [0.1, 0.2], NOMINAL, AdaptiveConfig(rbf=RBF), 3)
    g0 = c.gains
    assert isinstance(g0, Gains)
    assert c.K_x.shape == (3, 2) and c.K_f.shape == (2, 3) and c.W_phi.shape == (RBF.n_features, 2)
    np.testing.assert_allclose(c.K_r, np.array([[1, 0], [0, 1], [0, 0]]) / 3)
    np.testing.assert_allclose(c.K_f.T, grasp_wrench_map([0.1, 0.2], True))
    for i in range(20):
        out = c.step(
            obs(t=i * 0.002, xdot_o=np.array([0.1, 0.0, 0.0]), F_ref=np.array([5.0, 0, 0])), 0.002
        )
        assert isinstance(out, ControlOutput)
    assert not np.allclose(c.K_x, g0.K_x)
    c.reset()
    np.testing.assert_array_equal(c.K_x, g0.K_x)
    np.testing.assert_array_equal(c.xdot_ref, np.zeros(3))


def stiff_single_robot(integration: str, steps: int = 1500) -> float:
    """A light object driven through a full wrench (f = 6) by one saturated robot: a stiff
    adaptive loop. Returns the largest |e| (inf if the gains diverged)."""
    obj = ObjectParams(3.0, np.diag([0.2, 0.3, 0.4]), 0.5, 0.05, gravity=(0.0, 0.0, 0.0))
    cfg = AdaptiveConfig(force_dim=6, integration=integration)
    c = AdaptiveController("A", [0.2, 0.0, 0.0], obj, cfg, 1)
    x, dt, worst = np.zeros(6), 0.002, 0.0
    for i in range(steps):
        t = i * dt
        F_ref = np.array([30 * np.sin(t), 20 * np.cos(t), 0.0, np.sin(t), 0.0, 0.0])
        try:
            out = c.step(Observation(t, x, F_ref, F_max=np.full(6, 5.0)), dt)
        except Da3cError:
            return np.inf
        assert np.all(np.abs(out.F_applied) <= 5.0)
        worst = max(worst, float(np.max(np.abs(out.error))))
        x = x + dt * spatial_object_accel(obj, x, c.G @ out.F_applied)
    return worst


def test_semi_implicit_integration_is_stable_where_forward_euler_diverges():
    assert stiff_single_robot("explicit") == np.inf
    assert stiff_single_robot("semi_implicit") < 0.2


def test_delayed_bus_keeps_reference_copies_close():
    """With a 50 ms delay the robots' copies of the modified reference differ (each adds its
    own term at once, the others' 25 steps later) but stay close and bounded."""
    ctrls = [AdaptiveController(k, r, NOMINAL, AdaptiveConfig(), 3) for k, r in GRASPS.items()]
    bus = CommunicationBus(delay=0.05, receivers=GRASPS)
    x, dt, spread, err = np.zeros(3), 0.002, [], []
    for i in range(5000):
        t = i * dt
        outs = team_step(ctrls, bus, t, x, e2_input(t), dt, lambda _: np.full(2, 1.0))
        refs = np.array([o.xdot_ref for o in outs])
        spread.append(float(np.max(np.ptp(refs, axis=0))))
        err.append(float(np.max(np.abs(outs[0].error))))
        wrench = sum(
            grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    assert bus.messages > 0
    assert 0.0 < max(spread) < 0.02
    assert (
        np.mean(err) < 0.03 and max(err) < 0.1
    )  # measured 0.020 / 0.042 (0.008 / 0.02 with no delay)


def test_leakage_pulls_gains_back_at_the_exact_rate():
    """σ-modification: with e = 0 the gain deviation from the initial gains decays by
    1 / (1 + dt γ σ) per step (implicit leak); σ = 0 (the paper's law) leaves it unchanged."""
    for sigma in (0.0, 0.5):
        cfg = AdaptiveConfig(gamma_x=2.0, gamma_r=2.0, gamma_f=2.0, leakage=sigma)
        c = AdaptiveController("A", GRASPS["A"], NOMINAL, cfg, 3)
        g0 = c.gains
        rng = np.random.default_rng(4)
        for i in range(100):  # some adaptation with e ≠ 0, saturated
            o = Observation(
                i * 0.002, rng.normal(size=3) * 0.1, np.array([5.0, 5.0, 0.0]), F_max=[1.0, 1.0]
            )
            c.step(o, 0.002)
        before = c.gains
        for i in range(10):  # e = 0: the measured velocity equals the reference copy
            c.step(Observation(1.0 + i * 0.002, c.xdot_ref, np.zeros(3), F_max=[1.0, 1.0]), 0.002)
        after = c.gains
        factor = (1.0 + 0.002 * 2.0 * sigma) ** -10
        np.testing.assert_allclose(after.K_r - g0.K_r, factor * (before.K_r - g0.K_r), atol=1e-14)
        np.testing.assert_allclose(after.K_x - g0.K_x, factor * (before.K_x - g0.K_x), atol=1e-14)
        np.testing.assert_allclose(after.K_f - g0.K_f, factor * (before.K_f - g0.K_f), atol=1e-14)
        assert not np.allclose(before.K_r, g0.K_r)


def test_two_phase_api_errors():
    c = AdaptiveController("A", GRASPS["A"], NOMINAL, AdaptiveConfig(), 3)
    with pytest.raises(InvalidInputError) as info:
        c.compute(obs())  # semi-implicit needs the step
    assert info.value.argument == "dt"
    out = c.compute(obs(), 0.002)
    with pytest.raises(InvalidInputError) as info:
        c.advance(out, (), 0.001)  # a different dt than compute() used
    assert info.value.argument == "dt"
    with pytest.raises(InvalidInputError) as info:
        step_team([c], [obs(), obs()], CommunicationBus(), 0.002)
    assert info.value.argument == "observations"
    frozen = AdaptiveController("A", GRASPS["A"], NOMINAL, AdaptiveConfig(adapt=False), 3)
    out = frozen.compute(obs())  # no adaptation: no dt needed
    frozen.advance(out, (), 0.002)
    np.testing.assert_array_equal(frozen.K_r, frozen.default_gains().K_r)


def test_rbf_weights_absorb_an_unmodelled_term():
    """Plant with an unmodelled constant term per robot, ẍ = A ẋ + Σ B_k (F_k − u_k)
    (``eqn:actual_model`` with U_k = W_φk*ᵀ Φ, Φ's bias feature = 1): the ideal gains plus
    W_φ* = [0; u_kᵀ] are a fixed point, and without that prior knowledge the adaptive W_φ
    removes the steady error that frozen W_φ leaves."""
    rbf = RBFConfig(centres=[[0.0, 0.0]], widths=0.1, input_indices=(0, 1))
    u = {"A": np.array([0.3, -0.2]), "B": np.array([0.1, 0.25]), "C": np.array([-0.2, 0.1])}
    ideal = ideal_gains_for_team(TRUE, NOMINAL, list(GRASPS.values()), True, rbf.n_features)

    def run(gains, gamma_phi, steps):
        cfg = AdaptiveConfig(rbf=rbf, gamma_phi=gamma_phi, gamma_x=1e-9, gamma_r=1e-9)
        ctrls = [
            AdaptiveController(k, r, NOMINAL, cfg.with_initial(g), 3)
            for (k, r), g in zip(GRASPS.items(), gains, strict=True)
        ]
        bus = CommunicationBus(receivers=GRASPS)
        x, dt, errs = np.zeros(3), 0.002, []
        for i in range(steps):
            t = i * dt
            outs = team_step(ctrls, bus, t, x, e2_input(t), dt, lambda _: np.full(2, 100.0))
            errs.append(float(np.max(np.abs(outs[0].error))))
            wrench = sum(
                grasp_wrench_map(GRASPS[c.name], True) @ (o.F_applied - u[c.name])
                for c, o in zip(ctrls, outs, strict=True)
            )
            x = x + dt * planar_object_accel(TRUE, x, wrench)
        return np.array(errs)

    with_w = [
        Gains(g.K_x, g.K_r, g.K_n, np.vstack([np.zeros(2), u[k]]), g.K_f)
        for k, g in zip(GRASPS, ideal, strict=True)
    ]
    assert np.max(run(with_w, 1.0, 1000)) < 1e-12
    adaptive = run(ideal, 200.0, 6000)
    frozen = run(ideal, 1e-9, 6000)
    late = slice(4000, None)
    # measured: 0.0012 vs 0.146 m/s
    assert np.mean(adaptive[late]) < 0.05 * np.mean(frozen[late])


def test_limit_drop_and_robot_off_mid_run():
    """E4-like events, half of E2's reference input (within the team's capability): at 6 s
    robot B's limit falls to 1/3 (applied forces obey the new limit from that step on, δ
    follows it), at 8 s robot C stops (it is no longer stepped). Robot A's effort rises, the
    team starts to saturate and broadcast, and the tracking stays bounded."""
    ctrls = {k: AdaptiveController(k, r, NOMINAL, AdaptiveConfig(), 3) for k, r in GRASPS.items()}
    bus = CommunicationBus(receivers=GRASPS)
    x, dt = np.zeros(3), 0.002
    effort_a: dict[str, list[float]] = {"before": [], "after": []}
    errs, sent = [], {"before": 0, "after": 0}
    for i in range(8000):
        t = i * dt
        limits = {"A": 1.0, "B": 1.0 / 3.0 if t >= 6.0 else 1.0, "C": 1.0}
        active = [c for k, c in ctrls.items() if not (k == "C" and t >= 8.0)]
        F_ref = 0.5 * e2_input(t)
        obs_list = [Observation(t, x, F_ref, F_max=np.full(2, limits[c.name])) for c in active]
        outs = step_team(active, obs_list, bus, dt)
        wrench = np.zeros(3)
        for c, o in zip(active, outs, strict=True):
            assert np.all(np.abs(o.F_applied) <= limits[c.name])
            wrench += grasp_wrench_map(GRASPS[c.name], True) @ o.F_applied
            sent["before" if t < 6.0 else "after"] += o.message is not None
            if c.name == "A":
                if t < 6.0 or t >= 8.0:
                    effort_a["before" if t < 6.0 else "after"].append(
                        float(o.F_applied @ o.F_applied)
                    )
                errs.append(float(np.max(np.abs(o.error))))
        x = x + dt * planar_object_accel(TRUE, x, wrench)
    rms_before = np.sqrt(np.mean(effort_a["before"][-3000:]))
    rms_after = np.sqrt(np.mean(effort_a["after"]))
    assert rms_after > 1.2 * rms_before
    # saturated share of robot-steps: 0.16 before (start-up transient), 0.68 after
    assert sent["after"] / 11000 > 3 * sent["before"] / 9000
    # bounded while the gains re-adapt to the smaller team (measured: max 0.047, last 6 s 0.034)
    assert max(errs) < 0.1 and np.mean(errs[-3000:]) < 0.05
