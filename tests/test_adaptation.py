"""Robust adaptation laws and the delay-aware message exchange: projection property, closed-form
leak, a scalar MRAC example, exact late-message compensation, boundedness under a delayed bus,
bad settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

from da3c_opt.control import (
    AdaptiveConfig,
    AdaptiveController,
    CommunicationBus,
    ObjectParams,
    Observation,
    grasp_wrench_map,
    planar_object_accel,
    step_team,
)
from da3c_opt.control.adaptation import AdaptationLaw, GainBounds, gain_step
from da3c_opt.control.message_age import LateMessages, MessagePolicy
from da3c_opt.control.reference import ReferenceModel
from da3c_opt.errors import Da3cError, InvalidInputError


def v_term(theta, star, gamma):
    """tr((Θ − Θ*)ᵀ Γ⁻¹ (Θ − Θ*)) for a diagonal Γ given as a vector."""
    d = theta - star
    return float(np.sum(d * d / gamma[:, None]))


def test_projection_is_the_metric_projection_and_never_increases_the_lyapunov_term():
    """Clipping to the box is (a) inside the box, (b) the minimiser of the Γ⁻¹-weighted
    distance (checked with L-BFGS-B, an independent solver), (c) never increases
    tr(Θ̃ᵀ Γ⁻¹ Θ̃) for any Θ* in the box."""
    rng = np.random.default_rng(0)
    law = AdaptationLaw.named("projection")
    limits = np.array([[1.0], [0.5], [2.0], [0.2]])
    gamma = np.array([1e5, 10.0, 1.0, 200.0])
    worst = -np.inf
    for _ in range(300):
        theta = rng.normal(scale=2.0, size=(4, 2))
        star = rng.uniform(-1.0, 1.0, size=(4, 2)) * limits
        new = law.step(theta, theta, np.zeros((4, 2)), 0.0, gamma, 0.0, limits)
        assert np.all(np.abs(new) <= limits + 1e-15)
        worst = max(worst, v_term(new, star, gamma) - v_term(theta, star, gamma))
    assert worst <= 1e-12
    theta = rng.normal(scale=2.0, size=(4, 2))
    res = minimize(
        lambda x: v_term(x.reshape(4, 2), theta, gamma),
        np.zeros(8),
        bounds=[(-lim, lim) for lim in np.repeat(limits[:, 0], 2)],
        method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12},
    )
    np.testing.assert_allclose(
        res.x.reshape(4, 2),
        law.step(theta, theta, np.zeros((4, 2)), 0.0, gamma, 0.0, limits),
        atol=1e-6,
    )


def test_leak_matches_its_closed_form():
    """Θ̇ = −γ (g + λ (Θ − Θ_0)) with constant g: Θ_n − Θ_∞ = (1 + dt λ γ)^−n (Θ_0' − Θ_∞),
    Θ_∞ = Θ_0 − g / λ, also where the explicit leak would be unstable (dt λ γ = 200)."""
    theta0 = np.array([[0.5, -0.2]])
    g = np.array([[0.3, 0.1]])
    for gamma, lam, dt in ((2.0, 0.5, 0.002), (1e5, 1.0, 0.002)):
        gam = np.array([gamma])
        theta = theta0.copy() + 0.7
        start = theta.copy()
        inf = theta0 - g / lam
        for _ in range(50):
            theta = gain_step(theta, theta0, g, dt, gam, lam)
        factor = (1.0 + dt * lam * gamma) ** -50
        np.testing.assert_allclose(theta - inf, factor * (start - inf), rtol=1e-9, atol=1e-13)
        # the same with a (1, 1) matrix Γ (the solve branch)
        theta_m = start.copy()
        for _ in range(50):
            theta_m = gain_step(theta_m, theta0, g, dt, np.array([[gamma]]), lam)
        np.testing.assert_allclose(theta_m, theta, rtol=1e-12, atol=1e-14)


def test_e_modification_leak_scales_with_the_error():
    law = AdaptationLaw.named("e_mod", nu=3.0)
    assert law.leak(np.array([0.0, 0.0])) == 0.0
    assert law.leak(np.array([3.0, 4.0])) == pytest.approx(15.0)
    sig = AdaptationLaw.named("sigma", sigma=0.25)
    assert sig.leak(np.array([3.0, 4.0])) == 0.25
    nrm = AdaptationLaw.named("normalized", kappa=0.5)
    z, ePB = np.array([1.0, 2.0]), np.array([0.5])
    np.testing.assert_allclose(nrm.direction(z, ePB), np.outer(z, ePB) / (1.0 + 0.5 * 5.0))


def scalar_mrac(law: AdaptationLaw, T: float = 60.0, dt: float = 1e-3):
    """ẋ = a x + b u (a = 1, unstable; b = 1), reference ẋ_m = −2 x_m + 2 r, u = θᵀ [x, r],
    Θ̇ = −γ [x, r] e p b with p = 1/4 (P a_m + a_m P = −1). Ideal θ* = (−3, 2)."""
    a, am, bm, gamma = 1.0, -2.0, 2.0, np.array([20.0, 20.0])
    theta = np.zeros((2, 1))
    theta0 = theta.copy()
    limits = np.array([[4.0], [4.0]])
    x = xm = 0.0
    hist = []
    for i in range(int(T / dt)):
        t = i * dt
        r = np.sin(t) + np.sin(2.7 * t)
        e = x - xm
        z = np.array([x, r])
        ePB = np.array([e * 0.25])
        lam = law.leak(ePB) if law.leaks else 0.0
        theta = law.step(theta, theta0, law.direction(z, ePB), dt, gamma, lam, limits)
        u = float(z @ theta[:, 0])
        x, xm = x + dt * (a * x + u), xm + dt * (am * xm + bm * r)
        hist.append(theta[:, 0].copy())
    return np.array(hist)


@pytest.mark.parametrize("name", ["paper", "projection", "normalized"])
def test_scalar_mrac_converges_to_the_matching_gains(name):
    """A persistently exciting reference (two sines): the paper's law, the projection (box
    containing θ*) and the normalised law all converge to the matching gains θ* = (−3, 2);
    the projection keeps |θ| <= 4 on the way."""
    hist = scalar_mrac(AdaptationLaw.named(name))
    np.testing.assert_allclose(hist[-1], [-3.0, 2.0], atol=0.05)
    if name == "projection":
        assert np.abs(hist).max() <= 4.0


def test_scalar_mrac_e_modification_vanishes_with_the_error_sigma_does_not():
    """e-modification (ν = 0.05): the leak vanishes with the error, so θ reaches θ*;
    σ-modification (σ = 0.01, a weaker leak) keeps a bias towards Θ_0 = 0 (its fixed point
    balances the leak against the excitation)."""
    hist = scalar_mrac(AdaptationLaw.named("e_mod", nu=0.05))
    np.testing.assert_allclose(hist[-1], [-3.0, 2.0], atol=0.01)
    sig = scalar_mrac(AdaptationLaw.named("sigma", sigma=0.01))
    assert np.abs(sig[-1] - [-3.0, 2.0]).max() > 0.2
    assert np.all(np.abs(sig[-1]) < np.abs([-3.0, 2.0]))  # pulled towards 0


def reference_run(policy, delay_steps, w, steps, dt=0.002):
    """A reference model x⁺ = x + dt (A x + B (u + Σ w)) fed messages w_i published at step i
    and received ``delay_steps`` later."""
    ref = ReferenceModel.from_params(ObjectParams(8.0, 3.0, 5.0, 2.0), True)
    A, B = ref.A_star, ref.B_star
    late = LateMessages(policy, A, B)
    x = np.zeros(3)
    for i in range(steps):
        t = i * dt
        j = i - delay_steps
        received = [(j * dt, w[j], "j")] if 0 <= j < len(w) else []
        now, inc = late.split(received, t, dt)
        u = np.zeros(3) if now is None else now
        x = x + dt * (A @ x + B @ u)
        if inc is not None:
            x = x + inc
    return x


def test_compensated_late_messages_equal_the_zero_delay_reference():
    """Linear reference model: once every message of a 50 ms delayed bus has arrived, the
    compensated copy equals the zero-delay copy to rounding; the paper's use of late messages
    does not; discarding messages older than max_age < delay equals receiving none."""
    rng = np.random.default_rng(1)
    w = rng.normal(size=(60, 3))
    steps = 60 + 25 + 10
    exact = reference_run(MessagePolicy("paper"), 0, w, steps)
    comp = reference_run(MessagePolicy("compensate"), 25, w, steps)
    np.testing.assert_allclose(comp, exact, rtol=1e-12, atol=1e-15)
    naive = reference_run(MessagePolicy("paper"), 25, w, steps)
    assert np.abs(naive - exact).max() > 1e-3 * np.abs(exact).max()
    none = reference_run(MessagePolicy("paper"), 0, np.zeros((0, 3)), steps)
    stale = reference_run(MessagePolicy("discard", max_age=0.04), 25, w, steps)
    np.testing.assert_array_equal(stale, none)
    fresh = reference_run(MessagePolicy("discard", max_age=0.06), 25, w, steps)
    np.testing.assert_array_equal(fresh, naive)


def held_run(policy, delay_steps, w, steps, keep=None, dt=0.002):
    """:func:`reference_run` with the ``hold`` prediction added to the state after each step,
    messages published at every step i < len(w) (those with ``keep[i]`` False dropped)."""
    ref = ReferenceModel.from_params(ObjectParams(8.0, 3.0, 5.0, 2.0), True)
    A, B = ref.A_star, ref.B_star
    late = LateMessages(policy, A, B)
    x = np.zeros(3)
    used = []
    for i in range(steps):
        t = i * dt
        j = i - delay_steps
        ok = 0 <= j < len(w) and (keep is None or keep[j])
        received = [(j * dt, w[j], "j")] if ok else []
        now, inc = late.split(received, t, dt)
        u = np.zeros(3) if now is None else now
        x = x + dt * (A @ x + B @ u)
        if inc is not None:
            x = x + inc
        pred = late.prediction(t, dt)
        used.append(x if pred is None else x + pred)
    return np.array(used)


def test_hold_predicts_a_constant_sender_exactly_through_a_delay():
    """A sender publishing the same wrench at every step: the zero-delay copy (paper policy,
    every message on time) is what ``hold`` reconstructs at every step through a 50 ms delay
    (the in-flight messages predicted); ``compensate`` misses the messages in flight. On a
    zero-delay lossy bus ``hold`` predicts nothing: it equals the paper policy."""
    w = np.tile([0.3, -0.2, 0.05], (200, 1))
    steps = 230
    exact = held_run(MessagePolicy("paper"), 0, w, steps)
    held = held_run(MessagePolicy("hold", hold=0.02), 25, w, steps)
    np.testing.assert_allclose(held[25:200], exact[25:200], rtol=1e-9, atol=1e-14)
    comp = held_run(MessagePolicy("compensate"), 25, w, steps)
    assert np.abs(comp[100] - exact[100]).max() > 0.1 * np.abs(exact[100]).max()
    keep = np.random.default_rng(3).random(200) >= 0.5
    lossy = held_run(MessagePolicy("hold", hold=0.05), 0, w, steps, keep)
    paper = held_run(MessagePolicy("paper"), 0, w, steps, keep)
    np.testing.assert_allclose(lossy, paper, rtol=1e-12, atol=1e-15)
    assert np.abs(paper[199] - exact[199]).max() > 0.1 * np.abs(exact[199]).max()


def test_hold_stops_predicting_a_silent_sender_and_decays():
    """After the sender's last arrival the prediction lasts ``hold`` seconds, then the copy is
    what was received (a sender that stopped saturating); with a decay time T the predicted
    wrench of step i after publication is w·exp(−i dt / T) (checked against the sum)."""
    w = np.tile([0.3, -0.2, 0.05], (50, 1))
    none_after = held_run(MessagePolicy("compensate"), 10, w, 120)
    held = held_run(MessagePolicy("hold", hold=0.02), 10, w, 120)
    # last message (step 49) arrives at step 59; prediction ends after step 59 + 10
    np.testing.assert_allclose(held[70:], none_after[70:], rtol=1e-12, atol=1e-15)
    assert np.abs(held[65] - none_after[65]).max() > 1e-4
    ref = ReferenceModel.from_params(ObjectParams(8.0, 3.0, 5.0, 2.0), True)
    A, B, dt, T = ref.A_star, ref.B_star, 0.002, 0.01
    late = LateMessages(MessagePolicy("hold", hold_decay=T), A, B)
    Phi = np.eye(3) + dt * A
    expect = sum(
        np.linalg.matrix_power(Phi, 7 - i) @ (dt * np.exp(-i * dt / T) * B) for i in range(1, 8)
    )
    np.testing.assert_allclose(late.held(7, dt), expect, rtol=1e-12)


@pytest.mark.parametrize(
    ("key", "value"), [("hold", 0.0), ("hold", float("inf")), ("hold_decay", -1.0)]
)
def test_hold_parameters_are_checked(key, value):
    with pytest.raises(InvalidInputError, match=f"message_{key}"):
        MessagePolicy("hold", **{key: value})


LIGHT = ObjectParams(6.0, 3.0, 2.0, 2.0)
LIGHT_GRASPS = {
    "A": np.array([0.2, 0.0]),
    "B": np.array([-0.1, 0.17]),
    "C": np.array([-0.1, -0.17]),
}


def delayed_team(adaptation, delay: float, T: float = 1.0, dt: float = 0.002):
    """A light object (6 kg, nominal 80 %), three robots with F_max = 0.5 N saturated by
    F_t* of 5–6 N, E2's adaptation gains, a delayed bus. Returns (max |gain| per block over
    the run, max |F_nominal|, max |z|, max |e|) or raises what the controllers raise."""
    cfg = AdaptiveConfig(gamma_x=1e5, gamma_r=1e3, gamma_f=50.0, adaptation=adaptation)
    nominal = LIGHT.scaled(0.8)
    ctrls = [AdaptiveController(k, r, nominal, cfg, 3) for k, r in LIGHT_GRASPS.items()]
    bus = CommunicationBus(delay=delay, receivers=LIGHT_GRASPS)
    x = np.zeros(3)
    F_max = np.array([0.5, 0.5])
    gmax = np.zeros(5)
    f_nom = z_max = e_max = 0.0
    for i in range(int(T / dt)):
        t = i * dt
        F_ref = np.array([6 * np.sin(0.9 * t), 5 * np.sin(1.3 * t + 1), 0.0])
        outs = step_team(ctrls, [Observation(t, x, F_ref, F_max=F_max) for _ in ctrls], bus, dt)
        for c, o in zip(ctrls, outs, strict=True):
            blocks = [np.abs(K).max() if K.size else 0.0 for K in c.gains.as_tuple()]
            gmax = np.maximum(gmax, blocks)
            f_nom = max(f_nom, float(np.abs(o.F_nominal).max()))
            e_max = max(e_max, float(np.abs(o.error).max()))
        z_max = max(z_max, float(np.abs(x).sum() + np.abs(F_ref).sum()))
        wrench = sum(
            grasp_wrench_map(LIGHT_GRASPS[c.name], True) @ o.F_applied
            for c, o in zip(ctrls, outs, strict=True)
        )
        x = x + dt * planar_object_accel(LIGHT, x, wrench)
    return gmax, f_nom, z_max, e_max


def test_paper_law_diverges_on_a_delayed_bus_and_projection_stays_in_its_box():
    """With a 50 ms delay the paper's law diverges within 1 s (the controller raises); with
    projection every gain stays in its box at every step, so the nominal command obeys
    |F_j| <= Σ_i |z_i| · bound_i (z = [ẋ_o, F_t*, N_cg = 0], no RBF)."""
    with pytest.raises(Da3cError, match="diverged"):
        delayed_team("paper", 0.05)
    law = AdaptationLaw.named("projection")
    gmax, f_nom, z_max, e_proj = delayed_team(law, 0.05)
    b = law.bounds
    assert b is not None
    bounds = np.array([b.K_x, b.K_r, b.K_n, b.W_phi, b.K_f])
    assert np.all(gmax <= bounds + 1e-12)
    assert f_nom <= z_max * max(b.K_x, b.K_r) + 1e-9
    # bounded is not small: the gains sit on the box and the reference copies run off
    assert e_proj > 0.5  # measured 2.6 m/s
    # the e-modification inside the box (``robust``) keeps the error small on the same run
    *_, e_rob = delayed_team("robust", 0.05)
    assert e_rob < 0.05  # measured 0.011 m/s over 3 s


@pytest.mark.parametrize(
    "changes, argument",
    [
        ({"adaptation": "magic"}, "adaptation"),
        ({"adaptation": 3}, "adaptation"),
        ({"exchange": "oracle"}, "exchange"),
        ({"exchange": MessagePolicy}, "exchange"),
        ({"leakage": 0.1, "adaptation": "robust"}, "leakage"),
    ],
)
def test_bad_adaptation_settings(changes, argument):
    with pytest.raises(InvalidInputError) as info:
        AdaptiveConfig(**changes)
    assert info.value.argument == argument


@pytest.mark.parametrize(
    "make, argument",
    [
        (lambda: AdaptationLaw.named("sigma", sigma=-1.0), "adaptation.sigma"),
        (lambda: AdaptationLaw.named("e_mod", nu=float("nan")), "adaptation.nu"),
        (lambda: GainBounds(K_x=0.0), "projection_bounds.K_x"),
        (lambda: GainBounds(W_phi=float("inf")), "projection_bounds.W_phi"),
        (lambda: MessagePolicy("discard", max_age=-0.1), "max_message_age"),
        (lambda: MessagePolicy("discard", max_age=float("nan")), "max_message_age"),
    ],
)
def test_bad_law_parameters(make, argument):
    with pytest.raises(InvalidInputError) as info:
        make()
    assert info.value.argument == argument


def test_projection_bound_excluding_the_initial_gains_is_rejected():
    """Default K_fᵀ = G_k has entries 1: a bound of 0.5 on K_f excludes it."""
    law = AdaptationLaw.named("projection", bounds=GainBounds(K_f=0.5))
    cfg = AdaptiveConfig(adaptation=law)
    with pytest.raises(InvalidInputError) as info:
        AdaptiveController("A", LIGHT_GRASPS["A"], LIGHT, cfg, 3)
    assert info.value.argument == "projection_bounds.K_f"
    AdaptiveController("A", LIGHT_GRASPS["A"], LIGHT, AdaptiveConfig(adaptation="projection"), 3)


def test_paper_adaptation_is_the_default_law_bit_for_bit():
    """``adaptation="paper"`` and an unbounded, leak-free projection-free law give the same
    trajectory as the default config."""
    outs = []
    for cfg in (AdaptiveConfig(), AdaptiveConfig(adaptation="paper")):
        c = AdaptiveController("A", LIGHT_GRASPS["A"], LIGHT, cfg, 3)
        rng = np.random.default_rng(3)
        for i in range(50):
            obs = Observation(i * 0.002, rng.normal(size=3), rng.normal(size=3), F_max=[0.5, 0.5])
            c.step(obs, 0.002)
        outs.append(np.concatenate([K.ravel() for K in c.gains.as_tuple()]))
    np.testing.assert_array_equal(outs[0], outs[1])


def test_robust_without_delay_is_the_projected_paper_law():
    """``robust`` leaks only after a late message: on a zero-delay bus it is the projection
    law bit for bit (the box does not bind here, so the paper's law too); on a delayed bus
    the e-modification acts."""
    zero = [delayed_team(name, 0.0, T=0.4) for name in ("robust", "projection", "paper")]
    for other in zero[1:]:
        np.testing.assert_array_equal(zero[0][0], other[0])
        assert zero[0][1:] == other[1:]
    late = [delayed_team(name, 0.05, T=0.4) for name in ("robust", "projection")]
    assert late[0][3] < late[1][3]


def test_hold_exchange_runs_on_the_python_engine_with_a_reason():
    """The generated engine has no mirror of ``hold``: ``auto`` falls back to the Python loop
    and says why; a scenario file's hold keys are checked where they enter."""
    from da3c_opt.errors import ScenarioError
    from da3c_opt.team.generated import applicable
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import BusSpec, load_scenario, scenario_from_dict

    sc = load_scenario("e2")
    ctrl = dataclasses.replace(sc.controller, exchange="hold", message_hold=0.01)
    sc = dataclasses.replace(sc, controller=ctrl, duration=0.02)
    bus = BusSpec(delay=0.004)
    why = applicable(sc, bus=bus)
    assert why is not None and "hold" in why
    run = simulate(sc, "v", bus=bus, engine="auto")
    assert run.engine == "python" and "hold" in (run.engine_reason or "")
    bad = _with_controller({"exchange": "hold", "message_hold": 0.0})
    with pytest.raises(ScenarioError, match="controller.message_hold"):
        scenario_from_dict(bad, source="t")
    good = scenario_from_dict(_with_controller({"message_hold_decay": 0.05}), source="t")
    assert good.controller.message_hold_decay == 0.05


def _with_controller(extra):
    """E2's scenario table with ``extra`` keys in ``[controller]``."""
    from pathlib import Path

    import tomllib

    import da3c_opt

    path = Path(da3c_opt.__file__).parent / "scenarios" / "e2.toml"
    data = tomllib.loads(path.read_text())
    data["controller"].update(extra)
    return data
