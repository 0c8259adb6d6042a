"""E2 (paper Sec. V-A-2): ability-aware vs ability-agnostic, on a 20 s horizon.

Full 60 s run numbers are in docs/experiments.md.
"""

from __future__ import annotations

import pytest

from da3c_opt.experiments.e2 import run_e2, summarise

DUR = 20.0  # [s] covers one and a half periods of sin(0.4 t) and saturation on both axes


@pytest.fixture(scope="module")
def summary():
    return summarise(run_e2("e2", duration=DUR))


def test_aware_tracks_modified_reference(summary) -> None:
    err = summary["aware"]["mean_abs_error"]
    assert len(err) == 2
    assert max(err) <= 0.02  # paper: 0.009 / 0.013 m/s


def test_agnostic_deviates_more_on_the_same_metric(summary) -> None:
    """Deviation from the desired trajectory for both (measured at 20 s: aware / agnostic
    0.66, 0.71; at Γ = 1 the two are equal, docs/evaluation.md)."""
    aware = summary["aware"]["mean_abs_deviation"]
    agnostic = summary["agnostic"]["mean_abs_deviation"]
    assert all(a <= 0.85 * g for a, g in zip(aware, agnostic, strict=True))


def test_messages_and_reference_modification(summary) -> None:
    assert summary["aware"]["messages"] > 0  # the 1 N robots saturate: DA3C talks
    assert summary["agnostic"]["messages"] == 0
    # the modified reference really departs from the desired one (4 N asked of 3 N)
    assert min(summary["aware"]["mean_abs_deviation"]) > 3 * max(summary["aware"]["mean_abs_error"])
