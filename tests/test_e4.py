"""E4 (paper Sec. V-B): on-the-fly adaptation, with the events moved to 12 / 24 / 36 s and a
48 s horizon (each region is one lap of the circle); the full 90 s run is in the docs."""

from __future__ import annotations

import dataclasses

import pytest

from da3c_opt.experiments.e4 import run_e4, summarise
from da3c_opt.team.scenario import load_scenario

SHIFT = {30.0: 12.0, 50.0: 24.0, 70.0: 36.0}


@pytest.fixture(scope="module")
def summary():
    sc = load_scenario("e4")
    events = tuple(dataclasses.replace(e, t=SHIFT[e.t]) for e in sc.events)
    return summarise(run_e4(dataclasses.replace(sc, events=events, duration=48.0)))


def test_four_phases(summary) -> None:
    ph = summary["phases"]
    assert [p["start"] for p in ph] == [0.0, 12.0, 24.0, 36.0]
    for p in ph:
        assert set(p["rms_input"]) == {"A", "B", "C"}
        assert len(p["mean_abs_error"]) == 2


def test_error_recovers_within_10_s(summary) -> None:
    assert len(summary["recovery_time"]) == 3
    for rt in summary["recovery_time"]:
        assert rt <= 10.0


def test_inputs_follow_the_events(summary) -> None:
    ph = summary["phases"]
    for name in ("A", "B", "C"):
        assert ph[1]["rms_input"][name] > ph[0]["rms_input"][name]  # heavier object
        assert ph[2]["rms_input"][name] < ph[1]["rms_input"][name]  # less friction
    assert ph[3]["rms_input"]["A"] > ph[2]["rms_input"]["A"]  # A takes over
