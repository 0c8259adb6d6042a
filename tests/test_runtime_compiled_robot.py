"""The robot nodes' compiled controller step (da3c_opt.runtime.compiled_robot) against the Python
step: whole teams of nodes on a local hub, stepped in turn, give the same plant logs to 1e-9
with either engine (E2 with the paper's and the robust law, E3's arms), the divergence guard
trips at the same step, a rejoining robot is re-initialised the same way; what it does not
cover runs the Python step and says why."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from da3c_opt.errors import DivergenceError, InvalidInputError
from da3c_opt.runtime import codec
from da3c_opt.runtime.node import Endpoint
from da3c_opt.runtime.roles import ControllerRole, PlantRole
from da3c_opt.runtime.transport import LocalHub, LocalTransport
from da3c_opt.team.scenario import load_scenario

LOGS = ("pose", "xdot", "F_nominal", "F_bar", "F_applied", "deficiency", "xdot_ref", "F_max")


def _with_law(sc, **controller):
    """``sc`` with controller settings replaced (e.g. the adaptation law)."""
    return replace(sc, controller=replace(sc.controller, **controller))


def _team(sc, T: float, engine: str, rejoin_at: int | None = None):
    """The plant and every robot node of ``sc`` on one local hub, stepped in turn for T s (no
    clocks). With ``rejoin_at``, robot B's node is replaced at that step by a rejoining one
    (re-initialised). Returns the plant's logs and the robot roles."""
    hub = LocalHub()
    plant = PlantRole(sc, T)
    ep_p = Endpoint(LocalTransport(hub), sc.name, "plant", codec.PLANT_ID)
    ep_p.listen("*", "force")
    ep_p.listen("*", "deficiency")

    def node(j: int, rejoin: bool = False):
        role = ControllerRole(sc, T, j, rejoin=rejoin, engine=engine)
        ep = Endpoint(LocalTransport(hub), sc.name, sc.team.names[j], j)
        ep.listen("plant", "state")
        ep.listen("*", "deficiency")
        return role, ep

    robots = [node(j) for j in range(sc.n_robots)]
    for k in range(plant.setup.N):
        if k == rejoin_at:
            robots[1] = node(1, rejoin=True)
        ep_p.inbox.poll()
        plant.step(ep_p, k)
        for role, ep in robots:
            ep.inbox.poll()
            assert role.step(ep, k), role.events
    return plant, [r for r, _ in robots]


def _assert_same_logs(a, b, atol: float = 1e-9) -> None:
    for f in LOGS:
        np.testing.assert_allclose(getattr(a.logs, f), getattr(b.logs, f), rtol=0, atol=atol)
    np.testing.assert_array_equal(a.logs.sent, b.logs.sent)
    np.testing.assert_array_equal(a.logs.active, b.logs.active)


@pytest.mark.parametrize(
    "scenario, law",
    [("e2", None), ("e2", "robust"), ("e3", None)],
    ids=["e2-paper-law", "e2-robust", "e3-arms"],
)
def test_compiled_nodes_run_the_team_of_the_python_nodes(scenario, law):
    """1.5 s of the team: saturation and deficiency messages of every age the hub gives (the
    robots before a sender hear it in the next step: age dt, which opens the robust law's leak
    window), E3's limits changing at every step with the arms."""
    sc = load_scenario(scenario)
    if law is not None:
        sc = _with_law(sc, adaptation=law)
    py, py_robots = _team(sc, 1.5, "python")
    fast, fast_robots = _team(sc, 1.5, "auto")
    assert {r.engine for r in py_robots} == {"python (asked)"}
    assert {r.engine for r in fast_robots} == {"compiled"}
    _assert_same_logs(py, fast)
    assert py.logs.sent.sum() > 100  # messages crossed the hub
    for p, f in zip(py_robots, fast_robots, strict=True):
        np.testing.assert_allclose(f.fast.K_f, p.ctrl.K_f, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.fast.theta[9:], p.ctrl.W_phi, rtol=0, atol=1e-9)
    if scenario == "e3":  # the arms' limits moved
        assert np.ptp(py.logs.F_max[:, 0, 0]) > 1e-3


def test_compiled_nodes_follow_the_scenario_events():
    """A force-limit scale on A at 0.3 s (its limits rewritten in the compiled step), a mass
    jump at 0.6 s, C switched off at 0.9 s: the same logs with either engine."""
    from da3c_opt.team.scenario import EventSpec

    events = (
        EventSpec(0.3, "force_scale", 0.5, "A"),
        EventSpec(0.6, "mass", 30.0),
        EventSpec(0.9, "robot_off", 0.0, "C"),
    )
    sc = replace(load_scenario("e2"), events=events)
    py, _ = _team(sc, 1.5, "python")
    fast, _ = _team(sc, 1.5, "auto")
    _assert_same_logs(py, fast)
    k = int(0.5 / sc.dt)
    np.testing.assert_allclose(fast.logs.F_max[k, 0], 0.5 * fast.logs.F_max[0, 0])
    assert not fast.logs.active[int(1.2 / sc.dt), 2]


def test_the_comparison_sees_received_terms_that_are_lost(monkeypatch):
    """The equality above is not by construction: a compiled step that drops the other
    robots' terms (the received sum entered as zero) gives other logs."""
    from da3c_opt.runtime.compiled_robot import CompiledRobot

    sc = load_scenario("e2")
    py, _ = _team(sc, 1.5, "python")
    step = CompiledRobot.step

    def deaf(self, k, xo, F_ref, F_max, received, age):
        return step(self, k, xo, F_ref, F_max, [0.0, 0.0, 0.0], age)

    monkeypatch.setattr(CompiledRobot, "step", deaf)
    fast, _ = _team(sc, 1.5, "auto")
    with pytest.raises(AssertionError):
        _assert_same_logs(py, fast)


def test_a_rejoining_robot_is_reinitialised_alike():
    """B's node replaced at 0.6 s by a rejoining one: initial gains, reference state = the
    measured velocity, in both engines."""
    sc = load_scenario("e2")
    py, _ = _team(sc, 1.2, "python", rejoin_at=300)
    fast, _ = _team(sc, 1.2, "auto", rejoin_at=300)
    _assert_same_logs(py, fast)
    # the rejoined reference starts at the measured velocity of its first step
    # (the plant logs at step k the robots' outputs of step k - 1)
    np.testing.assert_allclose(fast.logs.xdot_ref[301, 1], fast.logs.xdot[300], atol=1e-12)


def test_the_divergence_guard_trips_at_the_same_step():
    """Γ_x = 1e9: the gains blow up within 2 s; both engines raise the same DivergenceError at
    the same step (the node then records a fault)."""
    sc = _with_law(load_scenario("e2"), gamma_x=1e9)
    where = {}
    for engine in ("python", "auto"):
        hub = LocalHub()
        role = ControllerRole(sc, 2.0, 0, engine=engine)
        ep = Endpoint(LocalTransport(hub), sc.name, "A", 0)
        plant = Endpoint(LocalTransport(hub), sc.name, "plant", codec.PLANT_ID)
        ep.listen("plant", "state")
        with pytest.raises(DivergenceError) as exc:
            for k in range(role.setup.N):
                t = k * sc.dt
                xo = [0.3 * np.sin(3.0 * t), -0.2 * np.cos(2.0 * t), 0.05 * np.sin(t)]
                plant.send("state", [t, 0.0, 0.0, 0.0, *xo])
                ep.inbox.poll()
                role._step(ep, k)
        where[engine] = (k, str(exc.value))
    assert where["python"] == where["auto"]
    assert where["auto"][0] > 0


def test_what_the_compiled_step_does_not_cover_runs_the_python_step():
    from da3c_opt.runtime.compiled_robot import reason

    sc = load_scenario("e2")
    role = ControllerRole(sc, 0.1, 0)
    assert role.engine == "compiled" and reason(role.ctrl, "polytope") == "polytope saturation"
    other = ControllerRole(_with_law(sc, exchange="discard"), 0.1, 0)
    assert other.engine == "python (the 'discard' message exchange)" and other.fast is None
    with pytest.raises(InvalidInputError, match="engine"):
        ControllerRole(sc, 0.1, 0, engine="fast")


def test_team_spec_refuses_an_unknown_engine():
    from da3c_opt.runtime.supervisor import TeamSpec, check_spec

    with pytest.raises(InvalidInputError, match="--engine"):
        check_spec(TeamSpec("e2", 1.0, engine="numba"), ("A", "B", "C"))
