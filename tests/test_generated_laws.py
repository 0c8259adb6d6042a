"""The generated team engine with every adaptation law and option, against the Python engine.

Ground truth: the Python team loop (:func:`da3c_opt.team.loop.run`: AdaptiveController,
GainUpdater, bus, plant) on the same setup; every log array of the TeamRun must agree to 1e-9
(abs + rel), the bus counters exactly. Each law is also shown to act (its logs differ from the
paper law's), so an update the generated path ignored could not pass. The scenario is E2 with
limits of 0.15 N (saturated from the first tenth of a second: the deficiency, K_f and bus paths
run) and a force-limit event (δ constant vs following the limit differ after it), 0.5 s.

Most runs use ``engine="casadi"``: the same expression graph as the compiled C, interpreted
(no compile per layout; the test session has a private, empty code cache). One test compiles
the ``robust`` layout (the tuned preset's law) and checks the C against both.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from da3c_opt.control import AdaptiveController
from da3c_opt.control.adaptation import AdaptationLaw, GainBounds, GainUpdater
from da3c_opt.symbolic import adaptation_step as ast
from da3c_opt.team import generated
from da3c_opt.team.controllers import nominal_params
from da3c_opt.team.generated import run_generated
from da3c_opt.team.generated_adaptation import adaptation_layout, law_params, law_state
from da3c_opt.team.logs import TeamRun
from da3c_opt.team.loop import TeamHooks, run, simulate
from da3c_opt.team.scenario import EventSpec, load_scenario
from da3c_opt.team.setup import build_setup

DURATION = 0.5
#: a box that binds on this scenario within 0.5 s (the defaults do not bind on E2)
TIGHT = (("bounds", (("K_x", 0.001), ("K_r", 0.334), ("W_phi", 0.0005), ("K_f", 1.0))),)
LAWS = {
    "projection": TIGHT,
    "sigma": (),
    "e_mod": (),
    "normalized": (),
    "robust": TIGHT,
}


@pytest.fixture(scope="module")
def sc():
    e2 = load_scenario("e2")
    team = dataclasses.replace(e2.team, F_max=np.full((3, 2), 0.15))
    events = (EventSpec(t=0.25, kind="force_scale", value=0.5, robot="B"),)
    return dataclasses.replace(e2, team=team, events=events, duration=DURATION)


def with_law(sc, name, params=(), rbf=True):
    c = dataclasses.replace(sc.controller, adaptation=name, adaptation_params=params)
    if not rbf:
        c = dataclasses.replace(c, rbf_centres=None)
    return dataclasses.replace(sc, controller=c)


def assert_same_logs(gen: TeamRun, py: TeamRun, tol: float = 1e-9) -> None:
    """Every field of the two runs: arrays to ``tol`` abs + rel, everything else equal."""
    for f in dataclasses.fields(TeamRun):
        a, b = getattr(gen, f.name), getattr(py, f.name)
        if isinstance(b, np.ndarray):
            assert a.shape == b.shape, f.name
            if b.dtype == bool:
                np.testing.assert_array_equal(a, b, err_msg=f.name)
            else:
                np.testing.assert_allclose(a, b, rtol=tol, atol=tol, err_msg=f.name)
        else:
            assert a == b, f.name


class GainLog(TeamHooks):
    """Θ (steps, K, nz, 2) and K_f (steps, K, 2, 3) of the Python controllers after each step."""

    def __init__(self) -> None:
        self.theta: list = []
        self.K_f: list = []

    def after_step(self, k, setup):
        gains = [c.gains for c in setup.controllers]
        self.theta.append([np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]) for g in gains])
        self.K_f.append([g.K_f for g in gains])


def python_run(setup):
    """(logs, Θ, K_f after every step) of the Python engine."""
    log = GainLog()
    r = run(setup, [log])
    return r, np.array(log.theta), np.array(log.K_f)


def generated_run(setup, monkeypatch, compiled=False):
    """(logs, Θ, K_f after every step) of the generated engine: chunks of one step, the
    state output recorded at each call of the chunk function."""
    states = []
    of = generated._Evaluator.of

    def recording(f):
        ev = of(f)
        trigger = ev.trigger

        def call():
            trigger()
            states.append(ev.outs[0].copy())

        ev.trigger = call
        return ev

    layout = generated._layout(setup)
    monkeypatch.setattr(generated._Evaluator, "of", recording)
    r = run_generated(setup, compiled=compiled, chunk=1)
    monkeypatch.undo()
    X = np.array(states)
    sl = [layout.state_slices(k) for k in range(len(setup.controllers))]
    theta = np.stack([X[:, s["theta"]].reshape(len(X), -1, 2) for s in sl], axis=1)
    K_f = np.stack([X[:, s["K_f"]].reshape(len(X), 2, 3) for s in sl], axis=1)
    return r, theta, K_f


def assert_engines_agree(make_setup, monkeypatch):
    """The logs and the gains after every step of both engines agree; the Python ones."""
    py = python_run(make_setup())
    gen = generated_run(make_setup(), monkeypatch)
    assert_same_logs(gen[0], py[0])
    for a, b, name in zip(gen[1:], py[1:], ("theta", "K_f"), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=name)
    return py


def assert_acts(a, b, tol: float = 5e-9) -> None:
    """The gains Θ and K_f of two Python runs differ by more than ``tol`` somewhere (above
    what the engines may differ by: 1e-12 + 1e-9 |gain|)."""
    assert float(np.abs(a[1] - b[1]).max()) > tol, "theta"
    assert float(np.abs(a[2] - b[2]).max()) > tol, "K_f"


@pytest.fixture(scope="module")
def paper_runs(sc):
    return {aware: python_run(build_setup(sc, "v", aware=aware)) for aware in (True, False)}


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
@pytest.mark.parametrize("law", list(LAWS))
def test_law_matches_python(sc, paper_runs, law, aware, monkeypatch):
    s = with_law(sc, law, LAWS[law])
    py = assert_engines_agree(lambda: build_setup(s, "v", aware=aware), monkeypatch)
    if aware:  # the deficiency path runs and the law moves both Θ and K_f
        assert py[0].messages > 300
        assert_acts(py, paper_runs[aware])
    else:  # K_f is inert
        assert float(np.abs(py[1] - paper_runs[aware][1]).max()) > 1e-7


@pytest.mark.parametrize("law", ["robust", "e_mod", "normalized"])
def test_law_without_rbf_matches_python(sc, law, monkeypatch):
    s = with_law(sc, law, LAWS[law], rbf=False)
    py = assert_engines_agree(lambda: build_setup(s, "v"), monkeypatch)
    assert_acts(py, python_run(build_setup(with_law(sc, "paper", rbf=False), "v")))


def test_compiled_robust_matches_python(sc):
    """The C of the robust layout (one compile, ~3 s cold: chunks of 10 steps keep the
    source small) against the Python engine and the interpreted graph."""
    s = with_law(sc, "robust", TIGHT)
    py = simulate(s, "v", engine="python")
    gen = run_generated(build_setup(s, "v"), compiled=True, chunk=10)
    assert_same_logs(gen, py)
    cas = run_generated(build_setup(s, "v"), compiled=False, chunk=10)
    for f in ("xdot", "F_nominal", "F_applied", "xdot_ref"):
        np.testing.assert_array_equal(getattr(gen, f), getattr(cas, f), err_msg=f)


def test_robust_without_delay_is_the_projection(sc):
    """On the zero-delay bus no message is late: the robust law is its projection alone."""
    a = simulate(with_law(sc, "robust", TIGHT), "v", engine="casadi")
    b = simulate(with_law(sc, "projection", TIGHT), "v", engine="casadi")
    assert_same_logs(a, b, tol=0.0)


# ------------------------------------------------------------- options of AdaptiveConfig

_rng = np.random.default_rng(7)


def _spd(n, gain):
    A = _rng.normal(size=(n, n)) * 0.3
    return gain * (np.eye(n) + A @ A.T / n)


MATRIX = {
    "gamma_x": _spd(3, 1e5),
    "gamma_r": _spd(3, 1e3),
    "gamma_phi": _spd(10, 200.0),
    "gamma_f": _spd(2, 50.0),
}
OPTIONS = {
    "explicit": {"integration": "explicit"},
    "explicit_sigma": {"integration": "explicit", "adaptation": AdaptationLaw.named("sigma")},
    "frozen": {"adapt": False},
    "leakage": {"leakage": 0.5},
    "delta_none": {"delta": None},
    "matrix": MATRIX,
    "matrix_e_mod": {**MATRIX, "adaptation": AdaptationLaw.named("e_mod")},
    "matrix_projection_normalized": {
        **MATRIX,
        "adaptation": AdaptationLaw.named("projection", kappa=0.5, bounds=GainBounds(K_x=0.05)),
    },
}


def setup_with(sc, aware, **changes):
    """The scenario's setup with every controller's config changed (same grasp, nominal)."""
    s = build_setup(sc, "v", aware=aware)
    s.controllers = [
        AdaptiveController(
            c.name,
            c.grasp,
            nominal_params(sc),
            dataclasses.replace(c.config, **changes),
            sc.n_robots,
            s.xdot0,
        )
        for c in s.controllers
    ]
    return s


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
@pytest.mark.parametrize("option", list(OPTIONS))
def test_option_matches_python(sc, paper_runs, option, aware, monkeypatch):
    py = assert_engines_agree(lambda: setup_with(sc, aware, **OPTIONS[option]), monkeypatch)
    if option == "delta_none":  # δ is not a gain: it acts on F̄ after the limit changes
        if aware:
            assert float(np.abs(py[0].F_bar - paper_runs[aware][0].F_bar).max()) > 1e-4
    elif aware and option != "frozen":
        assert_acts(py, paper_runs[aware])
    else:
        assert float(np.abs(py[1] - paper_runs[aware][1]).max()) > 1e-7


# ---------------------------------------------------------------- projection invariant


def test_projection_keeps_gains_in_the_box(sc, monkeypatch):
    """Every gain of every robot after every step of the generated engine lies in the box
    |Θ_ij| <= θ̄_i, |K_f| <= K̄_f; the paper law's gains on the same run leave it (it binds)."""
    s = with_law(sc, "projection", TIGHT)
    bounds = adaptation_law_of(s).bounds
    lim = bounds.theta_limits(3, 10)[None, None]  # (1, 1, nz, 1)
    _, theta, K_f = generated_run(build_setup(s, "v"), monkeypatch)
    assert theta.shape[2] == lim.shape[2]
    assert np.all(np.abs(theta) <= lim) and np.all(np.abs(K_f) <= bounds.K_f)
    assert np.any(np.abs(theta) == lim)  # on the boundary
    _, theta, K_f = generated_run(build_setup(with_law(sc, "paper"), "v"), monkeypatch)
    out = np.abs(theta) > lim
    assert out[:, :, :3].any() and out[:, :, 3:6].any() and out[:, :, 9:].any()  # K_x, K_r, W_φ
    assert np.any(np.abs(K_f) > bounds.K_f)


def adaptation_law_of(sc):
    return setup_with(sc, True).controllers[0].config.adaptation


# -------------------------------------------- the leak window (the bus's input: message age)


def _gain_functions(layout, ctrl):
    """SX functions of one robot's update: (Θ, K_f, t_late, z, w, ΔF, ws, sat, t, age, p) ->
    (Θ use, Θ⁺, K_f use, K_f⁺, t_late⁺), p filled by :func:`law_params` from ``ctrl``."""
    nz, p = ctrl._nz, ctrl.n_features
    sizes = {"gamma": nz, "gamma_f": 4, **layout.param_sizes((3, 3, 3, p), 2, 3)}
    slices, o = {}, 0
    for key, n in sizes.items():
        slices[key] = slice(o, o + n)
        o += n
    pv = ca.SX.sym("p", o)
    P = {k: pv[sl] for k, sl in slices.items()}
    th, Kf = ca.SX.sym("th", nz, 2), ca.SX.sym("Kf", 2, 3)
    late, sat, t, age = (ca.SX.sym(n) for n in ("late", "sat", "t", "age"))
    z, w, dF, ws = (ca.SX.sym(n, m) for n, m in (("z", nz), ("w", 2), ("dF", 2), ("ws", 3)))
    vz, vw, vdF, vws = (ca.vertsplit(v) for v in (z, w, dF, ws))
    leaking, late_next = ast.leak_state(layout, P, 0.002, t, late, age, True)
    th_use, th_new = ast.theta_step(layout, (3, 3, 3, p), th, vz, vw, 0.002, P, leaking)
    Kf_use, Kf_new = ast.K_f_step(layout, Kf, vdF, vws, sat, 0.002, P, leaking)
    f = ca.Function(
        "g",
        [th, Kf, late, z, w, dF, ws, sat, t, age, pv],
        [th_use, th_new, Kf_use, Kf_new, late_next],
    )
    pnum = np.zeros(o)
    pnum[slices["gamma"]] = np.concatenate([np.diag(G) for G in ctrl.gammas[:4]])
    pnum[slices["gamma_f"]] = ctrl.gammas[4].ravel()
    law_params(layout, ctrl, slices, pnum, p)
    return f, pnum


@pytest.mark.parametrize("integration", ["semi_implicit", "explicit"])
@pytest.mark.parametrize("gamma", ["scalar", "matrix"])
def test_leak_window_follows_late_messages(sc, integration, gamma):
    """A sequence of steps with late messages (age > dt/2) at some of them: the symbolic
    update (Θ, K_f, t_late) equals GainUpdater's as AdaptiveController orders it (semi-implicit:
    gains, then the messages; explicit: the messages, then the gains), and the leak acts in
    the window only."""
    law = AdaptationLaw.named("robust", leak_window=0.01, nu=2e3, bounds=GainBounds(5, 5, 5, 5, 5))
    changes = {"adaptation": law, "integration": integration}
    if gamma == "matrix":
        changes.update(MATRIX)
    ctrl = setup_with(sc, True, **changes).controllers[0]
    layout = adaptation_layout(ctrl.config, ctrl.n_features, late_messages=True)
    assert layout.timed and layout.gamma_matrix == (gamma == "matrix")
    f, pnum = _gain_functions(layout, ctrl)
    g = ctrl.gains
    theta0 = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi])
    Gm = np.zeros((ctrl._nz, ctrl._nz))
    o = 0
    for G in ctrl.gammas[:4]:
        Gm[o : o + len(G), o : o + len(G)] = G
        o += len(G)
    Gam = Gm if gamma == "matrix" else np.diag(Gm)
    upd = GainUpdater(law, Gam, ctrl.gammas[4], 3, ctrl.n_features)
    upd.reset(theta0, g.K_f)
    rng = np.random.default_rng(3)
    x = np.zeros(1)
    law_state(layout, {"late": slice(0, 1)}, x)  # the engine's initial t_late
    th, Kf, late = theta0.copy(), g.K_f.copy(), x[0]
    assert late == upd._late_until
    dt = 0.002
    leaked = []
    for k in range(30):
        t = k * dt
        z, w = rng.normal(size=ctrl._nz) * 0.1, rng.normal(size=2) * 0.01
        dF, ws = rng.normal(size=2) * 0.1, rng.normal(size=3) * 0.01
        sat = bool(k % 3)
        age = 0.004 if k in (4, 5, 12) else (0.0009 if k == 20 else 0.0)  # > dt/2 or not
        out = [np.array(v) for v in f(th, Kf, late, z, w, dF, ws, float(sat), t, age, pnum)]
        if integration == "explicit" and age > 0.5 * dt:
            upd.saw_late(t)
        leaked.append(upd.leaking(t))
        th_ref = upd.theta_step(th, z, w, dt, t)
        Kf_ref = upd.K_f_step(Kf, dF, ws, dt, upd.leaking(t)) if sat or upd.leaking(t) else Kf
        if integration == "semi_implicit" and age > 0.5 * dt:
            upd.saw_late(t)
        np.testing.assert_allclose(out[1], th_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out[3], Kf_ref, rtol=1e-12, atol=1e-15)
        used = (out[1], out[3]) if integration == "semi_implicit" else (th, Kf)
        np.testing.assert_array_equal(out[0], used[0])
        np.testing.assert_array_equal(out[2], used[1])
        assert out[4].item() == upd._late_until
        th, Kf, late = out[1], out[3], out[4].item()
    # the window opened at the late messages and closed 0.01 s after the last one
    first = 4 if integration == "explicit" else 5
    assert leaked[first] and not leaked[first - 1] and not any(leaked[18:])
