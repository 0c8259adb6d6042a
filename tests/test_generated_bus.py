"""The generated team engine on a lossy and/or delayed bus, each message-age policy, against the
Python engine (CommunicationBus + step_team + LateMessages): every log to 1e-9.

Ground truth: the Python path of ``simulate`` on the same scenario and bus (same seed, so the
same loss draws, :meth:`CommunicationBus.link_draws`). Each run is E2 with every robot's force
limit scaled to 0.3 at 0.1 s (so the team saturates and talks) and robot C switched off at
0.6 s; each run also checks that its bus did change the Python run (else the comparison would
not exercise it). Most runs use the interpreted chunk function (``engine="casadi"``, the same
expression graph as the compiled one, no compile time); two use the compiled C.
"""

from __future__ import annotations

import dataclasses
import functools

import casadi as ca
import numpy as np
import pytest

from da3c_opt.control.bus import CommunicationBus, DeficiencyMessage
from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.bus_step import exchange_step, line_advance, line_view
from da3c_opt.symbolic.team_step import TeamStepLayout
from da3c_opt.team import generated as fast_team
from da3c_opt.team.generated_bus import delivery_lag, message_use
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import BusSpec, EventSpec, load_scenario

FIELDS = ("pose", "xdot", "xdot_ref", "F_nominal", "F_bar", "F_applied", "deficiency", "F_max")
DT = 0.002


def scenario(exchange: str = "paper", max_age: float = float("inf")):
    sc = load_scenario("e2")
    events = tuple(
        EventSpec(t=0.1, kind="force_scale", value=0.3, robot=r) for r in ("A", "B", "C")
    ) + (EventSpec(t=0.6, kind="robot_off", robot="C"),)
    ctrl = dataclasses.replace(sc.controller, exchange=exchange, max_message_age=max_age)
    return dataclasses.replace(sc, events=events, duration=1.0, controller=ctrl)


def assert_same_run(a, b, rtol=1e-9):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape, f
        err = np.abs(x - y)
        tol = rtol * (1.0 + np.abs(y))  # abs + rel
        assert np.all(err <= tol), f"{f}: max |diff| {err.max():.3e}"
    np.testing.assert_array_equal(a.sent, b.sent)
    np.testing.assert_array_equal(a.active, b.active)
    assert a.messages == b.messages and a.bytes == b.bytes


def check(sc, bus, aware=True, engine="casadi", chunk=25):
    py = simulate(sc, "v", aware=aware, bus=bus, engine="python")
    gen = fast_team.simulate_generated(sc, "v", aware, None, bus, sc.duration, False, engine, chunk)
    assert_same_run(gen, py)
    if aware:
        assert py.messages > 300  # the team talks
        lossless = lossless_run(sc.controller.exchange, sc.controller.max_message_age)
        assert np.abs(lossless.xdot_ref - py.xdot_ref).max() > 1e-6  # the bus changed the run
    return py, gen


@functools.lru_cache(maxsize=8)
def lossless_run(exchange: str, max_age: float):
    return simulate(scenario(exchange, max_age), "v", engine="python")


BUSES = {
    "drop0.2": BusSpec(drop=0.2, seed=1),
    "drop0.5": BusSpec(drop=0.5, seed=2),
    "delay1step": BusSpec(delay=DT),
    "delay20ms": BusSpec(delay=0.02),
    "delay50ms": BusSpec(delay=0.05),
    "delay100ms": BusSpec(delay=0.1),
    "drop0.2_delay20ms": BusSpec(drop=0.2, delay=0.02, seed=3),
    "drop0.5_delay100ms": BusSpec(drop=0.5, delay=0.1, seed=4),
}


@pytest.mark.parametrize("name", list(BUSES))
def test_paper_exchange_agrees(name):
    check(scenario(), BUSES[name])


@pytest.mark.parametrize(
    "exchange, max_age, name",
    [
        ("discard", float("inf"), "drop0.5_delay100ms"),  # every message enters, summed first
        ("discard", 0.03, "drop0.2_delay20ms"),  # 20 ms <= 30 ms: used
        ("discard", 0.03, "delay50ms"),  # 50 ms > 30 ms: every message stale, ignored
        ("compensate", float("inf"), "delay1step"),
        ("compensate", float("inf"), "drop0.5_delay100ms"),
        ("compensate", float("inf"), "drop0.5"),  # zero age: enters the current step
        ("compensate", 0.06, "delay50ms"),
    ],
)
def test_message_age_policies_agree(exchange, max_age, name):
    check(scenario(exchange, max_age), BUSES[name])


def test_agnostic_on_a_lossy_delayed_bus_agrees():
    py, _ = check(scenario(), BUSES["drop0.5_delay100ms"], aware=False)
    assert py.messages == 0


def test_compiled_engine_agrees():
    check(scenario("compensate"), BUSES["drop0.2_delay20ms"], engine="generated", chunk=10)


def test_deterministic_given_the_seed():
    sc = scenario()
    a = simulate(sc, "v", bus=BusSpec(drop=0.5, delay=0.02, seed=7), engine="casadi")
    b = simulate(sc, "v", bus=BusSpec(drop=0.5, delay=0.02, seed=7), engine="casadi")
    c = simulate(sc, "v", bus=BusSpec(drop=0.5, delay=0.02, seed=8), engine="casadi")
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert np.abs(a.xdot_ref - c.xdot_ref).max() > 1e-6


def test_delivery_lag_follows_the_bus_rounding():
    """The lag in steps is what CommunicationBus.deliver gives, message by message."""
    for delay in (0.0, 1e-9, DT, 0.003, 0.02, 0.05, 0.1, 0.0100000011):
        bus = CommunicationBus(delay=delay, receivers="AB")
        arrival = {}
        for i in range(120):
            bus.publish(DeficiencyMessage("A", i * DT, np.zeros(2), np.full(3, float(i))))
            for m in bus.deliver(i * DT, "B"):
                arrival[int(m.wrench[0])] = i
        lags = {i - int(k) for k, i in arrival.items()}
        assert lags == {delivery_lag(DT, delay, 120)}, delay
    # within rounding of the 1e-9 tolerance the lag changes along the run: not covered
    assert delivery_lag(DT, 0.01 + 1e-9, 3001) is None
    why = fast_team.applicable(scenario(), bus=BusSpec(delay=0.01 + 1e-9))
    assert why is not None and "bus delay" in why
    with pytest.raises(InvalidInputError) as exc:
        simulate(scenario(), "v", bus=BusSpec(delay=0.01 + 1e-9), engine="generated")
    assert exc.value.argument == "engine"
    # auto falls back to the Python engine there
    a = simulate(scenario(), "v", bus=BusSpec(delay=0.01 + 1e-9), duration=0.2, engine="auto")
    b = simulate(scenario(), "v", bus=BusSpec(delay=0.01 + 1e-9), duration=0.2, engine="python")
    np.testing.assert_array_equal(a.xdot_ref, b.xdot_ref)


def test_message_use_of_each_policy():
    assert message_use("paper", 0.01, 25, DT, 500) == ("paper", 0)
    assert message_use("discard", 0.06, 25, DT, 500) == ("now", 0)
    assert message_use("discard", 0.04, 25, DT, 500) == ("ignore", 0)
    assert message_use("compensate", np.inf, 25, DT, 500) == ("late", 25)
    assert message_use("compensate", np.inf, 0, DT, 500) == ("now", 0)
    # an age on the max_age boundary (to rounding) is not decided the same at every step
    assert message_use("discard", 25 * DT - 1e-9, 25, DT, 500)[0] is None


def test_exposed_bus_quantities_match_the_bus():
    """received / late / age per receiver and the input u of exchange_step, stepped alongside a
    real CommunicationBus (delay 2 steps, drop 0.5) with random publications."""
    K, L, p = 3, 2, 0.5
    layout = TeamStepLayout(3, 0, (0, 1, 2), True, True, bus_lag=L, bus_lossy=True)
    n_line = L * K * (3 + K)
    x = ca.SX.sym("x", n_line)
    u = ca.SX.sym("u", 3 + K * K)
    par = ca.SX.sym("p", 1)
    on = ca.SX.sym("on", K)
    sat = ca.SX.sym("sat", K)
    own = ca.SX.sym("own", K, 3)
    robots = [{"on": on[k], "sat": sat[k], "own": [own[k, i] for i in range(3)]} for k in range(K)]
    F_ref = [u[i] for i in range(3)]
    ex = exchange_step(layout, robots, F_ref, line_view(layout, x, 0), u, par, (0, 3, 1))
    f = ca.Function(
        "bus",
        [x, u, par, on, sat, own],
        [
            line_advance(layout, x, ca.vertcat(*ex.line_next), 0),
            ca.vertcat(*ex.received),
            ca.vertcat(*ex.late),
            ca.vertcat(*ex.age),
            ca.horzcat(*[ca.vertcat(*ur) for ur in ex.u]),
        ],
    )
    names = "ABC"
    bus = CommunicationBus(drop_probability=p, delay=L * DT, seed=5, receivers=names, dt=DT)
    draws = CommunicationBus(drop_probability=p, seed=5, receivers=names, dt=DT)
    rng = np.random.default_rng(0)
    line = np.zeros(n_line)
    total = 0
    for i in range(60):
        t = i * DT
        on_i = (rng.random(K) < 0.9).astype(float)
        sat_i = (rng.random(K) < 0.6).astype(float)
        own_i = rng.standard_normal((K, 3))
        F_i = rng.standard_normal(3)
        keep = (draws.link_draws(1)[0] >= p).astype(float).ravel()
        for k in range(K):
            if on_i[k] and sat_i[k]:
                bus.publish(DeficiencyMessage(names[k], t, np.zeros(2), own_i[k]))
        res = f(line, np.concatenate([F_i, keep]), DT, on_i, sat_i, own_i)
        line = np.asarray(res[0]).ravel()
        for r in range(K):
            got = bus.deliver(t, names[r])
            total += len(got)
            assert float(res[1][r]) == len(got)
            oldest = max((t - m.t for m in got), default=0.0)
            assert float(res[2][r]) == float(oldest > 0.5 * DT)
            assert float(res[3][r]) == pytest.approx(oldest, abs=1e-15)
            u_r = F_i + own_i[r] + sum((m.wrench for m in got), np.zeros(3))
            np.testing.assert_allclose(np.asarray(res[4])[:, r], u_r, rtol=0, atol=1e-14)
    assert total > 20


@pytest.mark.parametrize("seed, duration", [(4, 0.5), (10, 1.0)], ids=["lossy_delayed", "stops"])
def test_reliability_scenario_same_on_both_engines(seed, duration):
    """A random team of the safety campaign (box, fixed polygons; seed 4: 50 ms and drop 0.5;
    seed 10: the paper law diverges at 0.754 s and the run is stopped) gives the same outcome
    on the generated engine as on the team loop with its probes."""
    from da3c_opt.reliability import random_case, run_random_scenario
    from da3c_opt.reliability.generated_run import generated_reason
    from da3c_opt.reliability.perturbed import Perturbation

    kw = {"delays": (0.0, 0.05, 0.1), "drops": (0.0, 0.5)}
    assert generated_reason(random_case(seed, duration, **kw), Perturbation(), None) is None
    a = run_random_scenario(seed, duration, engine="python", **kw)
    b = run_random_scenario(seed, duration, engine="casadi", **kw)
    assert a.status == b.status and a.params == b.params
    ra, rb = a.report, b.report
    assert ra is not None and rb is not None
    assert (ra.violations, ra.messages, ra.finite) == (rb.violations, rb.messages, rb.finite)
    for f in ("max_force_ratio", "max_box_ratio", "max_torque_ratio", "max_error"):
        assert getattr(ra, f) == pytest.approx(getattr(rb, f), rel=1e-9, abs=1e-12), f
    np.testing.assert_allclose(ra.mean_abs_error, rb.mean_abs_error, rtol=1e-9, atol=1e-12)
    if seed == 4:
        assert a.params["delay"] == 0.05 and a.params["drop"] == 0.5 and ra.messages > 100
        # the probes, computed from the logs afterwards, equal the loop's hooks
        from da3c_opt.reliability import simulate_perturbed

        case = random_case(seed, duration, **kw)
        pa = simulate_perturbed(case, truncate=True, engine="python")
        pb = simulate_perturbed(case, truncate=True, engine="casadi")
        np.testing.assert_allclose(pb.poly_ratio, pa.poly_ratio, rtol=1e-9, atol=1e-12)
        assert pa.virtual_tau_ratio is not None and pb.virtual_tau_ratio is not None
        np.testing.assert_allclose(pb.virtual_tau_ratio, pa.virtual_tau_ratio, rtol=1e-9)
        np.testing.assert_allclose(pb.xdot_measured, pa.xdot_measured, rtol=1e-9, atol=1e-12)
        assert pa.gains_finite and pb.gains_finite and pa.error == pb.error == ""
    else:
        assert a.status.startswith("error") and a.params["t_stop"] is not None
