"""The generated-code team simulator (da3c_opt.team.generated) against the Python reference path.

Ground truth: the Python path of ``simulate`` (AdaptiveController + step_team + bus + plant),
run on the same scenario; the compiled and the interpreted CasADi chunk function must give the
same logs to 1e-9 relative, events included, and the invariants of the controller must hold.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings

import numpy as np
import pytest

from da3c_opt.errors import Da3cError, InvalidInputError
from da3c_opt.team import generated as fast_team
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import BusSpec, EventSpec, load_scenario

FIELDS = (
    "pose",
    "xdot",
    "xdot_des",
    "F_ref",
    "xdot_ref",
    "F_nominal",
    "F_bar",
    "F_applied",
    "deficiency",
    "F_max",
)


@pytest.fixture(scope="module")
def e2():
    return load_scenario("e2")


@pytest.fixture(scope="module")
def e4_short():
    """E4 with its events moved into a 2.5 s run, at times off the chunk grid (0.3013 s is
    not a multiple of dt: the event applies at the next step)."""
    sc = load_scenario("e4")
    events = (
        EventSpec(t=0.3013, kind="mass", value=30.0),
        EventSpec(t=0.9, kind="friction", value=0.1),
        EventSpec(t=1.5, kind="force_scale", value=1.0 / 3.0, robot="B"),
        EventSpec(t=1.5, kind="robot_off", robot="C"),
        EventSpec(t=2.0, kind="inertia", value=25.0),
    )
    return dataclasses.replace(sc, events=events, duration=2.5)


def assert_same_run(a, b, rtol=1e-9):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape, f
        scale = max(1.0, float(np.max(np.abs(y))))
        err = float(np.max(np.abs(x - y)))
        assert err <= rtol * scale, f"{f}: max |diff| {err:.3e} (scale {scale:.3g})"
    np.testing.assert_array_equal(a.active, b.active)
    np.testing.assert_array_equal(a.sent, b.sent)
    np.testing.assert_array_equal(a.t, b.t)
    assert a.messages == b.messages
    assert a.bytes == b.bytes
    assert a.events == b.events
    assert a.robots == b.robots


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e2_generated_interpreted_python_agree(e2, aware):
    py = simulate(e2, "v", aware=aware, duration=2.0, engine="python")
    gen = simulate(e2, "v", aware=aware, duration=2.0, engine="generated")
    cas = simulate(e2, "v", aware=aware, duration=2.0, engine="casadi")
    assert_same_run(gen, py)
    assert_same_run(cas, py)
    if aware:  # the run saturates, so the deficiency path and the bus are exercised
        assert py.messages > 100
        assert np.abs(py.deficiency).max() > 0.1


def test_e4_events_agree(e4_short):
    py = simulate(e4_short, "e4", engine="python")
    gen = simulate(e4_short, "e4", engine="generated")
    assert_same_run(gen, py)
    # the events did act: C off (no force, reference frozen), B's limit a third
    k = int(np.searchsorted(py.t, 1.5 - 1e-9))
    assert not gen.active[k:, 2].any() and gen.active[:k, 2].all()
    assert np.all(gen.F_applied[k:, 2] == 0.0)
    assert np.all(gen.xdot_ref[k:, 2] == gen.xdot_ref[k - 1, 2])
    np.testing.assert_allclose(gen.F_max[k:, 1], 1.0 / 3.0)
    # the mass event at 0.3013 s applies at the first step after it: the plant's response
    # to it is the same in both engines only if the step is the same (checked above)


def test_chunk_size_does_not_matter(e4_short):
    """Chunks of 7 steps (cut by the events at other places) give bit-identical logs."""
    a = fast_team.simulate_generated(
        e4_short, "e4", True, None, None, 2.5, engine="casadi", chunk=7
    )
    b = fast_team.simulate_generated(e4_short, "e4", True, None, None, 2.5, engine="casadi")
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(a.sent, b.sent)


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_invariants(e2, aware):
    r = simulate(e2, "v", aware=aware, duration=3.0, engine="generated")
    # applied forces within F_max (max_force_ratio <= 1), and F_applied = F_nominal + ΔF
    assert np.all(np.abs(r.F_applied) <= r.F_max)
    np.testing.assert_allclose(r.F_applied, r.F_nominal + r.deficiency, rtol=0, atol=1e-12)
    delta = e2.team.delta_fraction * np.asarray(e2.team.F_max)
    if aware:
        # zero deficiency (exactly) inside the δ-shrunk limits, published iff ΔF ≠ 0
        inside = np.all(np.abs(r.F_nominal) <= r.F_max - delta, axis=2)
        assert inside.any() and (~inside).any()
        assert np.all(r.deficiency[inside] == 0.0)
        np.testing.assert_array_equal(r.sent, np.any(r.deficiency != 0.0, axis=2))
        assert r.messages == int(r.sent.sum())
    else:
        assert r.messages == 0 and not r.sent.any()
        np.testing.assert_array_equal(r.F_bar, r.F_nominal)


def test_auto_and_applicability(e2, caplog):
    assert fast_team.applicable(e2) is None
    assert fast_team.applicable(e2, saturation="polytope") is None
    assert fast_team.applicable(e2, bus=BusSpec(drop=0.5, delay=0.05)) is None
    assert "bus delay" in fast_team.applicable(e2, bus=BusSpec(delay=0.01 + 1e-9))
    assert fast_team.applicable(load_scenario("e3"), saturation="polytope") is None
    # auto (the default) picks the Python path for a delay within rounding of a step: identical
    # to engine="python", and says why in one log record and in the result
    odd = BusSpec(delay=0.01 + 1e-9)
    why = fast_team.applicable(e2, bus=odd)
    with caplog.at_level(logging.INFO, logger="da3c_opt.team.loop"):
        a = simulate(e2, "v", bus=odd, duration=0.2)
    b = simulate(e2, "v", bus=odd, duration=0.2, engine="python")
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert (a.engine, a.engine_reason) == ("python", why)
    assert (b.engine, b.engine_reason) == ("python", None)
    lines = [r.getMessage() for r in caplog.records if r.name == "da3c_opt.team.loop"]
    assert lines == [f"e2 v: engine python ({why})"]
    # where it covers the run, auto is the generated engine: the same logs as engine="generated"
    c = simulate(e2, "v", duration=0.2)
    d = simulate(e2, "v", duration=0.2, engine="generated")
    assert (c.engine, c.engine_reason, d.engine) == ("generated", None, "generated")
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(c, f), getattr(d, f))
    assert_same_run(c, simulate(e2, "v", duration=0.2, engine="python"))


def test_auto_falls_back_on_a_controller_setting_the_generated_engine_lacks(e2, monkeypatch):
    """A setting only the built controllers show (``_config_reason``) makes auto run Python."""
    from da3c_opt.team import loop

    monkeypatch.setattr(loop, "_config_reason", lambda cfg: "frozen gains")
    r = simulate(e2, "v", duration=0.2)
    assert (r.engine, r.engine_reason) == ("python", "frozen gains")
    assert_same_run(r, simulate(e2, "v", duration=0.2, engine="python"))


@pytest.mark.parametrize(
    "kwargs, reason",
    [
        ({"bus": BusSpec(delay=0.01 + 1e-9)}, "bus delay"),
    ],
)
def test_generated_refuses_uncovered_runs(e2, kwargs, reason):
    with pytest.raises(InvalidInputError) as exc:
        simulate(e2, "v", duration=0.1, engine="generated", **kwargs)
    assert exc.value.argument == "engine" and reason in exc.value.expected


def test_bad_engine_and_chunk(e2):
    with pytest.raises(InvalidInputError) as exc:
        simulate(e2, "v", duration=0.1, engine="fortran")
    assert exc.value.argument == "engine"
    for chunk in (0, 2.5, True):
        with pytest.raises(InvalidInputError) as exc:
            fast_team.simulate_generated(e2, "v", True, None, None, 0.1, chunk=chunk)
        assert exc.value.argument == "chunk"


def test_delta_above_limit_after_event_raises_like_python(e2):
    sc = dataclasses.replace(
        e2, events=(EventSpec(t=0.05, kind="force_scale", value=0.05, robot="A"),)
    )
    for engine in ("python", "generated"):
        with pytest.raises(InvalidInputError) as exc:
            simulate(sc, "v", duration=0.1, engine=engine)
        assert exc.value.argument == "delta", engine


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_divergence_raises_like_python(e2):
    c = dataclasses.replace(e2.controller, gamma_x=1e13, gamma_r=1e10)
    sc = dataclasses.replace(e2, controller=c)
    msgs = []
    for engine in ("python", "generated"):
        with pytest.raises(Da3cError, match="diverged") as exc:
            simulate(sc, "v", duration=2.0, engine=engine)
        msgs.append(str(exc.value).split(":")[0])
    assert msgs[0] == msgs[1]  # the same robot is named


def test_no_compiler_falls_back_to_interpreted(e2, monkeypatch):
    from da3c_opt.symbolic import codegen

    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    monkeypatch.setattr(codegen, "_LOADED", {})
    monkeypatch.setattr(codegen, "_WARNED", set())
    monkeypatch.setattr(fast_team, "_CHUNKS", {})
    monkeypatch.setattr(fast_team, "DEFAULT_CHUNK", 100)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        # a chunk size no other test compiled, so compile_source is reached (no cache hit)
        r = fast_team.simulate_generated(e2, "v", True, None, None, 0.2, chunk=13)
    assert any("no C compiler" in str(w.message) for w in rec)
    assert_same_run(r, simulate(e2, "v", duration=0.2, engine="python"))


def test_cli_engine_flag_gives_the_same_summary(tmp_path):
    """``da3c sim e2 --engine generated --json`` prints the Python engine's numbers."""
    import argparse
    import contextlib
    import io
    import json

    from da3c_opt.cli import sim_e2 as e2_cmd

    out = {}
    for engine in ("python", "generated"):
        parser = argparse.ArgumentParser()
        e2_cmd.add_arguments(parser)
        parser.add_argument("--json", action="store_true")
        parser.add_argument("--out", default=None)
        args = parser.parse_args(
            ["--engine", engine, "--duration", "1", "--no-plot", "--json", "--out", str(tmp_path)]
        )
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert e2_cmd.run(args) == 0
        out[engine] = json.loads(buf.getvalue())
    a, b = out["generated"], out["python"]
    assert set(a) == set(b) >= {"aware", "agnostic", "controllers"}
    for v in ("aware", "agnostic"):
        np.testing.assert_allclose(
            a["controllers"][v]["deviation_from_desired"]["mean_abs"],
            b["controllers"][v]["deviation_from_desired"]["mean_abs"],
            rtol=1e-9,
        )
        assert a[v]["messages"] == b[v]["messages"]
        assert a[v]["max_force_ratio"] == pytest.approx(b[v]["max_force_ratio"], rel=1e-12)
        np.testing.assert_allclose(a[v]["mean_abs_error"], b[v]["mean_abs_error"], rtol=1e-9)
        assert a[v]["max_force_ratio"] <= 1.0
