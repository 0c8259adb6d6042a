"""Polytope saturation on the generated team engine against the Python path.

Ground truth: the Python path (``simulate(..., engine="python")`` / ``loop.run``, i.e.
``AdaptiveController`` with ``saturation._mu_polytope`` / ``_clip_polytope``) on the same
scenario, every log array of the run equal to 1e-9; the symbolic projection against
``saturation._project_polygon`` (bit for bit) and against a QP solved by CVXPY/Clarabel.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from da3c_opt.control.saturation import _inside_2d, _project_polygon, project_onto_polytope
from da3c_opt.errors import InvalidInputError
from da3c_opt.symbolic.polytope_step import polygon_projection
from da3c_opt.symbolic.team_step import ROBOT_OUT, TeamStepLayout
from da3c_opt.team import generated
from da3c_opt.team.generated_polytope import _tol_b, check_projections
from da3c_opt.team.loop import run, simulate
from da3c_opt.team.scenario import EventSpec, load_scenario
from da3c_opt.team.setup import build_setup


def assert_same_run(a, b, tol=1e-9):
    """Every field of two TeamRuns but which engine ran: float arrays to tol (abs + rel), the
    rest exactly."""
    for key, want in vars(b).items():
        if key in ("engine", "engine_reason"):
            continue
        got = getattr(a, key)
        if isinstance(want, np.ndarray) and want.dtype.kind == "f":
            assert got.shape == want.shape, key
            np.testing.assert_allclose(got, want, rtol=tol, atol=tol, err_msg=key)
        elif isinstance(want, np.ndarray):
            np.testing.assert_array_equal(got, want, err_msg=key)
        else:
            assert got == want, key


@pytest.fixture(scope="module")
def e2():
    return load_scenario("e2")


@pytest.fixture(scope="module")
def e4_short():
    """E4 (fixed limits, RBF) with a mass change, a force-limit drop of B and C switched off
    inside a 1.2 s run, off the chunk grid."""
    sc = load_scenario("e4")
    events = (
        EventSpec(t=0.3013, kind="mass", value=30.0),
        EventSpec(t=0.5, kind="force_scale", value=0.5, robot="B"),
        EventSpec(t=0.8, kind="robot_off", robot="C"),
    )
    return dataclasses.replace(sc, events=events, duration=1.2)


def _at_limit(run):
    """(corner, edge): robot-steps whose applied force is on both / one of its box limits."""
    on = np.isclose(np.abs(run.F_applied), run.F_max, rtol=1e-9, atol=0.0)
    return on.all(axis=2), on.any(axis=2)


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e2_polytope_generated_equals_python(e2, aware):
    py = simulate(e2, "v", aware=aware, saturation="polytope", duration=2.0, engine="python")
    gen = simulate(e2, "v", aware=aware, saturation="polytope", duration=2.0, engine="generated")
    assert_same_run(gen, py)
    # the saturation did act (after ~1 s): projections onto facets, deficiency published
    corner, edge = _at_limit(py)
    assert (edge & ~corner).sum() > 100
    assert np.all(np.abs(gen.F_applied) < gen.F_max)  # the safety margin: strictly inside
    if aware:
        assert py.messages > 50 and np.abs(py.deficiency).max() > 0.05
    else:
        assert py.messages == 0


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e4_polytope_interpreted_equals_python(e4_short, aware):
    py = simulate(e4_short, "v", aware=aware, saturation="polytope", engine="python")
    cas = simulate(e4_short, "v", aware=aware, saturation="polytope", engine="casadi")
    assert_same_run(cas, py)
    assert np.abs(py.deficiency).max() > 0.05  # saturated


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_e4_events_polytope(e4_short, aware):
    py = simulate(e4_short, "v", aware=aware, saturation="polytope", engine="python")
    gen = simulate(e4_short, "v", aware=aware, saturation="polytope", engine="generated")
    assert_same_run(gen, py)
    k_b = int(np.searchsorted(py.t, 0.5 - 1e-9))
    k_c = int(np.searchsorted(py.t, 0.8 - 1e-9))
    assert np.all(gen.F_max[k_b:, 1] == 0.5 * gen.F_max[0, 1])
    assert not gen.active[k_c:, 2].any() and np.all(gen.F_applied[k_c:, 2] == 0.0)
    # projections onto vertices too, and B saturates against its halved box after the drop
    corner, edge = _at_limit(py)
    assert corner.sum() > 100 and edge[k_b:, 1].any()


def _fixed_limits(seed, K):
    """K random 3-joint polygons (6 facets, none parallel to an axis) of about 1 N."""
    from da3c_opt.reliability import FixedLimit

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(K):
        tau = rng.uniform(0.8, 1.2, 3)
        out.append(
            FixedLimit.from_jacobian(
                rng.normal(size=(2, 3)), tau, 0.3 * tau * rng.uniform(-1, 1, 3)
            )
        )
    return out


@pytest.mark.parametrize("aware", [True, False], ids=["aware", "agnostic"])
def test_fixed_polygons_generated_equals_python(e2, aware):
    """General polygons (fixed force sets of the reliability cases), a force-limit drop and a
    robot switched off: the loop and the chunk function on the same setup (interpreted: the
    compiled C of the same function is checked on E2 and on these polygons above and below)."""
    events = (
        EventSpec(t=0.4, kind="force_scale", value=0.6, robot="A"),
        EventSpec(t=0.7, kind="robot_off", robot="B"),
    )
    sc = dataclasses.replace(e2, events=events)
    limits = _fixed_limits(3, sc.n_robots)

    def setup():
        return build_setup(
            sc, "v", duration=1.0, aware=aware, saturation="polytope", force_sets=limits
        )

    py = run(setup())
    gen = generated.run_generated(setup(), compiled=False)
    assert_same_run(gen, py)
    A, b = limits[0].polytope(0.6)
    k = int(np.searchsorted(py.t, 0.4 - 1e-9))
    slack = np.einsum("ij,nj->ni", A, py.F_applied[k:, 0]) - b
    assert slack.max() <= 0.0 and np.any(slack.max(axis=1) > -1e-9)  # on A's shrunk polygon


# ----------------------------------------------------------------------- the projection


def _polygons(rng):
    """Torque polygons of 2–4 joints with bias (4–8 facets) and boxes."""
    for n in (2, 3, 4):
        for _ in range(4):
            J = rng.normal(size=(2, n))
            tau = rng.uniform(1.0, 10.0, n)
            bias = rng.uniform(-0.8, 0.8, n) * tau
            yield np.vstack([J.T, -J.T]), np.concatenate([tau - bias, tau + bias])
    eye = np.eye(2)
    for _ in range(3):
        F = rng.uniform(0.5, 5.0, 2)
        yield np.vstack([eye, -eye]), np.concatenate([F, F])


def _vertices(A, b):
    V = []
    for i in range(len(b)):
        for j in range(i + 1, len(b)):
            M = A[[i, j]]
            if abs(np.linalg.det(M)) > 1e-9:
                v = np.linalg.solve(M, b[[i, j]])
                if np.all(A @ v <= b + 1e-9 * (1 + np.abs(b))):
                    V.append(v)
    return np.array(V)


def _points(rng, A, b):
    """Inside, on and near edges and vertices (1e-12 … 1e-3 of the size), and far outside."""
    V = _vertices(A, b)
    s = float(np.abs(V).max())
    P = [w @ V for w in rng.dirichlet(np.ones(len(V)), 6)]
    for v in V:
        P += [v, v * (1 + 1e-12), v + rng.normal(size=2) * 1e-9 * s]
        P += [v + rng.normal(size=2) * 1e-3 * s, 1.5 * v + rng.normal(size=2) * 0.1 * s]
    for i in range(len(b)):
        on = [v for v in V if abs(A[i] @ v - b[i]) < 1e-9 * (1 + abs(b[i]))]
        if len(on) == 2:
            m = 0.5 * (on[0] + on[1])
            nrm = A[i] / np.linalg.norm(A[i])
            P += [m, m + 1e-10 * s * nrm, m - 1e-10 * s * nrm, m + 0.3 * s * nrm]
    P += list(rng.normal(size=(6, 2)) * 3 * s)
    # far away, where the 1e-12 max|A| max|x| part of the tolerance covers the rounding
    P += [V[0] * 1e9, V[-1] * 1e11 + rng.normal(size=2) * 1e9 * s]
    return P


def _qp(A, b):
    """x -> argmin |y − x|² s.t. A y <= b, by CVXPY/Clarabel (one parametrised problem)."""
    import cvxpy as cp

    y, xp = cp.Variable(2), cp.Parameter(2)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(y - xp)), [A @ y <= b])

    def solve(x):
        xp.value = x
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        return np.asarray(y.value)

    return solve


def test_symbolic_projection_equals_python_path_and_qp():
    rng = np.random.default_rng(0)
    funcs: dict[int, object] = {}
    n, n_qp, n_out = 0, 0, 0
    for A, b in _polygons(rng):
        p = len(b)
        if p not in funcs:
            funcs[p] = polygon_projection(p)
        f = funcs[p]
        tb, ta = _tol_b(b), 1e-12 * float(np.abs(A).max())
        qp = _qp(A, b)
        for i, x in enumerate(_points(rng, A, b)):
            y = np.array(f(A.ravel(), b, x, tb, ta)).ravel()
            want = _project_polygon(A, b, x)
            np.testing.assert_array_equal(y, want)  # the same operations: bit for bit
            np.testing.assert_array_equal(want, project_onto_polytope(A, b, x))
            assert _inside_2d(A, b, y)  # exactly inside (pulled in)
            if _inside_2d(A, b, x):  # rows as a0 x0 + a1 x1 (A @ x may fuse)
                assert np.array_equal(y, x)
            else:
                n_out += 1
            if i % 16 == 0 and np.abs(x).max() < 1e4:  # a QP on 1/16 (not the far ones)
                scale = 1.0 + float(np.abs(x).max())
                assert np.abs(y - qp(x)).max() <= 1e-6 * scale
                n_qp += 1
            n += 1
    assert n > 500 and n_out > 200 and n_qp > 30


def _saturation_function(p, aware):
    """(F, A, b_safe, b_delta, tols, µ) -> (F̄, applied) of :func:`saturate_polytope`."""
    import casadi as ca

    from da3c_opt.symbolic.polytope_step import polytope_param_sizes, saturate_polytope

    sizes = {**polytope_param_sizes(p), "mu": 1}
    ps, o = {}, 0
    for key, n in sizes.items():
        ps[key] = slice(o, o + n)
        o += n
    par, Fk = ca.SX.sym("p", o), ca.SX.sym("F", 2)
    bar, app = saturate_polytope(par, ps, [Fk[0], Fk[1]], p, aware)
    f = ca.Function("sat", [Fk, par], [ca.vertcat(*bar), ca.vertcat(*app)])

    def call(F, A, b_safe, b_delta, tols, mu):
        out = f(F, np.concatenate([A.ravel(), b_safe, b_delta, tols, [mu]]))
        return tuple(np.array(v).ravel() for v in out)

    return call


def test_symbolic_saturation_equals_python_path():
    """µ-modification and clipping on the polygon, bit for bit against ``_mu_polytope`` and
    ``_clip_polytope`` (inside P_δ, between P_δ and P, outside P)."""
    from da3c_opt.control.saturation import _clip_polytope, _mu_polytope, _safe

    rng = np.random.default_rng(2)
    funcs = {}
    n_band = 0
    for A, b in _polygons(rng):
        p = len(b)
        if p not in funcs:
            funcs[p] = (_saturation_function(p, True), _saturation_function(p, False))
        aware, agnostic = funcs[p]
        delta = 0.1 * np.full(2, float((b / np.abs(A).sum(axis=1)).min()))
        b_safe, b_delta = _safe(b), b - np.abs(A) @ delta
        tols = np.array([_tol_b(b_safe), _tol_b(b_delta), 1e-12 * float(np.abs(A).max())])
        mu = float(rng.uniform(0.2, 3.0))
        for x in _points(rng, A, b):
            want = _mu_polytope(x, A, b, b_delta, mu)
            got = aware(x, A, b_safe, b_delta, tols, mu)
            np.testing.assert_array_equal(got[0], want.F_bar)
            np.testing.assert_array_equal(got[1], want.F_applied)
            want = _clip_polytope(x, A, b)
            got = agnostic(x, A, b_safe, b_delta, tols, mu)
            np.testing.assert_array_equal(got[0], want.F_bar)
            np.testing.assert_array_equal(got[1], want.F_applied)
            n_band += bool(np.all(A @ x < b) and np.any(A @ x > b_delta))
    assert n_band > 50


def test_compiled_projection_equals_python_path():
    from da3c_opt.symbolic.codegen import compile_function

    rng = np.random.default_rng(1)
    f = compile_function(polygon_projection(6))
    for A, b in _polygons(rng):
        if len(b) != 6:
            continue
        tb, ta = _tol_b(b), 1e-12 * float(np.abs(A).max())
        for x in _points(rng, A, b):
            y = np.array(f(A.ravel(), b, x, tb, ta)).ravel()
            np.testing.assert_array_equal(y, _project_polygon(A, b, x))


def test_empty_polygon_raises_like_python():
    """No candidate passes on an empty set: the Python path raises; the symbolic one gives NaN,
    which the engine turns into the same error."""
    A = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    b = np.array([-1.0, -1.0, 1.0])  # x <= -1 and x >= 1
    x = np.array([0.0, 0.0])
    with pytest.raises(InvalidInputError) as exc:
        _project_polygon(A, b, x)
    f = polygon_projection(3)
    y = np.array(f(A.ravel(), b, x, _tol_b(b), 1e-12)).ravel()
    assert np.isnan(y).all()
    R = np.zeros((4, 2, ROBOT_OUT))
    R[2, 1, 7:9] = y
    check_projections(R, [True, False])  # robot 1 is off: its outputs are not used
    with pytest.raises(InvalidInputError) as exc2:
        check_projections(R, [True, True])
    assert exc2.value.argument == exc.value.argument == "polytope"


def test_polytope_runs_are_covered(e2):
    assert generated.applicable(e2, saturation="polytope") is None
    a = simulate(e2, "v", saturation="polytope", duration=0.2, engine="auto")
    b = simulate(e2, "v", saturation="polytope", duration=0.2, engine="generated")
    for key, v in vars(b).items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(getattr(a, key), v, err_msg=key)
    for bad in (-1, True, 2.0):
        with pytest.raises(InvalidInputError) as exc:
            TeamStepLayout(3, 0, (0, 1, 2), True, True, n_facets=bad)
        assert exc.value.argument == "n_facets"
