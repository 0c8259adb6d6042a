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


def _draw_2d(ax: Any, V: FloatArray, free: FloatArray | None, ell: Any, style: str) -> None:
    """Polygon (filled), the bias-free outline, the vertices and the WFME."""
    if free is not None:
        Pf = _polygon(free)
        ax.plot(Pf[:, 0], Pf[:, 1], "--", color=_FREE_EDGE, lw=1.2, label="force polytope, no bias")
    P = _polygon(V)
    ax.fill(P[:, 0], P[:, 1], color=_POLY_FACE, alpha=0.45, zorder=1)
    label = "force polytope" + (" (with bias)" if free is not None else "")
    ax.plot(P[:, 0], P[:, 1], "-", color=_POLY_EDGE, lw=1.8, zorder=2, label=label)
    ax.plot(V[:, 0], V[:, 1], "o", color=_POLY_EDGE, ms=3.5, zorder=3)
    if style != "none":
        E = ell.boundary(200)
        if style == "translucent":
            ax.fill(E[:, 0], E[:, 1], color=_WFME, alpha=0.2, zorder=2)
        ax.plot(E[:, 0], E[:, 1], "-", color="#d94801", lw=1.4, zorder=3, label="WFME")


def _draw_3d(ax: Any, V: FloatArray, free: FloatArray | None, ell: Any, style: str) -> None:
    """Hull faces (translucent), the bias-free wireframe and the WFME (wireframe by default)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    ax.computed_zorder = False  # draw in this order: faces, WFME, then the arrow on top
    ax.add_collection3d(
        Poly3DCollection(
            _ordered_faces(V),
            facecolor=_POLY_FACE,
            edgecolor=_POLY_EDGE,
            linewidths=0.9,
            alpha=0.18,
        )
    )
    if free is not None:
        segs = [np.vstack([f, f[:1]]) for f in _ordered_faces(free)]
        ax.add_collection3d(
            Line3DCollection(segs, colors=_FREE_EDGE, linewidths=0.7, linestyles="dashed")
        )
    if style == "none":
        return
    L = ell.directions * ell.axes
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    S = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1) @ L.T
    if style == "wireframe":  # hides nothing behind it
        ax.plot_wireframe(S[..., 0], S[..., 1], S[..., 2], color="#d94801", lw=0.4, alpha=0.7)
    else:
        ax.plot_surface(S[..., 0], S[..., 1], S[..., 2], color=_WFME, alpha=0.2, linewidth=0)


def _draw_direction(ax: Any, d: Any, fmax: FloatArray, mag: float, reach: float, lo: float) -> None:
    """The task direction (dashed), the arrow to α* d and its hit point, drawn last."""
    dim = fmax.shape[0]
    seg = np.array([lo * d, reach * d])
    label = rf"max force $\alpha^* d$, {mag:.4g} N"
    if dim == 2:
        ax.plot(
            seg[:, 0], seg[:, 1], "--", color=_DIR, lw=1.0, zorder=4, label="task direction $d$"
        )
        ax.annotate(
            "",
            xy=(fmax[0], fmax[1]),
            xytext=(0.0, 0.0),
            arrowprops={"arrowstyle": "-|>", "color": _ARROW, "lw": 2.2, "mutation_scale": 16},
            zorder=5,
        )
        ax.plot([fmax[0]], [fmax[1]], "o", color=_ARROW, mec="white", ms=7, zorder=6, label=label)
        return
    ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "--", color=_DIR, lw=1.0)
    ax.quiver(0, 0, 0, *fmax, color=_ARROW, lw=2.4, arrow_length_ratio=0.12)
    ax.scatter(*fmax, color=_ARROW, edgecolors="white", s=45, depthshade=False)


def _limits_3d(ax: Any, pts: FloatArray) -> None:
    """Tight limits around pts, true scale unless a range is tiny (then 30 % of the largest)."""
    c = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    span = pts.max(axis=0) - pts.min(axis=0)
    span = np.maximum(span, 0.3 * float(np.max(span)))
    half = 0.52 * span
    ax.set_xlim(c[0] - half[0], c[0] + half[0])
    ax.set_ylim(c[1] - half[1], c[1] + half[1])
    ax.set_zlim(c[2] - half[2], c[2] + half[2])
    ax.set_box_aspect(tuple(span / float(np.max(span))))


def _legend_3d(ax: Any, biased: bool, style: str, d: Any, mag: float) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    label = "force polytope" + (" (with bias)" if biased else "")
    handles: list[Any] = [Patch(facecolor=_POLY_FACE, edgecolor=_POLY_EDGE, label=label)]
    if biased:
        handles.append(Line2D([], [], ls="--", color=_FREE_EDGE, label="force polytope, no bias"))
    if style != "none":
        handles.append(Line2D([], [], color="#d94801", lw=1.0, label="WFME"))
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
    ax: Any = None,
    view: tuple[float, float] | None = None,
    ellipsoid: str = "wireframe",
    section: tuple[int, int] | None = None,
    tau_min: Any = None,
) -> tuple[Any, PolytopePlot]:
    """Draw the force polytope, the WFME, the direction and the directional maximum.

    Args:
        J: (m, n) task Jacobian, m in 2..6 (m > 3 is sliced to its first three rows).
        tau_max: (n,) torque limits [N·m]; tau_min: (n,) lower limits (default −tau_max).
        bias: (n,) dynamics bias H q̈ + C q̇ + G [N·m] (default 0).
        direction: (m,) task direction (default: none drawn, no maximum).
        rows: task-row indices of J's rows, for axis labels (default 0, 1, ...).
        two_sided: draw the two-sided maximum (``eq:maximum_force`` with α of either sign).
        title: axis title (default none: captions belong to the paper).
        path: write the figure there as PNG (the parent directory must exist).
        dpi: resolution of the PNG.
        ax: a matplotlib axis to draw into (2-D, or 3-D with ``projection="3d"``).
        view: (elevation, azimuth) [deg] of a 3-D drawing (default (22, −58)).
        ellipsoid: ``"wireframe"`` (default), ``"translucent"`` or ``"none"``.
        section: two positions (i, j) of J's rows: the 2-D section of the polytope at zero of
            the other rows (the force polytope of those two rows), drawn flat.

    Returns:
        (the matplotlib Figure, :class:`PolytopePlot`).

    Raises:
        InvalidInputError: m = 1, a direction with no component in the drawn rows, bad inputs;
        UnboundedError / InfeasibleError: as :func:`force_polytope`.
    """
    import matplotlib

    if path is not None and ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from da3c_opt.capability.api import max_force_along

    if ellipsoid not in ("wireframe", "translucent", "none"):
        raise InvalidInputError("ellipsoid", "'wireframe', 'translucent' or 'none'", ellipsoid)
    Jm = check_jacobian(J)
    m, n = Jm.shape
    if m < 2:
        raise InvalidInputError("J", f"at least 2 task rows to draw a polytope, got {m}", None)
    row_ids = tuple(range(m)) if rows is None else tuple(int(r) for r in rows)
    if len(row_ids) != m:
        raise InvalidInputError("rows", f"{m} row indices (one per row of J)", rows)
    if section is not None:
        sel = [int(i) for i in section]
        if len(sel) != 2 or len(set(sel)) != 2 or not all(0 <= i < m for i in sel):
            raise InvalidInputError("section", f"two distinct row positions in 0..{m - 1}", section)
    else:
        sel = list(range(min(m, 3)))
    sliced = len(sel) < m
    dim = len(sel)
    Jd = Jm[sel]
    row_ids = tuple(row_ids[i] for i in sel)
    d = None
    if direction is not None:
        dfull = as_vector(direction, "direction", m)
        if not np.any(dfull[sel]):
            raise InvalidInputError(
                "direction",
                f"a direction with a non-zero component in the drawn rows {list(row_ids)} "
                "(the section plot draws that part)",
                direction,
            )
        d = as_direction(dfull[sel], "direction")
    poly = force_polytope(Jd, tau_max, bias, tau_min)
    V = poly.vertices
    biased = bool(np.any(poly.bias != 0.0)) or tau_min is not None
    free = force_polytope(Jd, tau_max).vertices if biased else None
    ell = wfme(Jd, tau_max)
    fmax = np.zeros(dim)
    mag = 0.0
    if d is not None:
        res = max_force_along(Jd, tau_max, d, poly.bias, two_sided=two_sided, tau_min=tau_min)
        fmax = np.asarray(res.force, dtype=float)
        mag = float(res.magnitude)
    labels = [_ROW_LABELS[r] if 0 <= r < 6 else f"row {r}" for r in row_ids]
    if ax is None:
        fig = plt.figure(figsize=(6.0, 5.4) if dim == 2 else (7.0, 6.2))
        ax = fig.add_subplot(projection="3d") if dim == 3 else fig.add_subplot()
    else:
        fig = ax.figure
        if (getattr(ax, "name", "") == "3d") != (dim == 3):
            raise InvalidInputError("ax", f"a {'3-D' if dim == 3 else '2-D'} axis for {dim}-D", ax)
    allv = np.vstack([V] + ([free] if free is not None else []) + [ell.boundary(4)])
    if dim == 2:
        _draw_2d(ax, V, free, ell, ellipsoid)
    else:
        _draw_3d(ax, V, free, ell, ellipsoid)
    if d is not None:
        reach = 1.12 * float(np.max(np.abs(allv @ d)))
        _draw_direction(ax, d, fmax, mag, reach, -reach if two_sided else 0.0)
    if dim == 2:
        ax.plot([0.0], [0.0], "+", color="k", ms=10, zorder=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
    else:
        from matplotlib.ticker import MaxNLocator

        _limits_3d(ax, np.vstack([allv, np.zeros((1, 3))]))
        for setter, lab in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), labels, strict=True):
            setter(lab)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(5))
        ax.view_init(*(view or (22.0, -58.0)))
        _legend_3d(ax, biased, ellipsoid, d, mag)
    if title is not None:
        ax.set_title(title, fontsize=10)
    out: Path | None = None
    if path is not None:
        out = Path(path)
        if not out.parent.exists():
            raise InvalidInputError("path", f"a file in an existing directory, got {str(out)!r}")
        fig.savefig(out, dpi=dpi, bbox_inches="tight")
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
    fig, info = plot_force_polytope(
        x.J,
        x.tau_max,
        x.bias,
        x.direction,
        rows=p.task_rows(),
        two_sided=x.two_sided,
        title=p.name,
        path=path,
        dpi=dpi,
        tau_min=x.tau_min,
    )
    plt.close(fig)
    return info


__all__ = ["PolytopePlot", "plot_force_polytope", "plot_problem"]
