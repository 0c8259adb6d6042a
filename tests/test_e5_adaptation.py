"""E5's adaptation law (``E5Config.adaptation``): validated where it enters, passed to every
robot's controller, and the compiled controllers (``engine="generated"``) equal the validated
path with a law other than the paper's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.control.adaptation import AdaptationLaw, GainBounds  # noqa: E402
from da3c_opt.errors import Da3cError  # noqa: E402
from da3c_opt.experiments.e5 import E5Config, run_e5  # noqa: E402
from da3c_opt.experiments.e5_config import config_from_dict  # noqa: E402

#: every part of a law at once: projection (a K_x box the paper's law leaves within 1 s),
#: a leak that always acts (σ and the e-modification) and the normalisation
LAW = AdaptationLaw(
    name="robust",
    sigma=0.1,
    nu=100.0,
    kappa=1.0,
    bounds=GainBounds(K_x=0.3),
    leak_window=None,
)


def test_unknown_law_is_named():
    for bad in ("bogus", 3, None):
        with pytest.raises(Da3cError, match="adaptation") as exc:
            E5Config(adaptation=bad)
        assert repr(bad) in str(exc.value)
    with pytest.raises(Da3cError, match="bogus"):
        config_from_dict({"controller": {"adaptation": "bogus"}})


def test_law_reaches_every_controller():
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld

    cfg = E5Config(duration=0.1, adaptation="e_mod")
    assert cfg.adaptation == AdaptationLaw.named("e_mod")
    assert config_from_dict({"controller": {"adaptation": "e_mod"}}).adaptation == cfg.adaptation
    assert E5Config().adaptation == AdaptationLaw.named("paper")
    with PyBulletWorld(cfg.world) as world:
        for s in cfg.robots:
            m = RobotStack(s, cfg, world, None, len(cfg.robots))
            assert m.ctl.config.adaptation == cfg.adaptation


def test_compiled_controllers_follow_the_law():
    """1 s of E5 with :data:`LAW`: the generated controllers' logs within 1e-9 of the
    validated path, and the law changes the run (the paper's law differs by > 1e-4 N)."""
    cfg = replace(E5Config(duration=1.0), capability_every=4, adaptation=LAW)
    gen = run_e5(cfg, engine="generated")
    ref = run_e5(cfg, validated=True)
    paper = run_e5(replace(cfg, adaptation="paper"), engine="generated")
    assert list(gen.notes) == list(ref.notes) == []
    gap = 0.0
    for a, b, c in zip(gen.robots, ref.robots, paper.robots, strict=True):
        for key in ("F_nominal", "F_desired", "F_measured", "deficiency", "xdot_ref"):
            x, y = getattr(a, key), getattr(b, key)
            assert np.all(np.isfinite(x)), key
            assert np.allclose(x, y, rtol=1e-9, atol=1e-9), (key, float(np.abs(x - y).max()))
        gap = max(gap, float(np.abs(a.F_nominal - c.F_nominal).max()))
    assert np.allclose(gen.velocity, ref.velocity, rtol=1e-9, atol=1e-9)
    assert gen.messages == ref.messages
    assert gap > 1e-4, gap


def test_projection_survives_command_lag_where_the_paper_law_fails():
    """The lag harness (every command 4 slots late, the paper's γ_x = 6000), 4.5 s: the
    paper's law fails (robot A's gains diverge at 3.78 s, |K_x| beyond 70 N·s/m); with the
    projection the run ends, its gains within the box (K_x on it) and its logs finite."""
    from da3c_opt.runtime.lag_e5 import simulate

    paper = simulate(4, 4.5, mode="none")
    assert paper["failed_at"] is not None and 3.0 < paper["failed_at"] < 4.5
    box = GainBounds()
    proj = simulate(4, 4.5, mode="none", adaptation="projection")
    assert proj["failed_at"] is None, proj["error"]
    for key, peak in proj["max_gains"].items():
        assert peak <= getattr(box, key) + 1e-12, (key, peak)
    assert paper["max_gains"]["K_x"] > 2.0 * box.K_x  # the paper's gains leave the box
    assert proj["max_gains"]["K_x"] > 0.99 * box.K_x  # and the projection holds them on it
    for log in proj["logs"].values():
        assert all(np.all(np.isfinite(v)) for v in log.values())
    assert np.all(np.isfinite(proj["mean_abs_deviation"]))
