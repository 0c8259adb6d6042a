"""Numerics at the edges of the capability inputs: huge and tiny directions and Jacobians, limits
too large to compute with, flags that must be booleans, values that are not numbers, and limits
given as (n, 1) columns. Each expected value comes from an independent relation (scaling laws,
the unscaled problem, qhull)."""

from __future__ import annotations

import numpy as np
import pytest
from test_polytopes import qhull_vertices, same_point_sets

from da3c_opt.capability import max_box, max_force_along, max_force_closed_form
from da3c_opt.capability.api import capability_from_robot
from da3c_opt.errors import InvalidInputError, UnboundedError
from da3c_opt.geometry import force_polytope
from da3c_opt.robots import load

from conftest import random_problem


@pytest.fixture
def prob():
    J, tau, bias = random_problem(np.random.default_rng(5), 3, 7)
    return J, tau, bias


# ------------------------------------------------------------------ directions


@pytest.mark.parametrize("big", [1e200, 1e300, 1e154])
def test_direction_scale_free(prob, big):
    """[1e200, 1e200, 0] is the direction [1, 1, 0]: same force, no overflow to a zero vector."""
    J, tau, bias = prob
    ref = max_force_along(J, tau, [1.0, 1.0, 0.0], bias)
    res = max_force_along(J, tau, [big, big, 0.0], bias)
    np.testing.assert_allclose(res.force, ref.force, rtol=1e-14)
    v, x = force_polytope(J, tau, bias).support([big, big, 0.0])
    v1, x1 = force_polytope(J, tau, bias).support([1.0, 1.0, 0.0])
    assert v == pytest.approx(v1, rel=1e-14)


def test_zero_direction_still_refused(prob):
    J, tau, bias = prob
    with pytest.raises(InvalidInputError, match="direction"):
        max_force_along(J, tau, [0.0, 0.0, 0.0], bias)


# ------------------------------------------------------------------ tiny / huge Jacobians


@pytest.mark.parametrize("c", [1e-14, 1e-8, 1e6])
def test_scaled_full_rank_jacobian(prob, c):
    """cJ is full rank for any c > 0: the capability scales as 1/c (α (cJ)ᵀ d = (α c) Jᵀ d),
    the box half-widths too, and the polytope's vertices are those of J divided by c."""
    J, tau, bias = prob
    d = np.array([0.2, -0.5, 1.0])
    ref = max_force_along(J, tau, d, bias)
    res = max_force_along(c * J, tau, d, bias)
    assert res.magnitude == pytest.approx(ref.magnitude / c, rel=1e-12)
    assert res.limiting_joint == ref.limiting_joint
    box = max_box(c * J, tau, bias)
    np.testing.assert_allclose(box.half_widths, max_box(J, tau, bias).half_widths / c, rtol=1e-12)
    P = force_polytope(c * J, tau, bias)
    W = qhull_vertices(P.A, P.b)  # independent vertex set of the scaled polytope
    assert same_point_sets(P.vertices, W, 1e-6 * np.abs(W).max())
    ref_V = force_polytope(J, tau, bias).vertices / c
    assert same_point_sets(P.vertices, ref_V, 1e-9 * np.abs(ref_V).max())


@pytest.mark.parametrize("c", [1e-14, 1.0, 1e6])
def test_rank_deficient_jacobian_at_any_scale(prob, c):
    """A dependent row stays rank-deficient whatever the scale (the test is relative)."""
    J, tau, bias = prob
    Jd = J.copy()
    Jd[2] = Jd[0] - 2.0 * Jd[1]
    with pytest.raises(UnboundedError, match="J"):
        force_polytope(c * Jd, tau, bias)
    # the force along the null space of Jᵀ costs no torque
    null = np.linalg.svd((c * Jd).T)[2][-1]
    with pytest.raises(UnboundedError, match="J"):
        max_force_along(c * Jd, tau, null, bias)


# ------------------------------------------------------------------ out of range


@pytest.mark.parametrize(
    "fn",
    [
        lambda J, t, b: force_polytope(J, t, b),
        lambda J, t, b: max_force_along(J, t, [0.0, 0.0, 1.0], b),
        lambda J, t, b: max_box(J, t, b),
    ],
    ids=["force_polytope", "max_force_along", "max_box"],
)
@pytest.mark.parametrize("which", ["all", "one"])
def test_huge_limits_are_out_of_range(prob, fn, which):
    """1e308 limits are finite: the message says out of range (tau_hi − tau_lo or a sum over
    the limits overflows), not "not finite"."""
    J, tau, bias = prob
    t = np.full(7, 1e308) if which == "all" else np.r_[1e308, tau[1:]]
    with pytest.raises(InvalidInputError, match="tau_max") as info:
        fn(J, t, bias)
    assert "range" in str(info.value) and "NaN" not in str(info.value)
    with pytest.raises(InvalidInputError, match="NaN"):
        fn(J, np.r_[np.nan, tau[1:]], bias)


# ------------------------------------------------------------------ flags


@pytest.mark.parametrize("flag", [1, 0, "yes", "", None, np.array([True]), 1.0])
def test_two_sided_must_be_boolean(prob, flag):
    J, tau, bias = prob
    for call in (
        lambda: max_force_along(J, tau, [1.0, 0.0, 0.0], bias, two_sided=flag),
        lambda: max_force_closed_form(J, tau, [1.0, 0.0, 0.0], bias, two_sided=flag),
    ):
        with pytest.raises(InvalidInputError, match="two_sided"):
            call()
    r = load("panda")
    with pytest.raises(InvalidInputError, match="two_sided"):
        capability_from_robot(r, r.q_home, np.zeros(7), np.zeros(7), [1, 0, 0], two_sided=flag)


def test_numpy_bool_flag_accepted(prob):
    J, tau, bias = prob
    a = max_force_along(J, tau, [1.0, 0.0, 0.0], bias, two_sided=np.bool_(True))
    b = max_force_along(J, tau, [1.0, 0.0, 0.0], bias, two_sided=True)
    np.testing.assert_array_equal(a.force, b.force)


# ------------------------------------------------------------------ not numbers


NOT_NUMBERS = {
    "bool_array": lambda v: np.ones(np.shape(v), dtype=bool),
    "bool_list": lambda v: [True] * len(v),
    "bool_in_list": lambda v: [True, *np.asarray(v)[1:].tolist()],
    "bool_in_int_list": lambda v: [True, *np.ones(len(v) - 1, dtype=int).tolist()],
    "timedelta": lambda v: np.ones(np.shape(v)).astype("timedelta64[s]"),
    "datetime": lambda v: np.full(np.shape(v), np.datetime64("2020-01-01")),
}


@pytest.mark.parametrize("kind", list(NOT_NUMBERS))
@pytest.mark.parametrize("arg", ["tau_max", "bias", "direction", "tau_min"])
def test_booleans_and_times_are_not_numbers(prob, kind, arg):
    J, tau, bias = prob
    kw = {"J": J, "tau_max": tau, "direction": np.array([1.0, 0.0, 0.0]), "bias": bias}
    kw["tau_min"] = -tau
    kw[arg] = NOT_NUMBERS[kind](kw[arg])
    with pytest.raises(InvalidInputError, match=arg):
        max_force_along(**kw)
    if arg != "direction":
        kw.pop("direction")
        with pytest.raises(InvalidInputError, match=arg):
            force_polytope(**kw)
        with pytest.raises(InvalidInputError, match=arg):
            max_box(**kw)


def test_boolean_jacobian_refused(prob):
    J, tau, bias = prob
    with pytest.raises(InvalidInputError, match="J"):
        force_polytope(J != 0, tau, bias)
    with pytest.raises(InvalidInputError, match="J"):
        max_force_along(J > 0, tau, [1.0, 0.0, 0.0], bias)


# ------------------------------------------------------------------ (n, 1) columns


def test_limit_columns_accepted(prob):
    """pycapacity passes limits as (n, 1) columns: same results as the flat vectors."""
    J, tau, bias = prob
    lo = -0.8 * tau
    d = [0.0, 1.0, 0.0]
    a = max_force_along(J, tau[:, None], d, bias, lo[:, None])
    b = max_force_along(J, tau, d, bias, lo)
    np.testing.assert_array_equal(a.force, b.force)
    np.testing.assert_array_equal(
        max_box(J, tau[:, None], bias, lo[:, None]).half_widths,
        max_box(J, tau, bias, lo).half_widths,
    )
    P1 = force_polytope(J, tau[:, None], bias, lo[:, None])
    P2 = force_polytope(J, tau, bias, lo)
    np.testing.assert_array_equal(P1.vertices, P2.vertices)
    np.testing.assert_array_equal(P1.b, P2.b)
    assert P1.tau_hi.shape == (7,)


@pytest.mark.parametrize("shape", [(1, 7), (7, 2), (7, 1, 1)])
def test_other_2d_limits_refused(prob, shape):
    J, tau, bias = prob
    bad = np.resize(tau, shape)
    with pytest.raises(InvalidInputError, match="tau_max"):
        max_force_along(J, bad, [1.0, 0.0, 0.0], bias)
    with pytest.raises(InvalidInputError, match="tau_max"):
        force_polytope(J, bad, bias)


@pytest.mark.parametrize("c", [1e-12, 1e9])
def test_scaled_limits_scale_the_polytope(prob, c):
    """Limits and bias times c: the polytope (vertices, box, directional maximum) times c; the
    feasibility and dedupe tolerances are relative, so tiny polytopes keep every vertex."""
    J, tau, bias = prob
    P = force_polytope(J, tau, bias)
    Pc = force_polytope(J, c * tau, c * bias)
    assert same_point_sets(Pc.vertices, c * P.vertices, 1e-9 * c * np.abs(P.vertices).max())
    W = qhull_vertices(Pc.A, Pc.b)
    assert same_point_sets(Pc.vertices, W, 1e-6 * np.abs(W).max())
    d = [0.3, 0.1, -1.0]
    assert max_force_along(J, c * tau, d, c * bias).magnitude == pytest.approx(
        c * max_force_along(J, tau, d, bias).magnitude, rel=1e-12
    )


def test_batch_direction_scale_free(prob):
    """The batched closed form normalises [1e200, 1e200, 0] like [1, 1, 0]."""
    from da3c_opt.capability import max_force_along_batch

    J, tau, bias = prob
    d = np.array([[1e200, 1e200, 0.0], [0.0, 1e-3, 1e300]])
    mags, joints = max_force_along_batch(np.stack([J, J]), tau, d, np.stack([bias, bias]))
    for k, unit in enumerate(([1.0, 1.0, 0.0], [0.0, 0.0, 1.0])):
        ref = max_force_along(J, tau, unit, bias)
        assert mags[k] == pytest.approx(ref.magnitude, rel=1e-12)
        assert joints[k] == ref.limiting_joint


def test_rank_decision_on_random_products():
    """J = W A with A (m − 1, n) has rank m − 1 (exactly, up to rounding) at any scale: always
    refused; a random full J at the same scales is always accepted (the SVD agrees with both)."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        m = int(rng.choice([2, 3, 6]))
        n = m + int(rng.integers(0, 3))
        c = 10.0 ** rng.uniform(-10, 10)
        tau = rng.uniform(0.5, 5.0, n)
        Jd = c * rng.normal(size=(m, m - 1)) @ rng.normal(size=(m - 1, n))
        with pytest.raises(UnboundedError, match="J"):
            force_polytope(Jd, tau)
        Jf = c * rng.normal(size=(m, n))
        s = np.linalg.svd(Jf, compute_uv=False)
        assert s[-1] > 1e-9 * s[0]
        assert force_polytope(Jf, tau).dim == m
