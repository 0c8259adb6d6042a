"""Closed-form directional capability against the exact vertex set, batch and box."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from da3c_opt.capability import (
    capability_from_robot,
    max_box,
    max_force_along,
    max_force_along_batch,
)
from da3c_opt.errors import InfeasibleError, InvalidInputError, UnboundedError, UnknownNameError
from da3c_opt.geometry import force_polytope
from da3c_opt.robots import load

from conftest import random_problem


def ray_from_vertices(V: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Independent ground truth: largest α with α d in conv(V), and the relative tolerance it has.

    From qhull's facets of V (exact to round-off); where qhull reports a precision problem (it
    does on some nearly degenerate 6-D vertex sets) from the LP over the V-representation
    max α s.t. Vᵀ λ = α d, Σ λ = 1, λ >= 0 (HiGHS, ~1e-9).
    """
    try:
        hull = ConvexHull(V)
    except QhullError:
        k, m = V.shape
        c = np.zeros(k + 1)
        c[-1] = -1.0
        A_eq = np.zeros((m + 1, k + 1))
        A_eq[:m, :k] = V.T
        A_eq[:m, k] = -d
        A_eq[m, :k] = 1.0
        b_eq = np.zeros(m + 1)
        b_eq[m] = 1.0
        res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * k + [(None, None)])
        assert res.status == 0
        return float(res.x[-1]), 1e-7
    normals, offsets = hull.equations[:, :-1], -hull.equations[:, -1]  # n·x <= offset
    nd = normals @ d
    pos = nd > 1e-14
    return float(np.min(offsets[pos] / nd[pos])), 1e-9


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.sampled_from([2, 3, 6]), extra=st.integers(0, 3))
def test_directional_max_equals_vertex_ray(seed, m, extra):
    rng = np.random.default_rng(seed)
    n = m + (extra if m < 6 else min(extra, 2))
    J, tau, bias = random_problem(rng, m, n)
    d = rng.normal(size=m)
    res = max_force_along(J, tau, d, bias)
    V = force_polytope(J, tau, bias).vertices
    alpha, rtol = ray_from_vertices(V, d / np.linalg.norm(d))
    assert res.magnitude == pytest.approx(alpha, rel=rtol)
    # the limiting joint is at its limit, all others inside
    tau_opt = J.T @ res.force + bias
    j = res.limiting_joint
    assert abs(abs(tau_opt[j]) - tau[j]) <= 1e-9 * tau[j]
    assert np.all(np.abs(tau_opt) <= tau * (1 + 1e-12))
    np.testing.assert_allclose(res.force / res.magnitude, d / np.linalg.norm(d), atol=1e-12)


def test_two_sided(rng):
    J, tau, bias = random_problem(rng, 3, 7, bias_frac=0.8)
    d = rng.normal(size=3)
    a_pos = max_force_along(J, tau, d, bias).magnitude
    a_neg = max_force_along(J, tau, -d, bias).magnitude
    res = max_force_along(J, tau, d, bias, two_sided=True)
    assert res.magnitude == pytest.approx(max(a_pos, a_neg))
    sign = 1.0 if a_pos >= a_neg else -1.0
    np.testing.assert_allclose(res.force, sign * res.magnitude * d / np.linalg.norm(d))


def test_batch_matches_scalar(rng):
    N, m, n = 200, 3, 7
    J = rng.normal(size=(N, m, n))
    tau = rng.uniform(1, 3, size=n)
    bias = rng.uniform(-0.5, 0.5, size=(N, n))
    d = rng.normal(size=(N, m))
    mag, joint = max_force_along_batch(J, tau, d, bias)
    for k in range(0, N, 17):
        r = max_force_along(J[k], tau, d[k], bias[k])
        assert mag[k] == pytest.approx(r.magnitude, rel=1e-12)
        assert joint[k] == r.limiting_joint
    mag1, _ = max_force_along_batch(J, tau, d[0])
    assert mag1[3] == pytest.approx(max_force_along(J[3], tau, d[0]).magnitude, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.sampled_from([2, 3, 6]))
def test_box_is_largest_inside_polytope(seed, m):
    rng = np.random.default_rng(seed)
    J, tau, bias = random_problem(rng, m, m + 2)
    w = rng.uniform(0.5, 2.0, size=m)
    box = max_box(J, tau, bias, weights=w)
    np.testing.assert_allclose(box.half_widths, box.scale * w)
    P = force_polytope(J, tau, bias)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * m)).reshape(m, -1).T * box.half_widths
    assert all(P.contains(c, tol=1e-9) for c in corners)
    # 0.1 % larger is outside at some corner
    assert not all(P.contains(1.001 * c, tol=1e-9) for c in corners)


def test_from_robot_uses_dynamics_bias():
    r = load("iiwa14")
    q = r.q_home
    dq = np.full(7, 0.2)
    ddq = np.full(7, 0.5)
    res = capability_from_robot(r, q, dq, ddq, [0, 0, -1])
    J = r.task_jacobian(q)
    ref = max_force_along(J, r.tau_max, [0, 0, -1], r.bias_torque(q, dq, ddq))
    assert res.magnitude == pytest.approx(ref.magnitude)
    static = capability_from_robot(r, q, 0 * dq, 0 * ddq, [0, 0, -1])
    assert static.magnitude != pytest.approx(res.magnitude)


def test_bad_inputs(rng):
    J, tau, bias = random_problem(rng, 3, 7)
    with pytest.raises(InvalidInputError, match="direction"):
        max_force_along(J, tau, np.zeros(3))
    with pytest.raises(InvalidInputError, match="direction"):
        max_force_along(J, tau, [1.0, np.inf, 0])
    with pytest.raises(InvalidInputError, match="direction"):
        max_force_along(J, tau, [1.0, 0])
    with pytest.raises(InvalidInputError, match="tau_max"):
        max_force_along(J, np.zeros(7), [1, 0, 0])
    with pytest.raises(InfeasibleError, match="bias"):
        max_force_along(J, tau, [1, 0, 0], bias=2 * tau)
    with pytest.raises(InfeasibleError, match="bias"):
        max_box(J, tau, bias=2 * tau)
    Jr = np.zeros((3, 7))
    Jr[0, 0] = 1.0
    with pytest.raises(UnboundedError):
        max_force_along(Jr, tau, [0, 1, 0])
    # rank-deficient but bounded along this direction
    assert max_force_along(Jr, tau, [1, 0, 0]).magnitude == pytest.approx(tau[0])
    with pytest.raises(UnknownNameError, match="backend"):
        max_force_along(J, tau, [1, 0, 0], backend="nope")
    with pytest.raises(UnknownNameError, match="solver"):
        max_force_along(J, tau, [1, 0, 0], solver="nope")
    with pytest.raises(InvalidInputError, match="direction"):
        max_force_along_batch(np.stack([J, J]), tau, np.zeros(3))
    with pytest.raises(InfeasibleError):
        max_force_along_batch(np.stack([J, J]), tau, [1, 0, 0], bias=np.stack([bias, 2 * tau]))


def test_fast_problem_equals_general_path():
    """The float64 fast path of directional_problem gives the general path's problem exactly, and
    accepts nothing the general path refuses (bias at a limit, zero gains, NaN: general path)."""
    from da3c_opt.capability import problem as pr

    rng = np.random.default_rng(5)
    accepted = 0
    for _ in range(400):
        m, n = int(rng.integers(1, 7)), int(rng.integers(1, 9))
        J = rng.normal(size=(m, n)) * 10.0 ** rng.integers(-8, 8)
        tau = rng.uniform(0.1, 3.0, n)
        b = rng.uniform(-1.1, 1.1, n) * tau
        d = rng.normal(size=m)
        fast = pr._fast_problem(J, tau, d, b, None)
        try:
            ref = pr.directional_problem(J, tau.tolist(), d.tolist(), b.tolist())
        except Exception:
            assert fast is None
            continue
        if fast is None:
            continue
        accepted += 1
        for a in ("d_list", "g_list", "lo_list", "hi_list", "bias_list"):
            assert getattr(fast, a) == getattr(ref, a)
    assert accepted > 50
