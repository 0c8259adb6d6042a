"""The arms of E3 with polytope saturation on the generated team engine against the Python engine.

Ground truth: the Python path of ``simulate`` (each arm's torque polytope of the step from
``force_sets.torque_force_set``, the controllers' ``_saturate`` with ``saturation._mu_polytope``
/ ``_clip_polytope``) on the same scenario: every log array, the arms' q and τ included, equal to
1e-9 (abs + rel), DA3C and the agnostic baseline, with and without the null-space optimisation;
the symbolic saturation of one arm against the controller's ``_saturate`` on polygons with a
zero row (a joint with Jᵀ = 0, which the controller drops) and without, to one rounding.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import casadi as ca
import numpy as np
import pytest
from test_generated_polytope import assert_same_run

from da3c_opt.control import Observation
from da3c_opt.control.saturation import _project_enum_set, _safe
from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.arm_polytope import arm_saturation
from da3c_opt.team.force_sets import torque_force_set
from da3c_opt.team.generated import applicable
from da3c_opt.team.loop import TeamHooks, run, simulate
from da3c_opt.team.scenario import EventSpec, load_scenario
from da3c_opt.team.setup import build_setup


@pytest.fixture(scope="module")
def e3():
    """E3 whose arms' force sets shrink (scale events on A, B, C) and whose object gets
    heavier within a 0.5 s run: the polytope saturation then projects onto the facets of both
    signs and onto vertices."""
    sc = load_scenario("e3")
    events = (
        EventSpec(t=0.02, kind="force_scale", value=0.3, robot="A"),
        EventSpec(t=0.05, kind="force_scale", value=0.15, robot="B"),
        EventSpec(t=0.1, kind="mass", value=40.0),
        EventSpec(t=0.2, kind="force_scale", value=0.1, robot="C"),
    )
    return dataclasses.replace(sc, events=events)


class ActiveFacets(TeamHooks):
    """The active facets of every applied force in its arm's polygon (A F <= b_safe)."""

    needs_force_sets = True

    def __init__(self):
        self.count = Counter()

    def after_robot(self, k, j, out, force_set):
        A, b = force_set
        b = _safe(b)
        act = np.abs(A @ out.F_applied - b) <= 1e-9 * (1.0 + np.abs(b))
        if act.any():
            self.count[tuple(int(i) for i in np.flatnonzero(act))] += 1


def test_e3_polytope_is_generated(e3):
    assert applicable(e3, saturation="polytope") is None
    assert applicable(e3, aware=False, saturation="polytope") is None


@pytest.mark.parametrize("optimise", [False, True], ids=["without", "with"])
@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e3_polytope_interpreted_equals_python(e3, aware, optimise):
    kw = {"aware": aware, "optimise": optimise, "saturation": "polytope", "duration": 0.5}
    facets = ActiveFacets()
    py = run(build_setup(e3, "v", **kw), [facets])
    cas = simulate(e3, "v", engine="casadi", **kw)
    assert_same_run(cas, py)
    # facets of both signs (+Jᵀ rows 0..3, −Jᵀ rows 4..7) and vertices (two facets) active
    n = py.q.shape[2]
    assert sum(c for act, c in facets.count.items() if len(act) == 2) > 50
    assert sum(c for act, c in facets.count.items() if act[0] < n) > 100
    assert sum(c for act, c in facets.count.items() if act[-1] >= n) > 100
    # the polytope saturation acted, beyond the box of the per-axis limits
    saturated = (py.deficiency != 0.0).any(axis=2)
    assert saturated.sum() > 200
    assert (np.abs(py.F_applied) > py.F_max * (1.0 + 1e-6)).any(axis=2).sum() > 200
    # the arms' torques stay within their limits (the events shrink the force sets about 0)
    assert (np.abs(py.tau) <= py.tau_max[None] * (1.0 + 1e-12)).all()
    assert (py.messages > 200) if aware else (py.messages == 0)


def test_e3_polytope_compiled_equals_python(e3):
    """The compiled chunks (DA3C) over 0.5 s: the generated C of the arms' polygons (without
    the optimisation, whose null-space refresh doubles the compile time and is compiled by
    test_generated_arms.py)."""
    kw = {"saturation": "polytope", "duration": 0.5}
    assert_same_run(simulate(e3, "v", engine="generated", **kw), simulate(e3, "v", **kw))


@pytest.fixture(scope="module")
def one_arm():
    """(controller, agnostic controller, arms, the symbolic saturation of one planar4 arm)."""
    sc = load_scenario("e3")
    setups = [build_setup(sc, "v", duration=0.01, aware=a, saturation="polytope") for a in (1, 0)]
    n = setups[0].arms.robots[0].n
    J, bias, tau = ca.SX.sym("J", 2, n), ca.SX.sym("b", n), ca.SX.sym("t", n)
    s, Fl, Fk = ca.SX.sym("s"), ca.SX.sym("Fl", 2), ca.SX.sym("F", 2)
    fns = []
    for frac in (sc.team.delta_fraction, None):
        arm = {"J": J, "bias": bias, "F_lim": [Fl[0], Fl[1]]}
        bar, app, ok = arm_saturation(arm, ca.vertsplit(tau), s, frac, 1.0, [Fk[0], Fk[1]])
        out = [ca.vertcat(*bar), ca.vertcat(*app), ok]
        fns.append(ca.Function("sat", [J, bias, tau, s, Fl, Fk], out))
    return setups[0].controllers[0], setups[1].controllers[0], setups[0].arms, fns


@pytest.mark.parametrize("zero_column", [False, True], ids=["full", "zero_row"])
def test_arm_saturation_equals_controller(one_arm, zero_column):
    """The symbolic saturation of an arm equals the controller's ``_saturate`` on the arm's
    torque polytope to one rounding (4e-16 relative: NumPy may fuse |A| δ), on random
    configurations and forces mostly outside it, projected onto facets and vertices; with a
    zero column of J (rows the controller drops, masked here)."""
    ctrl, agnostic, arms, (f_aware, f_agn) = one_arm
    robot = arms.robots[0]
    rng = np.random.default_rng(3)
    checked, active = 0, []
    for _ in range(60):
        J = robot.task_jacobian(rng.uniform(-2.0, 2.0, robot.n))
        if zero_column:
            J[:, rng.integers(robot.n)] = 0.0
        bias = rng.uniform(-0.3, 0.3, robot.n) * robot.tau_max
        s = float(rng.choice([1.0, 0.5]))
        F_lim = arms._capability(J, robot.tau_max, bias) * s
        F = rng.normal(0.0, 3.0, 2) * F_lim.max() * rng.uniform(0.2, 2.0)
        A, b = torque_force_set(J, robot.tau_max, bias, s)
        obs = Observation._trusted(
            t=0.0, xdot_o=np.zeros(3), F_ref=np.zeros(3), F_max=F_lim, polytope=(A, b)
        )
        for c, f in ((ctrl, f_aware), (agnostic, f_agn)):
            want = c._saturate(F, obs)
            bar, app, ok = (np.asarray(v).ravel() for v in f(J, bias, robot.tau_max, s, F_lim, F))
            np.testing.assert_allclose(bar, want.F_bar, rtol=4e-16, atol=4e-15)
            np.testing.assert_allclose(app, want.F_applied, rtol=4e-16, atol=4e-15)
            assert ok[0] == 1.0
            checked += bool(want.saturated)
            keep = np.abs(A).sum(axis=1) > 0.0
            if want.saturated and not np.allclose(want.F_bar, want.F_applied):
                active.append(len(_project_enum_set(A[keep], _safe(b[keep]), want.F_bar, 1e-9)[1]))
    assert checked > 60  # most forces were outside the polytope
    assert active.count(1) > 10 and active.count(2) > 10  # onto facets and onto vertices


def test_eroded_polygon_without_zero_force_raises_as_controller(one_arm):
    """A joint's bias at its limit (b_i = 0, F_kmax = 0): the symbolic erosion test fails and
    the engine's error (``ArmLogs.raise_error`` on the step's q and bias) is the controller's."""
    from da3c_opt.symbolic.arm_step import arm_out_slices
    from da3c_opt.symbolic.team_step import ROBOT_OUT
    from da3c_opt.team.generated import _layout
    from da3c_opt.team.generated_arms import ArmLogs

    ctrl, _, arms, (f_aware, _) = one_arm
    robot = arms.robots[0]
    q = arms.q[0]
    J = robot.task_jacobian(q)
    bias = np.zeros(robot.n)
    bias[1] = robot.tau_max[1]
    F_lim = arms._capability(J, robot.tau_max, bias)
    F = np.array([0.1, 0.0])
    assert float(f_aware(J, bias, robot.tau_max, 1.0, F_lim, F)[2]) == 0.0
    A, b = torque_force_set(J, robot.tau_max, bias)
    obs = Observation._trusted(
        t=0.0, xdot_o=np.zeros(3), F_ref=np.zeros(3), F_max=F_lim, polytope=(A, b)
    )
    with pytest.raises(InvalidInputError) as want:
        ctrl._saturate(F, obs)
    setup = build_setup(load_scenario("e3"), "v", duration=0.01, saturation="polytope")
    layout = _layout(setup)
    logs = ArmLogs(setup, layout)
    Yn = np.ones((1, layout.n_out))
    Yn[0, logs.ok[0]] = 0.0
    sl = arm_out_slices(layout, 0, ROBOT_OUT)
    Yn[0, sl["q"]], Yn[0, sl["bias"]] = q, bias
    with pytest.raises(InvalidInputError) as got:
        logs.raise_error(Yn, 0, 3)
    assert str(got.value) == str(want.value) and "delta" in str(got.value)
