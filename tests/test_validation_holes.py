"""Inputs at the edges of the capability calls: huge directions, real booleans, non-numeric
arrays, tiny but full-rank Jacobians, tiny limits and huge integers in problem files."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.capability import max_force_along
from da3c_opt.errors import InvalidInputError
from da3c_opt.geometry.polytopes import force_polytope

J = np.array([[1.0, 0.5, 0.2], [0.1, 1.0, 0.3]])
T = np.ones(3)


def test_huge_direction_is_a_valid_direction():
    ref = max_force_along(J, T, [1.0, 1.0]).magnitude
    assert max_force_along(J, T, [1e200, 1e200]).magnitude == pytest.approx(ref, rel=1e-14)
    assert max_force_along(J, T, [1e308, 1e308]).magnitude == pytest.approx(ref, rel=1e-14)


@pytest.mark.parametrize("flag", [1, 0, "no", None, 2.0])
def test_two_sided_must_be_a_real_boolean(flag):
    with pytest.raises(InvalidInputError) as info:
        max_force_along(J, T, [1.0, 1.0], two_sided=flag)
    assert info.value.argument == "two_sided"


@pytest.mark.parametrize(
    "tau",
    [np.array([True, True, True]), np.array([1, 1, 1], dtype="timedelta64[s]")],
    ids=["bool", "timedelta"],
)
def test_boolean_and_time_arrays_are_not_numbers(tau):
    with pytest.raises(InvalidInputError) as info:
        max_force_along(J, tau, [1.0, 1.0])
    assert info.value.argument == "tau_max"


def test_tiny_full_rank_jacobian_has_a_bounded_polytope():
    Jd = 1e-12 * np.array([[1.0, 0.0], [0.0, 0.5]])
    V = force_polytope(Jd, np.ones(2)).vertices
    # Jᵀ F within ±1 per joint: the box |F_x| <= 1e12, |F_y| <= 2e12
    np.testing.assert_allclose(np.sort(np.abs(V[:, 0])), 1e12, rtol=1e-12)
    np.testing.assert_allclose(np.sort(np.abs(V[:, 1])), 2e12, rtol=1e-12)


@pytest.mark.parametrize("scale", [1e-100, 1e-20])
def test_polytope_vertices_scale_with_the_limits(scale):
    ref = force_polytope(J, T).vertices
    got = force_polytope(J, T * scale).vertices
    assert got.shape == ref.shape
    np.testing.assert_allclose(np.sort(got, axis=0) / scale, np.sort(ref, axis=0), rtol=1e-12)


def test_huge_integer_in_a_problem_file_is_a_scenario_error(tmp_path):
    from pathlib import Path

    from da3c_opt.errors import Da3cError
    from da3c_opt.problems import load

    src = Path(__file__).resolve().parents[1] / "problems" / "planar4_a.toml"
    text = src.read_text().replace("q = [0.9,", f"q = [{'9' * 400},")
    p = tmp_path / "big.toml"
    p.write_text(text)
    with pytest.raises(Da3cError):
        load(p).build()
