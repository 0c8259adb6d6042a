"""Paper-figure options of plot_force_polytope: ax, view, ellipsoid style, 2-D section."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from da3c_opt.capability import max_force_along  # noqa: E402
from da3c_opt.errors import InvalidInputError  # noqa: E402
from da3c_opt.geometry import force_polytope  # noqa: E402
from da3c_opt.plots.polytope import plot_force_polytope  # noqa: E402
from da3c_opt.robots import load  # noqa: E402


@pytest.fixture(scope="module")
def iiwa():
    r = load("iiwa14")
    q = r.q_home
    return r.task_jacobian(q), r.tau_max, r.gravity_torque(q)


def test_draws_into_given_axes_with_view(iiwa) -> None:
    J, tau, b = iiwa
    fig = plt.figure()
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    f2, info = plot_force_polytope(J, tau, b, [0, 0, -1], ax=ax, view=(10.0, 30.0))
    assert f2 is fig and info.dim == 3
    assert ax.elev == 10.0 and ax.azim == 30.0
    assert ax.get_title() == ""  # no title unless asked
    plt.close(fig)


def test_section_is_the_two_row_force_polytope(iiwa) -> None:
    J, tau, b = iiwa
    fig, info = plot_force_polytope(J, tau, b, [1.0, 0.0, 0.5], section=(0, 2))
    assert info.dim == 2 and info.sliced and info.rows == (0, 2)
    ref = max_force_along(J[[0, 2]], tau, [1.0, 0.5], b)
    assert np.allclose(info.max_force, ref.force)
    assert info.n_vertices == force_polytope(J[[0, 2]], tau, b).vertices.shape[0]
    plt.close(fig)


@pytest.mark.parametrize("style", ["wireframe", "translucent", "none"])
def test_ellipsoid_styles(iiwa, style: str) -> None:
    J, tau, b = iiwa
    fig, _ = plot_force_polytope(J, tau, b, [0, 0, -1], ellipsoid=style)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert ("WFME" in labels) == (style != "none")
    plt.close(fig)


def test_bad_figure_options(iiwa) -> None:
    J, tau, b = iiwa
    with pytest.raises(InvalidInputError, match="ellipsoid"):
        plot_force_polytope(J, tau, b, ellipsoid="solid")
    with pytest.raises(InvalidInputError, match="section"):
        plot_force_polytope(J, tau, b, section=(0, 0))
    fig, ax = plt.subplots()
    with pytest.raises(InvalidInputError, match="ax"):
        plot_force_polytope(J, tau, b, ax=ax)
    plt.close(fig)
