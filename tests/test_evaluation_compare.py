"""The evaluation table (aware / agnostic / oracle, same metrics) and the presets."""

from __future__ import annotations

import dataclasses

import pytest

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.compare import evaluate
from da3c_opt.evaluation.presets import apply_preset, preset_table, preset_value, scale_gains
from da3c_opt.team.scenario import load_scenario


def test_presets_paper_and_tuned() -> None:
    for name in ("e2", "e3", "e4"):
        sc = load_scenario(name)
        tuned = apply_preset(sc, "tuned")
        # "tuned" is what the scenario files hold, with the robust adaptation law
        assert sc.controller.adaptation == "paper"
        assert tuned.controller == dataclasses.replace(sc.controller, adaptation="robust")
        assert tuned.object == sc.object
        paper = apply_preset(sc, "paper")
        c = paper.controller
        assert (c.gamma_x, c.gamma_r, c.gamma_phi, c.gamma_f) == (1.0, 1.0, 1.0, 1.0)
        assert c.adaptation == "paper"
        assert paper.object.params.mu_l == pytest.approx(0.2)  # read literally
        assert paper.team == sc.team and paper.reference == sc.reference
        assert preset_value(sc, "paper", "evaluation.path_feedback") == 0.0
        assert all(e.source in ("paper", "ours") for e in preset_table(sc, "paper").values())
    with pytest.raises(InvalidInputError, match="preset"):
        apply_preset(load_scenario("e2"), "fast")
    with pytest.raises(InvalidInputError, match="scale"):
        scale_gains(load_scenario("e2"), 0.0)


def test_e2_table_same_metrics_and_oracle_bound() -> None:
    sc = dataclasses.replace(load_scenario("e2"), duration=3.0)
    out = evaluate(sc, "tuned", engine="python")
    ctrl = out["controllers"]
    assert set(ctrl) == {"aware", "agnostic", "oracle"}
    keys = set(ctrl["oracle"]) - {"solver"}
    for c in ("aware", "agnostic"):
        assert keys <= set(ctrl[c])
        for k in ("mean_abs", "rms"):
            # the invariant: nobody beats the oracle on its own metric (solver tolerance aside)
            assert all(r >= 1.0 - 1e-6 for r in ctrl[c]["optimality_ratio"][k])
    assert ctrl["oracle"]["solver"]["status"] == ["optimal", "optimal"]
    assert ctrl["oracle"]["messages"] == 0
    # the aware controller talks on the bus when it saturates; the baseline never does
    assert ctrl["aware"]["messages"] > 0 and ctrl["agnostic"]["messages"] == 0
    assert out["preset"] == "tuned" and out["scenario"] == "e2"


def test_e4_phases_have_windowed_oracles() -> None:
    sc = load_scenario("e4")
    ev = tuple(dataclasses.replace(e, t=e.t / 10) for e in sc.events)  # 3, 5, 7 s
    sc = dataclasses.replace(sc, events=ev, duration=9.0)
    windows = [(0.0, 3.0), (3.0, 5.0), (5.0, 7.0), (7.0, 9.0)]
    out = evaluate(sc, "tuned", windows=windows, engine="python")["controllers"]
    assert len(out["aware"]["phases"]) == 4 and len(out["oracle"]["phases"]) == 4
    for c in ("aware", "agnostic"):
        for ph in out[c]["phases"]:
            # no ratio where the oracle tracks exactly (limits not binding: the first phase)
            assert all(r is None or r >= 1.0 - 1e-6 for r in ph["optimality_ratio"]["mean_abs"])
        assert out[c]["phases"][0]["optimality_ratio"]["mean_abs"] == [None, None]
    assert all(o["solver"]["free_start"] for o in out["oracle"]["phases"])


@pytest.mark.parametrize(
    ("entry", "field"),
    [
        (
            '[presets.paper.controller]\ngamma_q = { value = 1.0, source = "ours", why = "x" }',
            "presets.paper.controller.gamma_q",
        ),
        (
            '[presets.paper.controller]\ngamma_x = { value = 1.0, source = "mine", why = "x" }',
            "presets.paper.controller.gamma_x.source",
        ),
        (
            '[presets.paper.controller]\ngamma_x = { value = -1.0, source = "ours", why = "x" }',
            "presets.paper.controller.gamma_x.value",
        ),
        (
            '[presets.paper.object]\nfriction_model = { value = "dry", source = "ours", why = "" }',
            "presets.paper.object.friction_model.value",
        ),
        (
            '[presets.paper.controller]\ngamma_x = { value = 1.0, source = "ours" }',
            "presets.paper.controller.gamma_x.why",
        ),
        (
            '[presets.fast.controller]\ngamma_x = { value = 1.0, source = "ours", why = "x" }',
            "presets.fast",
        ),
    ],
)
def test_preset_tables_are_validated_where_they_are_read(tmp_path, entry, field) -> None:
    from da3c_opt.errors import ScenarioError
    from da3c_opt.team.scenario import builtin_scenario_text

    text = builtin_scenario_text("e2").split("\n# Presets of")[0] + "\n" + entry + "\n"
    p = tmp_path / "e2.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    assert exc.value.argument == field


def test_a_file_without_presets_says_so(tmp_path) -> None:
    from da3c_opt.team.scenario import builtin_scenario_text

    p = tmp_path / "mine.toml"
    p.write_text(builtin_scenario_text("e2").split("\n# Presets of")[0] + "\n")
    sc = load_scenario(p)
    assert sc.presets == {}
    with pytest.raises(InvalidInputError, match=r"presets\.paper"):
        apply_preset(sc, "paper")


def test_e3_sweep_target_oracle_bounds_both_variants() -> None:
    import math

    import da3c_opt.evaluation.sweep_target  # noqa: F401  (registers the targets)
    from da3c_opt.sweep.targets import get_target

    t = get_target("eval_e3")
    assert set(t.defaults) == set(t.parameters)
    out = {}
    for opt in ("with", "without"):
        cfg = dict(t.defaults, duration=0.2, optimise=opt)
        out[opt] = t.run(cfg, 1)
        assert set(out[opt]) == set(t.metrics)
        assert all(math.isfinite(v) for v in out[opt].values())
        for a in ("x", "y"):  # the oracle is a lower bound on the aware run's limits
            assert out[opt][f"dev_oracle_{a}"] <= out[opt][f"dev_aware_{a}"] + 1e-9
    # the optimisation changes the arms' postures, hence the limits and the tracking
    assert out["with"]["dev_aware_y"] != out["without"]["dev_aware_y"]


def test_preset_path_feedback_reaches_the_cli_unless_overridden() -> None:
    import argparse

    from da3c_opt.cli.experiment_io import path_feedback_gain, team_inputs

    def ns(name: str, preset: str | None, kp: float | None) -> argparse.Namespace:
        return argparse.Namespace(scenario=name, preset=preset, path_feedback=kp, duration=1.0)

    e3 = load_scenario("e3")
    assert path_feedback_gain(ns("e3", "tuned", None), e3) == 0.5  # the file's tuned preset
    assert path_feedback_gain(ns("e3", "paper", None), e3) == 0.0
    assert path_feedback_gain(ns("e3", "tuned", 0.0), e3) == 0.0  # the option wins
    assert path_feedback_gain(ns("e3", None, None), e3) == 0.0  # no preset: off
    _, _, kw = team_inputs(ns("e3", "tuned", None), "e3")
    assert [h.gain for h in kw["hooks"]] == [0.5]
    _, _, kw = team_inputs(ns("e2", "tuned", None), "e2")
    assert "hooks" not in kw


def test_sweep_target_path_feedback_reaches_both_controllers(monkeypatch) -> None:
    import da3c_opt.evaluation.sweep_target  # noqa: F401  (registers the targets)
    from da3c_opt.evaluation.path_feedback import PathFeedback
    from da3c_opt.sweep.targets import get_target
    from da3c_opt.team import loop

    seen = []
    real = loop.simulate

    def spy(sc, variant, **kw):
        seen.append((variant, [(type(h), h.gain) for h in kw.get("hooks", ())]))
        return real(sc, variant, **kw)

    monkeypatch.setattr(loop, "simulate", spy)
    t = get_target("eval_e2")
    cfg = dict(t.defaults, duration=0.2, path_feedback=0.5, engine="python")
    t.run(cfg, 1)
    assert seen == [(c, [(PathFeedback, 0.5)]) for c in ("aware", "agnostic")]
    seen.clear()
    t.run(dict(cfg, path_feedback=0.0), 1)
    assert seen == [("aware", []), ("agnostic", [])]


def test_sweep_target_names_the_controller_that_diverged(monkeypatch) -> None:
    import da3c_opt.evaluation.sweep_target  # noqa: F401
    from da3c_opt.errors import DivergenceError
    from da3c_opt.sweep.targets import get_target
    from da3c_opt.team import loop

    def diverging(sc, variant, **kw):
        if variant == "agnostic":
            raise DivergenceError("A", "nominal force", 1.5, "beyond 1000 x F_max")
        return real(sc, variant, **kw)

    real = loop.simulate
    monkeypatch.setattr(loop, "simulate", diverging)
    t = get_target("eval_e2")
    with pytest.raises(DivergenceError) as exc:
        t.run(dict(t.defaults, duration=0.2, engine="python"), 1)
    assert exc.value.robot == "agnostic" and exc.value.t == 1.5
    assert str(exc.value).startswith("agnostic: ") and "A: nominal force" in str(exc.value)
