"""Experiment E5 in PyBullet (short horizons): forces within limits, tracking of the modified
reference, finite logs, robot C switched off mid-run, bad input, the ``da3c demo`` command."""

from __future__ import annotations

import json
from dataclasses import fields, replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.errors import Da3cError, InvalidInputError, ScenarioError, UnknownNameError  # noqa: E402
from da3c_opt.experiments.e5 import (  # noqa: E402
    E5Config,
    RobotSpec,
    config_from_dict,
    default_robots,
    load_config,
    run_e5,
    run_with_outputs,
)

BASE_DURATION = 6.0  # [s]
SHUTDOWN_AT = 3.0  # [s]
SHUTDOWN_DURATION = 9.0  # [s]


@pytest.fixture(scope="module")
def base_run():
    return run_e5(E5Config(duration=BASE_DURATION))


@pytest.fixture(scope="module")
def shutdown_run():
    return run_e5(E5Config(duration=SHUTDOWN_DURATION, shutdown=("C", SHUTDOWN_AT)))


def test_forces_within_limits_after_3s(base_run):
    for rb in base_run.robots:
        assert base_run.max_force(rb.label, t_from=3.0) <= rb.f_max
        # the commanded force never leaves the box by construction
        assert np.all(np.abs(rb.F_desired) <= rb.F_kmax + 1e-12)
        # the force is measured at the coupling, not assumed: it differs from the command
        assert np.max(np.abs(rb.F_measured[:, :2] - rb.F_desired)) > 0.0


def test_object_tracks_the_modified_reference(base_run):
    err = base_run.mean_abs_error()
    assert err.shape == (2,)
    assert np.all(err <= 0.02)
    # and it really moves along the circle (not a trivial fixed point): speed ~ r ω
    speed = np.linalg.norm(base_run.velocity[base_run.t > 2.0, :2], axis=1)
    assert np.mean(speed) > 0.03


def test_logs_are_finite_and_torques_within_limits(base_run):
    assert base_run.finite()
    assert base_run.torque_violations == 0
    for rb in base_run.robots:
        assert np.max(rb.torque_ratio) <= 1.0
    s = base_run.summary()
    assert set(s) >= {"robots", "mean_abs_error", "real_time_factor", "messages"}
    assert s["real_time_factor"] > 0.0
    json.dumps(s)  # JSON-ready


def test_controllers_never_see_the_true_object(base_run):
    """The controllers are built from the nominal estimates only; they differ from the truth."""
    cfg = base_run.config
    assert cfg.nominal_mass != cfg.world.object_mass
    assert cfg.nominal_mu_l != cfg.world.viscous_linear


def test_robot_c_off_others_take_over_and_reference_is_modified(shutdown_run):
    r = shutdown_run
    before = (r.t > 1.0) & (r.t < SHUTDOWN_AT)
    after = r.t >= SHUTDOWN_AT + 3.5  # the adaptation needs ~3 s to take over
    C = r.robots[2]
    assert C.label == "C" and np.all(C.active[r.t >= SHUTDOWN_AT] == 0)
    assert np.all(C.F_measured[r.t >= SHUTDOWN_AT] == 0.0)  # it let go
    # the force needed on the circle has a constant magnitude (viscous friction at constant
    # speed), so compare the magnitude of A's and B's combined push before and after
    F_AB = r.robots[0].F_measured[:, :2] + r.robots[1].F_measured[:, :2]
    push_before = np.mean(np.linalg.norm(F_AB[before], axis=1))
    push_after = np.mean(np.linalg.norm(F_AB[after], axis=1))
    assert push_after > 1.2 * push_before
    dev = np.abs(r.xdot_ref - r.xdot_des)
    assert np.max(dev[after, :2]) > 5e-3  # the reference is modified ...
    assert np.max(dev[after, :2]) > 5 * np.max(dev[before, :2])  # ... by the deficiency
    assert r.messages > 0
    # decentralized, yet every robot integrates the same modified reference (lossless bus)
    A, B = r.robots[0], r.robots[1]
    assert np.max(np.abs(A.xdot_ref - B.xdot_ref)) < 1e-12
    assert np.all(r.mean_abs_error(SHUTDOWN_AT) <= 0.02)
    assert r.finite()
    # the saturated robots sit at their limit F_max (ΔF puts F̄ back in the box); measured force
    # within 2 % of it (coupling transients)
    for rb in r.robots[:2]:
        assert r.max_force(rb.label, t_from=3.0) <= 1.02 * rb.f_max


def test_vectorized_reference_inputs_equal_the_reference_model():
    from da3c_opt.control.object_model import ObjectParams
    from da3c_opt.control.reference import ReferenceModel
    from da3c_opt.experiments.e5 import desired_velocity, reference_inputs

    ref = ReferenceModel.from_params(ObjectParams(5.0, 0.15, 200.0, 4.0), planar=True)
    t = np.linspace(0.0, 13.0, 7)
    V, F = reference_inputs(ref, t, 0.1, 12.0)
    for i, ti in enumerate(t):
        v, a = desired_velocity(ti, 0.1, 12.0)
        np.testing.assert_allclose(V[i], v, atol=1e-15)
        np.testing.assert_allclose(F[i], ref.reference_input(v, a), rtol=1e-12, atol=1e-12)


def test_builtin_scenario_file_mirrors_the_defaults():
    from_file = load_config()
    defaults = E5Config()
    for f in fields(E5Config):
        a, b = getattr(from_file, f.name), getattr(defaults, f.name)
        if f.name == "robots":
            assert len(a) == len(b)
            for ra, rb in zip(a, b, strict=True):
                for g in fields(RobotSpec):
                    np.testing.assert_allclose(
                        getattr(ra, g.name), getattr(rb, g.name)
                    ) if not isinstance(getattr(ra, g.name), str) else None
                    if isinstance(getattr(ra, g.name), str):
                        assert getattr(ra, g.name) == getattr(rb, g.name)
        elif f.name in ("world", "adaptation"):
            assert a == b
        else:
            np.testing.assert_allclose(a, b) if a is not None else None


def test_bad_input_is_named(tmp_path):
    with pytest.raises(UnknownNameError, match="robot"):
        RobotSpec("X", "r2d2", "torque", (0, 0, 0), 0.0, (0, 0, 0), 1.0)
    with pytest.raises(UnknownNameError, match="control"):
        RobotSpec("X", "panda", "force", (0, 0, 0), 0.0, (0, 0, 0), 1.0)
    with pytest.raises(InvalidInputError, match="delta"):
        RobotSpec("X", "panda", "torque", (0, 0, 0), 0.0, (0, 0, 0), 10.0)
    with pytest.raises(InvalidInputError, match="duration"):
        E5Config(duration=0.0)
    with pytest.raises(InvalidInputError, match="duration"):
        E5Config(duration=-2.0)
    with pytest.raises(UnknownNameError, match="shutdown"):
        E5Config(shutdown=("Z", 1.0))
    for p in (1.0, -0.1, float("nan")):  # a loss probability in [0, 1), checked up front
        with pytest.raises(InvalidInputError, match="bus_drop"):
            E5Config(bus_drop=p)
    with pytest.raises(ScenarioError, match="nominal.weight"):
        config_from_dict({"nominal": {"weight": 3.0}})
    with pytest.raises(ScenarioError, match="robots"):
        config_from_dict({"robots": [{"label": "A", "robot": "panda"}]})
    bad = tmp_path / "bad.toml"
    bad.write_text("[simulation\nduration = 1")
    with pytest.raises(ScenarioError, match="scenario"):
        load_config(bad)
    # a grasp point outside the object is caught when the team is built
    robots = list(default_robots())
    robots[0] = replace(robots[0], grasp=(-0.5, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match="grasp"):
        run_e5(E5Config(duration=0.1, robots=tuple(robots)))
    # a grasp point out of a robot's reach too
    robots = list(default_robots())
    robots[1] = replace(robots[1], base_position=(3.0, 3.0, 0.0))
    with pytest.raises(InvalidInputError, match="grasp"):
        run_e5(E5Config(duration=0.1, robots=tuple(robots)))


def test_outputs_and_gif(tmp_path):
    res, paths = run_with_outputs(E5Config(duration=0.3), tmp_path, progress=False, gif=True)
    for kind in ("figure", "npz", "csv", "summary", "gif"):
        assert (tmp_path / paths[kind].split("/")[-1]).stat().st_size > 0
    data = np.load(paths["npz"])
    np.testing.assert_allclose(data["velocity"], res.velocity)
    assert np.all(np.isfinite(data["A_F_measured"]))
    csv = np.loadtxt(paths["csv"], delimiter=",", skiprows=1)
    assert csv.shape[0] == len(res.t)
    from PIL import Image

    with Image.open(paths["gif"]) as im:
        assert im.n_frames >= 3


def test_demo_command_prints_only_json(tmp_path, capfd):
    from da3c_opt.cli import main

    rc = main(["demo", "--duration", "0.2", "--json", "--out", str(tmp_path)])
    out, _err = capfd.readouterr()
    assert rc == 0
    data = json.loads(out)  # nothing but one JSON object on stdout
    assert set(data) >= {"robots", "mean_abs_error", "real_time_factor", "messages"}
    assert set(data["controllers"]) >= {"aware", "agnostic", "oracle"}
    assert set(data["robots"]) == {"A", "B", "C"}
    for v in data["robots"].values():
        assert set(v) == {"max_force", "force_limit"} and v["force_limit"] == 10.0
    assert (tmp_path / "e5.png").is_file()


def test_demo_command_rejects_non_positive_duration(tmp_path, capfd):
    from da3c_opt.cli import main

    assert main(["demo", "--duration", "-1", "--out", str(tmp_path)]) == 2
    _out, err = capfd.readouterr()
    assert "duration" in err and "Traceback" not in err
    assert issubclass(InvalidInputError, Da3cError)
