"""Faults survived on the E3 arm team, short horizons: every fault stays
bounded and within the force and torque limits, and each fault really acts on the run."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.reliability import (
    FAULTS,
    check_safety,
    fault_case,
    fault_spec,
    run_faults,
    simulate_perturbed,
)

T_FAULT = 1.0  # [s]
DURATION = 2.5  # [s] (at 1.0 / 2.5 s the physical faults raise the error 4-6x, the test asks 1.5x)
TOL = 1e-9


@pytest.fixture(scope="module")
def box_results():  # type: ignore[no-untyped-def]
    """Every fault at the full horizon, on the generated engine where it gives the same run
    (``engine="auto"``: the event faults); that it equals the team loop's fault table is
    checked by ``test_event_faults_on_the_generated_engine_equal_the_loop``."""
    return {r.name: r for r in run_faults(t_fault=T_FAULT, duration=DURATION, engine="auto")}


@pytest.mark.parametrize("name", list(FAULTS))
def test_fault_bounded_and_within_limits(box_results, name: str) -> None:  # type: ignore[no-untyped-def]
    r = box_results[name]
    assert r.bounded
    assert r.max_force_ratio <= 1 + TOL
    assert 0 < r.max_torque_ratio <= 1 + TOL
    for v in (r.error_before, r.error_after, r.error_late, r.peak_error, r.deviation_after):
        assert np.isfinite(v) and v >= 0
    # bounded means small here: the team's error stays below the circle's speed (0.052 m/s)
    assert r.error_after < 0.05


def test_physical_faults_raise_the_error(box_results) -> None:  # type: ignore[no-untyped-def]
    """Shutdown, mass and friction jumps disturb the loop (the error after exceeds the
    fault-free run's over the same window), so the faults are not no-ops."""
    none = box_results["none"].error_after
    for name in ("robot_off", "mass_jump", "friction_drop", "friction_rise"):
        assert box_results[name].error_after > 1.5 * none, name


@functools.cache
def _run(  # type: ignore[no-untyped-def]
    name: str, saturation: str = "box", t_fault: float = T_FAULT, duration: float = DURATION
):
    """One fault run on the E3 arms (the Python loop: arms and hooks), computed once per module."""
    spec = fault_spec(name, t_fault)
    return simulate_perturbed(
        fault_case("e3", spec, saturation), spec.perturbation, duration=duration, engine="python"
    )


def test_robot_off_applies_nothing_and_others_take_over() -> None:
    pr = _run("robot_off", "polytope")
    run = pr.run
    after = run.t >= T_FAULT
    assert not run.active[after, 2].any() and run.active[~after, 2].all()
    assert np.all(run.F_applied[after, 2] == 0.0)
    rms_before = np.sqrt((run.F_applied[~after, :2] ** 2).sum(axis=2).mean())
    rms_after = np.sqrt((run.F_applied[after, :2] ** 2).sum(axis=2).mean())
    assert rms_after > rms_before  # A and B push harder once C is off
    assert check_safety(pr).ok


def test_capability_drop_scales_the_limit() -> None:
    pr = _run("capability_drop", duration=T_FAULT + 0.3)
    run = pr.run
    after = run.t >= T_FAULT
    k = int(np.argmax(after))
    # the limit of B right after the drop is a third of its capability (within the motion's
    # change over one step)
    np.testing.assert_allclose(run.F_max[k, 1], run.F_max[k - 1, 1] / 3, rtol=2e-2)
    assert np.all(np.abs(run.F_applied[after, 1]) <= run.F_max[after, 1] * (1 + TOL))
    assert check_safety(pr).ok


def test_grasp_offset_changes_the_controller_only() -> None:
    spec = fault_spec("grasp_offset", T_FAULT)
    ge = spec.perturbation.grasp_error
    assert ge is not None and np.linalg.norm(ge[1]) == pytest.approx(0.02)
    assert np.all(ge[[0, 2]] == 0)
    pr = _run("grasp_offset", duration=0.6)  # the error is there from t = 0
    ref = _run("none", duration=0.6)
    assert not np.array_equal(pr.run.F_applied, ref.run.F_applied)
    assert check_safety(pr).ok


def test_bus_faults_act_after_the_fault_time() -> None:
    """At 0.5 s the arms still saturate (start-up), so the bus faults have messages to act on."""
    t_f = 0.5
    none = _run("none", t_fault=t_f, duration=1.0)
    drop = _run("messages_dropped", t_fault=t_f, duration=1.0)
    delay = _run("messages_delayed", t_fault=t_f, duration=1.0)
    before = none.run.t < t_f
    assert none.run.sent[~before].sum() > 100
    for pr in (drop, delay):
        np.testing.assert_array_equal(pr.run.F_applied[before], none.run.F_applied[before])
        assert not np.array_equal(pr.run.F_applied, none.run.F_applied)
        assert check_safety(pr).ok


def test_unknown_fault_and_bad_times() -> None:
    with pytest.raises(UnknownNameError):
        fault_spec("meteor", 1.0)
    with pytest.raises(InvalidInputError, match="t_fault"):
        fault_spec("mass_jump", -1.0)
    with pytest.raises(InvalidInputError, match="duration"):
        run_faults(["none"], t_fault=2.0, duration=1.0, engine="python")


#: the faults that are scenario events: on the generated engine with the box saturation
EVENT_FAULTS = ("none", "robot_off", "capability_drop", "mass_jump", "friction_drop")


def test_event_faults_on_the_generated_engine_equal_the_loop(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``engine="auto"``: the event faults run on the generated engine (counted), a bus fault
    and the polytope saturation on the loop; every number of the fault table equals the team
    loop's (``engine="python"``) to 1e-9, on a fault at 0.4 s in 0.8 s runs (the comparison
    needs steps before and after the fault, not the full horizon of ``box_results``)."""
    import dataclasses

    import da3c_opt.reliability.perturbed as perturbed

    calls: list[str] = []
    real = perturbed.run_generated_case

    def counting(case, setup, engine):  # type: ignore[no-untyped-def]
        calls.append(case.saturation)
        return real(case, setup, engine)

    monkeypatch.setattr(perturbed, "run_generated_case", counting)
    names = (*EVENT_FAULTS, "messages_dropped")
    loop = {r.name: r for r in run_faults(names, t_fault=0.4, duration=0.8, engine="python")}
    assert calls == []
    auto = run_faults(names, t_fault=0.4, duration=0.8, engine="auto")
    assert calls == ["box"] * len(EVENT_FAULTS)
    for r in auto:
        ref = loop[r.name]
        for f in dataclasses.fields(r):
            a, b = getattr(r, f.name), getattr(ref, f.name)
            if isinstance(a, float):
                assert a == pytest.approx(b, rel=1e-9, abs=1e-12), (r.name, f.name)
            else:
                assert a == b, (r.name, f.name)
    (poly,) = run_faults(["none"], 0.2, 0.4, saturations=("polytope",), engine="auto")
    assert calls == ["box"] * len(EVENT_FAULTS) and poly.bounded
