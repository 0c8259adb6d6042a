"""Figure of a force polytope, its WFME and the directional maximum (like the paper's Fig. 3).

Drawn in task space (2-D polygon or 3-D hull faces):

- the force polytope with the dynamics bias, ``|H q̈ + C + G + Jᵀ F| <= tau_max``
  (``eqn:dynamics_constraint``), filled;
- the bias-free polytope ``|Jᵀ F| <= tau_max`` (``eqn:torque_limit``), dashed, when the bias is
  not zero;
- the WFME ``Fᵀ J W² Jᵀ F <= 1`` (bias-free, as in the paper; inscribed in the bias-free
  polytope);
- the task direction d (dashed line) and the directional maximum α* d of ``eq:maximum_force``
  (arrow), from the closed form.

Problems with more than three task rows (6-D wrenches) are drawn as the slice of the polytope
at zero for the remaining rows (e.g. the pure-force slice, zero moment, of a wrench polytope):
the first three rows of J, the same bias, and the maximum *pure* force along the first three
components of the direction. The figure's title says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_direction, as_vector
from da3c_opt.errors import InvalidInputError
from da3c_opt.geometry.ellipsoids import wfme
from da3c_opt.geometry.polytopes import check_jacobian, force_polytope

_ROW_LABELS = (
    r"$F_x$ [N]",
    r"$F_y$ [N]",
    r"$F_z$ [N]",
    r"$M_x$ [N·m]",
    r"$M_y$ [N·m]",
    r"$M_z$ [N·m]",
)

_POLY_FACE = "#9ecae1"
_POLY_EDGE = "#08519c"
_FREE_EDGE = "#636363"
_WFME = "#fd8d3c"
_ARROW = "#cb181d"
_DIR = "#252525"


@dataclass(frozen=True)
class PolytopePlot:
    """What :func:`plot_force_polytope` drew.

    Attributes:
        path: the PNG written (``None`` when only a figure was returned).
        dim: dimension of the drawing (2 or 3).
        sliced: whether a higher-dimensional polytope was sliced to its first three rows.
        rows: task rows drawn (indices into x, y, z, rx, ry, rz).
        n_vertices: vertices of the drawn (biased) polytope.
        max_force: (dim,) the directional maximum drawn [N].
        magnitude: its magnitude [N].
        wfme_axes: (dim,) semi-axes of the drawn WFME [N].
    """

    path: Path | None
    dim: int
    sliced: bool
    rows: tuple[int, ...]
    n_vertices: int
    max_force: FloatArray
    magnitude: float
    wfme_axes: FloatArray


def _ordered_faces(V: FloatArray) -> list[FloatArray]:
    """Facets of the 3-D hull of V, coplanar triangles merged, vertices in cyclic order."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(V)
    scale = max(1.0, float(np.max(np.abs(V))))
    groups: dict[tuple[float, ...], set[int]] = {}
    for simplex, eq in zip(hull.simplices, hull.equations, strict=True):
        key = tuple(np.round(np.concatenate([eq[:3], [eq[3] / scale]]), 6))
        groups.setdefault(key, set()).update(int(i) for i in simplex)
    faces = []
    for key, idx in groups.items():
        P = V[sorted(idx)]
        c = P.mean(axis=0)
        n = np.asarray(key[:3])
        u = P[0] - c
        u = u - (u @ n) * n
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        ang = np.arctan2((P - c) @ w, (P - c) @ u)
        faces.append(P[np.argsort(ang)])
    return faces


def _polygon(V: FloatArray) -> FloatArray:
    """Vertices of a 2-D convex polygon in counter-clockwise order, closed (first repeated)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(V)
    P = V[hull.vertices]
    return np.vstack([P, P[:1]])


def plot_force_polytope(
    J: Any,
    tau_max: Any,
    bias: Any = None,
    direction: Any = None,
    *,
    rows: tuple[int, ...] | None = None,
    two_sided: bool = False,
    title: str | None = None,
    path: str | Path | None = None,
    dpi: int = 150,
) -> tuple[Any, PolytopePlot]:
    """Draw the force polytope, the WFME, the direction and the directional maximum.

    Args:
        J: (m, n) task Jacobian, m in 2..6 (m > 3 is sliced to its first three rows).
        tau_max: (n,) torque limits [N·m].
        bias: (n,) dynamics bias H q̈ + C q̇ + G [N·m] (default 0).
        direction: (m,) task direction (default: none drawn, no maximum).
        rows: task-row indices of J's rows, for axis labels (default 0, 1, ...).
        two_sided: draw the two-sided maximum (``eq:maximum_force`` with α of either sign).
        title: figure title.
        path: write the figure there as PNG (the parent directory must exist).
        dpi: resolution of the PNG.

    Returns:
        (the matplotlib Figure, :class:`PolytopePlot`).

    Raises:
        InvalidInputError: m = 1, a direction with no component in the drawn rows, bad inputs;
        UnboundedError / InfeasibleError: as :func:`force_polytope`.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from da3c_opt.capability.api import max_force_along

    Jm = check_jacobian(J)
    m, n = Jm.shape
    if m < 2:
        raise InvalidInputError("J", f"at least 2 task rows to draw a polytope, got {m}", None)
    row_ids = tuple(range(m)) if rows is None else tuple(int(r) for r in rows)
    if len(row_ids) != m:
        raise InvalidInputError("rows", f"{m} row indices (one per row of J)", rows)
    sliced = m > 3
    dim = min(m, 3)
    Jd = Jm[:dim]
    row_ids = row_ids[:dim]
    d = None
    if direction is not None:
        dfull = as_vector(direction, "direction", m)
        if not np.any(dfull[:dim]):
            raise InvalidInputError(
                "direction",
                f"a direction with a non-zero component in the drawn rows {list(row_ids)} "
                "(the slice plot draws the pure-force part)",
                direction,
            )
        d = as_direction(dfull[:dim], "direction")
    poly = force_polytope(Jd, tau_max, bias)
    V = poly.vertices
    free = force_polytope(Jd, tau_max)
    biased = bool(np.any(poly.bias != 0.0))
    ell = wfme(Jd, tau_max)
    fmax = np.zeros(dim)
    mag = 0.0
    if d is not None:
        res = max_force_along(Jd, tau_max, d, poly.bias, two_sided=two_sided)
        fmax = np.asarray(res.force, dtype=float)
        mag = float(res.magnitude)
    labels = [_ROW_LABELS[r] if 0 <= r < 6 else f"row {r}" for r in row_ids]

    if dim == 2:
        fig, ax = plt.subplots(figsize=(6.0, 5.4))
        if biased:
            Pf = _polygon(free.vertices)
            ax.plot(
                Pf[:, 0], Pf[:, 1], "--", color=_FREE_EDGE, lw=1.2, label="force polytope, no bias"
            )
        P = _polygon(V)
        ax.fill(P[:, 0], P[:, 1], color=_POLY_FACE, alpha=0.55, zorder=1)
        ax.plot(
            P[:, 0],
            P[:, 1],
            "-",
            color=_POLY_EDGE,
            lw=1.8,
            zorder=2,
            label="force polytope" + (" (with bias)" if biased else ""),
        )
        ax.plot(V[:, 0], V[:, 1], "o", color=_POLY_EDGE, ms=4, zorder=3)
        E = ell.boundary(200)
        ax.fill(E[:, 0], E[:, 1], color=_WFME, alpha=0.45, zorder=2)
        ax.plot(E[:, 0], E[:, 1], "-", color="#d94801", lw=1.5, zorder=3, label="WFME")
        if d is not None:
            reach = 1.15 * float(np.max(np.abs(np.vstack([V, free.vertices]) @ d)))
            lo = -reach if two_sided else 0.0
            ax.plot(
                [lo * d[0], reach * d[0]],
                [lo * d[1], reach * d[1]],
                "--",
                color=_DIR,
                lw=1.0,
                zorder=4,
                label="task direction $d$",
            )
            ax.annotate(
                "",
                xy=(fmax[0], fmax[1]),
                xytext=(0.0, 0.0),
                arrowprops={"arrowstyle": "-|>", "color": _ARROW, "lw": 2.2, "mutation_scale": 16},
                zorder=5,
            )
            ax.plot(
                [fmax[0]],
                [fmax[1]],
                "o",
                color=_ARROW,
                ms=6,
                zorder=6,
                label=rf"max force $\alpha^* d$, {mag:.4g} N",
            )
        ax.plot([0.0], [0.0], "+", color="k", ms=10, zorder=6)
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
    else:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

        fig = plt.figure(figsize=(7.0, 6.2))
        ax = fig.add_subplot(projection="3d")
        ax.computed_zorder = False  # draw in the order below: faces, WFME, then the arrow on top
        faces = _ordered_faces(V)
        ax.add_collection3d(
            Poly3DCollection(
                faces, facecolor=_POLY_FACE, edgecolor=_POLY_EDGE, linewidths=0.9, alpha=0.22
            )
        )
        pts = [V, ell.boundary(4)]
        if biased:
            ffaces = _ordered_faces(free.vertices)
            segs = [np.vstack([f, f[:1]]) for f in ffaces]
            ax.add_collection3d(
                Line3DCollection(segs, colors=_FREE_EDGE, linewidths=0.7, linestyles="dashed")
            )
            pts.append(free.vertices)
        # the WFME as a surface
        L = ell.directions * ell.axes
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
        S = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1) @ L.T
        ax.plot_surface(
            S[..., 0], S[..., 1], S[..., 2], color=_WFME, alpha=0.5, linewidth=0, shade=True
        )
        if d is not None:
            allv = np.vstack(pts)
            reach = 1.15 * float(np.max(np.abs(allv @ d)))
            lo = -reach if two_sided else 0.0
            seg = np.array([lo * d, reach * d])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "--", color=_DIR, lw=1.0)
            ax.quiver(
                0, 0, 0, fmax[0], fmax[1], fmax[2], color=_ARROW, lw=2.4, arrow_length_ratio=0.12
            )
            ax.scatter([fmax[0]], [fmax[1]], [fmax[2]], color=_ARROW, s=25, depthshade=False)
        allp = np.vstack(pts + [np.zeros((1, 3))])
        c = 0.5 * (allp.max(axis=0) + allp.min(axis=0))
        # true scale on every axis unless one range is tiny (then at least 30 % of the largest)
        span = allp.max(axis=0) - allp.min(axis=0)
        span = np.maximum(span, 0.3 * float(np.max(span)))
        half = 0.55 * span
        ax.set_xlim(c[0] - half[0], c[0] + half[0])
        ax.set_ylim(c[1] - half[1], c[1] + half[1])
        ax.set_zlim(c[2] - half[2], c[2] + half[2])
        ax.set_box_aspect(tuple(span / float(np.max(span))))
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_zlabel(labels[2])
        ax.view_init(elev=22, azim=-58)
        from matplotlib.ticker import MaxNLocator

        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(5))
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles: list[Any] = [
            Patch(
                facecolor=_POLY_FACE,
                edgecolor=_POLY_EDGE,
                label="force polytope" + (" (with bias)" if biased else ""),
            ),
            Patch(facecolor=_WFME, edgecolor="#d94801", label="WFME"),
        ]
        if biased:
            handles.insert(
                1, Line2D([], [], ls="--", color=_FREE_EDGE, label="force polytope, no bias")
            )
        if d is not None:
            handles.append(Line2D([], [], ls="--", color=_DIR, label="task direction $d$"))
            handles.append(
                Line2D(
                    [],
                    [],
                    color=_ARROW,
                    lw=2.4,
                    marker="o",
                    label=rf"max force $\alpha^* d$, {mag:.4g} N",
                )
            )
        ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
    if title is None:
        title = "Force polytope and WFME"
    if sliced:
        title += f"\n(slice at zero of rows {list(range(3, m))}: pure-force part)"
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out: Path | None = None
    if path is not None:
        out = Path(path)
        if not out.parent.exists():
            raise InvalidInputError("path", f"a file in an existing directory, got {str(out)!r}")
        fig.savefig(out, dpi=dpi)
    return fig, PolytopePlot(
        path=out,
        dim=dim,
        sliced=sliced,
        rows=row_ids,
        n_vertices=int(V.shape[0]),
        max_force=fmax,
        magnitude=mag,
        wfme_axes=np.asarray(ell.axes, dtype=float),
    )


def plot_problem(problem: Any, path: str | Path | None = None, dpi: int = 150) -> PolytopePlot:
    """Draw a :class:`~da3c_opt.problems.CapabilityProblem` (or a path / built-in name).

    The figure is closed after writing; returns the :class:`PolytopePlot`.
    """
    import matplotlib.pyplot as plt

    from da3c_opt.problems import CapabilityProblem, load

    p = problem if isinstance(problem, CapabilityProblem) else load(problem)
    x = p.build()
    robot = Path(p.robot_label).name if p.urdf else p.robot_label
    title = p.name if robot == p.name else f"{p.name} (robot {robot})"
    fig, info = plot_force_polytope(
        x.J,
        x.tau_max,
        x.bias,
        x.direction,
        rows=p.task_rows(),
        two_sided=x.two_sided,
        title=title,
        path=path,
        dpi=dpi,
    )
    plt.close(fig)
    return info


__all__ = ["PolytopePlot", "plot_force_polytope", "plot_problem"]
