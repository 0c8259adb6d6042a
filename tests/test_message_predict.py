"""The ``predict`` message exchange (``control.message_age``): linear extrapolation of each
sender's in-flight wrench from its time-stamped messages, clipped relative to what it sent."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from da3c_opt.control.message_age import LateMessages, MessagePolicy
from da3c_opt.control.object_model import ObjectParams
from da3c_opt.control.reference import ReferenceModel
from da3c_opt.errors import InvalidInputError, ScenarioError

DT = 0.002


def _model():
    ref = ReferenceModel.from_params(ObjectParams(8.0, 3.0, 5.0, 2.0), True)
    return ref.A_star, ref.B_star


def copies(policy, delay_steps, w, steps, keep=None):
    """A receiver's copy of the reference (state after each step, prediction added) for one
    sender publishing w[i] at step i < len(w) (dropped where ``keep[i]`` is False), delivered
    ``delay_steps`` steps late."""
    A, B = _model()
    late = LateMessages(policy, A, B)
    x = np.zeros(3)
    used = []
    for i in range(steps):
        t = i * DT
        j = i - delay_steps
        ok = 0 <= j < len(w) and (keep is None or keep[j])
        now, inc = late.split([(j * DT, w[j], "j")] if ok else [], t, DT)
        x = x + DT * (A @ x + B @ (np.zeros(3) if now is None else now))
        if inc is not None:
            x = x + inc
        pred = late.prediction(t, DT)
        used.append(x if pred is None else x + pred)
    return np.array(used)


def ramp_wrenches(n=200):
    i = np.arange(n)[:, None]
    return np.array([0.3, -0.2, 0.05]) + i * DT * np.array([1.5, 0.8, -0.1])


def test_predict_reconstructs_a_ramping_sender_through_a_delay():
    """A sender whose wrench grows linearly: with no clip, ``predict`` gives at every step the
    copy a zero-delay bus gives (ground truth: the paper policy with every message on time);
    ``hold`` (the last wrench held) misses the growth by a clear margin."""
    w = ramp_wrenches()
    exact = copies(MessagePolicy("paper"), 0, w, 230)
    pol = MessagePolicy("predict", rate_window=0.01, rate_clip=math.inf)
    pred = copies(pol, 25, w, 230)
    np.testing.assert_allclose(pred[30:200], exact[30:200], rtol=1e-9, atol=1e-13)
    held = copies(MessagePolicy("hold"), 25, w, 230)
    gap = np.abs(held[150] - exact[150]).max()
    assert gap > 100 * np.abs(pred[150] - exact[150]).max() and gap > 1e-5


def test_predict_is_the_paper_policy_on_a_zero_delay_lossy_bus():
    w = ramp_wrenches()
    keep = np.random.default_rng(5).random(200) >= 0.5
    lossy = copies(MessagePolicy("predict", rate_clip=math.inf), 0, w, 230, keep)
    paper = copies(MessagePolicy("paper"), 0, w, 230, keep)
    np.testing.assert_allclose(lossy, paper, rtol=1e-12, atol=1e-15)


def test_ramp_matrix_and_clipped_rate_match_their_sums():
    """H₁(n) against the explicit sum Σ (E + dt A*)^{n−i} (i dt) dt B*; the rate is the slope
    over the window, clipped per component to c |w| / age."""
    A, B = _model()
    late = LateMessages(MessagePolicy("predict", rate_window=0.004, rate_clip=0.5), A, B)
    Phi = np.eye(3) + DT * A
    expect = sum(np.linalg.matrix_power(Phi, 9 - i) @ (i * DT * DT * B) for i in range(1, 10))
    np.testing.assert_allclose(late.ramp(9, DT), expect, rtol=1e-12)
    ws = [np.array([1.0, 0.0, 0.1]) * k for k in (1.0, 1.2, 1.4, 1.6)]
    for k, w in enumerate(ws):  # published at steps 0..3, received 25 steps later
        late.split([(k * DT, w, "j")], (k + 25) * DT, DT)
    # window 4 ms: messages of steps 1..3 kept, slope (ws[3] - ws[1]) / (2 dt)
    raw = (ws[3] - ws[1]) / (2 * DT)
    age = 0.06
    lim = 0.5 * np.abs(ws[3]) / age
    np.testing.assert_allclose(late.rate("j", age), np.clip(raw, -lim, lim), rtol=1e-12)
    assert late.rate("j", age)[0] < raw[0]  # the clip binds on x
    t = 3 * DT + age
    n = int(round(age / DT))
    want = late.held(n, DT) @ ws[3] + late.ramp(n, DT) @ np.clip(raw, -lim, lim)
    np.testing.assert_allclose(late.prediction(t - 0.0, DT), want, rtol=1e-12)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("rate_window", 0.0),
        ("rate_window", math.inf),
        ("rate_window", math.nan),
        ("rate_clip", -1.0),
        ("rate_clip", math.nan),
        ("rate_clip", True),
    ],
)
def test_predict_parameters_are_checked(key, value):
    with pytest.raises(InvalidInputError, match=f"message_{key}"):
        MessagePolicy("predict", **{key: value})


def _with_controller(extra):
    from pathlib import Path

    import tomllib

    import da3c_opt

    path = Path(da3c_opt.__file__).parent / "scenarios" / "e2.toml"
    data = tomllib.loads(path.read_text())
    data["controller"].update(extra)
    return data


@pytest.mark.parametrize(
    ("key", "value"),
    [("message_rate_window", 0.0), ("message_rate_window", math.inf), ("message_rate_clip", -2.0)],
)
def test_scenario_keys_of_predict_are_checked(key, value):
    from da3c_opt.team.scenario import scenario_from_dict

    with pytest.raises(ScenarioError, match=f"controller.{key}") as info:
        scenario_from_dict(_with_controller({"exchange": "predict", key: value}), source="t")
    assert str(info.value).count("\n") == 0


def test_predict_runs_on_the_python_engine_with_a_reason():
    from da3c_opt.team.generated import applicable
    from da3c_opt.team.loop import simulate
    from da3c_opt.team.scenario import BusSpec, load_scenario, scenario_from_dict

    sc = load_scenario("e2")
    ctrl = dataclasses.replace(sc.controller, exchange="predict", message_rate_window=0.004)
    sc = dataclasses.replace(sc, controller=ctrl, duration=0.02)
    bus = BusSpec(delay=0.004)
    why = applicable(sc, bus=bus)
    assert why is not None and "predict" in why
    run = simulate(sc, "v", bus=bus, engine="auto")
    assert run.engine == "python" and "predict" in (run.engine_reason or "")
    good = scenario_from_dict(_with_controller({"message_rate_clip": float("inf")}), source="t")
    assert good.controller.message_rate_clip == math.inf
