"""What DA3C buys on E2, claimed on one metric for both sides, each claim shown to fail on a
sabotaged DA3C (adaptation off, limits ignored, modified reference off).

Margins come from the measured values (E2, tuned gains, 12 s, Python engine; the printed
numbers are in the comments): a claim holds with room for numerical noise, and the sabotaged
controller lands on the other side of it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from da3c_opt.control.adaptive import AdaptiveController
from da3c_opt.evaluation.compare import compare_runs
from da3c_opt.team import controllers as team_controllers
from da3c_opt.team.loop import simulate
from da3c_opt.team.scenario import load_scenario

DURATION = 12.0


def _aware_run(sc: Any, sabotage: str | None, monkeypatch: pytest.MonkeyPatch) -> Any:
    """DA3C on ``sc``, optionally sabotaged."""
    if sabotage == "adaptation_off":
        orig = team_controllers.adaptive_config
        monkeypatch.setattr(
            team_controllers,
            "adaptive_config",
            lambda *a, **k: dataclasses.replace(orig(*a, **k), adapt=False),
        )
    elif sabotage == "limits_ignored":
        # the controller believes it has 1000× its limits; the robots still clip to the true ones
        from da3c_opt.team.plant import PlanarObjectPlant

        Fm = np.asarray(sc.team.F_max, dtype=float)
        big = dataclasses.replace(sc, team=dataclasses.replace(sc.team, F_max=Fm * 1000.0))
        step = PlanarObjectPlant.step
        monkeypatch.setattr(
            PlanarObjectPlant, "step", lambda self, F, dt: step(self, np.clip(F, -Fm, Fm), dt)
        )
        run = simulate(big, "aware", aware=True, duration=DURATION, engine="python")
        monkeypatch.undo()
        F_max = np.broadcast_to(Fm, run.F_max.shape).copy()
        return dataclasses.replace(
            run, F_applied=np.clip(run.F_applied, -F_max, F_max), F_max=F_max
        )
    elif sabotage == "modified_reference_off":
        monkeypatch.setattr(
            AdaptiveController, "_K_f_rate", lambda self, dF, e: np.zeros_like(self._K_f)
        )
        orig_default = AdaptiveController.default_gains

        def no_kf(self: AdaptiveController) -> Any:
            g = orig_default(self)
            return dataclasses.replace(g, K_f=np.zeros_like(g.K_f))

        monkeypatch.setattr(AdaptiveController, "default_gains", no_kf)
    # unsabotaged: the generated-code engine (its logs equal the Python loop's to ~1e-14)
    engine = "auto" if sabotage is None else "python"
    run = simulate(sc, "aware", aware=True, duration=DURATION, engine=engine)
    monkeypatch.undo()
    return run


def measure(monkeypatch: pytest.MonkeyPatch, sabotage: str | None = None) -> dict[str, Any]:
    """The evaluation table of (possibly sabotaged) DA3C and the baseline on E2."""
    sc = load_scenario("e2")
    runs = {
        "aware": _aware_run(sc, sabotage, monkeypatch),
        "agnostic": simulate(sc, "agnostic", aware=False, duration=DURATION, engine="auto"),
    }
    return compare_runs(sc, runs)


@pytest.fixture(scope="module")
def table() -> dict[str, Any]:
    with pytest.MonkeyPatch.context() as mp:
        return measure(mp)


def _dev(t: dict[str, Any], c: str) -> np.ndarray:
    return np.asarray(t[c]["deviation_from_desired"]["mean_abs"])


def test_aware_deviates_less_than_agnostic(table: dict[str, Any]) -> None:
    """Deviation from the desired trajectory, both sides: measured aware/agnostic 0.66, 0.58;
    limits ignored 1.00, 1.00; modified reference off 1.00, 1.00 (adaptation off: 0.79, 0.70,
    caught by the next claim)."""
    assert np.all(_dev(table, "aware") <= 0.85 * _dev(table, "agnostic"))


def test_aware_within_ten_percent_of_the_oracle(table: dict[str, Any]) -> None:
    """Optimality ratio (deviation / oracle's): measured 1.05, 1.04; over the gain sweep 1.04
    (Γ = 1e3) to 1.19 (Γ = 1); adaptation off 1.26, limits ignored 1.59, 1.80, modified
    reference off 1.59, 1.81. The baseline: 1.59, 1.80."""
    assert np.all(np.asarray(table["aware"]["optimality_ratio"]["mean_abs"]) <= 1.10)
    assert np.all(np.asarray(table["agnostic"]["optimality_ratio"]["mean_abs"]) >= 1.0 - 1e-6)


def test_aware_winds_up_far_less(table: dict[str, Any]) -> None:
    """Wind-up (command beyond the limit, N s): measured aware 14.1, agnostic 1670 (0.8 %);
    limits ignored and modified reference off 1670–1677 (100 %)."""
    assert table["aware"]["windup"] <= 0.05 * table["agnostic"]["windup"]
    assert (
        table["aware"]["commanded_force_ratio_max"] < table["agnostic"]["commanded_force_ratio_max"]
    )
