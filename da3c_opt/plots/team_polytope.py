"""Figure of the team wrench polytope W = ⊕_k G_k P_k with each robot's share.

Planar teams are drawn in (fx, fy, mz); spatial teams in the force axes (fx, fy, fz), as the
projection of W (the hull of its projected vertices: every force the team can make with some
moment). Each robot's image G_k P_k is drawn as its own outline, the team's directional maximum
as an arrow, and the robots' shares G_k F_k as a chain of arrows tip to tail.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError
from da3c_opt.plots.polytope import _ordered_faces

_ROBOT_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02")
_TEAM_FACE = "#9ecae1"
_TEAM_EDGE = "#08519c"
_ARROW = "#cb181d"


def _draw_set(ax: Any, V: np.ndarray, colour: str, label: str) -> None:
    """Outline of a 3-D point set's hull (a polygon when it is planar, a wireframe otherwise)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from da3c_opt.geometry.polytope_ops import hull

    H = hull(V)
    if H.rank == 3:
        segs = [np.vstack([f, f[:1]]) for f in _ordered_faces(H.vertices)]
    elif H.rank == 2:
        c = H.vertices.mean(axis=0)
        _, _, vt = np.linalg.svd(H.vertices - c)
        ang = np.arctan2((H.vertices - c) @ vt[1], (H.vertices - c) @ vt[0])
        P = H.vertices[np.argsort(ang)]
        segs = [np.vstack([P, P[:1]])]
    else:
        segs = [H.vertices]
    ax.add_collection3d(Line3DCollection(segs, colors=colour, linewidths=1.3, label=label))


def plot_team_polytope(
    members: Any,
    direction: Any = None,
    *,
    planar: bool = True,
    names: list[str] | None = None,
    ax: Any = None,
    section: bool = True,
    view: tuple[float, float] = (28.0, -52.0),
    title: str | None = None,
    path: str | Path | None = None,
    dpi: int = 150,
) -> tuple[Any, Any]:
    """Draw W, each robot's image and (with ``direction``) the team maximum and the shares.

    Args:
        members: (force polytope, G_k) pairs (:func:`~da3c_opt.capability.team.team_members`).
        direction: (d,) object-wrench direction, or ``None``.
        planar: d = 3 (fx, fy, mz) or spatial d = 6 (drawn in fx, fy, fz).
        names: one label per robot (default "robot 1", ...).
        ax: a 3-D matplotlib axis to draw into (default: a new figure).
        section: planar teams drawn in a new figure: a second panel with the (fx, fy) section
            at zero moment, the team maximum and the shares (tip to tail).
        view: (elevation, azimuth) [deg].
        title, path (PNG, parent must exist), dpi.

    Returns:
        (figure, :class:`~da3c_opt.capability.team.TeamCapabilityResult` or ``None``).
    """
    import matplotlib

    if path is not None and ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from da3c_opt.capability.team import team_max_wrench_along, team_wrench_polytope

    T = team_wrench_polytope(members)
    idx = [0, 1, 2]  # planar (fx, fy, mz); spatial: the force axes (fx, fy, fz)
    if T.polytope.dim != (3 if planar else 6):
        raise InvalidInputError("planar", f"{'3' if planar else '6'}-D object wrenches", planar)
    labels = ["$f_x$ [N]", "$f_y$ [N]", "$m_z$ [N m]" if planar else "$f_z$ [N]"]
    names = names or [f"robot {k + 1}" for k in range(len(T.images))]
    ax2 = None
    if ax is None:
        two = section and planar
        fig = plt.figure(figsize=(12.0, 4.8) if two else (7.5, 5.6))
        gs = fig.add_gridspec(1, 2, width_ratios=(1.25, 1.0), wspace=0.3) if two else None
        ax = fig.add_subplot(gs[0] if gs is not None else 111, projection="3d")
        if gs is not None:
            ax2 = fig.add_subplot(gs[1])
    else:
        fig = ax.figure
    ax.computed_zorder = False
    V = T.vertices[:, idx]
    ax.add_collection3d(
        Poly3DCollection(
            _ordered_faces(V),  # spatial: the hull of the projected vertices
            facecolor=_TEAM_FACE,
            edgecolor=_TEAM_EDGE,
            linewidths=0.35,
            alpha=0.15,
        )
    )
    for k, img in enumerate(T.images):
        _draw_set(ax, img.vertices[:, idx], _ROBOT_COLOURS[k % 6], f"{names[k]}: $G_k P_k$")
    res = None
    if direction is not None:
        res = team_max_wrench_along(members, direction)
        w = res.wrench[idx]
        ax.quiver(0, 0, 0, *w, color=_ARROW, lw=2.4, arrow_length_ratio=0.1)
        ax.scatter(
            *w,
            color=_ARROW,
            s=30,
            depthshade=False,
            label=f"team max along $d$: {res.magnitude:.3g}",
        )
        tail = np.zeros(3)
        for k, s in enumerate(res.shares):
            sk = s[idx]
            ax.quiver(
                *tail,
                *sk,
                color=_ROBOT_COLOURS[k % 6],
                lw=1.6,
                arrow_length_ratio=0.15,
                linestyle="--",
            )
            tail = tail + sk
    span = np.ptp(V, axis=0)
    c = 0.5 * (V.max(axis=0) + V.min(axis=0))
    half = 0.55 * np.maximum(span, 0.25 * span.max())
    ax.set_xlim(c[0] - half[0], c[0] + half[0])
    ax.set_ylim(c[1] - half[1], c[1] + half[1])
    ax.set_zlim(c[2] - half[2], c[2] + half[2])
    ax.set_box_aspect(tuple(half / half.max()))
    for setter, lab in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), labels, strict=True):
        setter(lab)
    ax.view_init(elev=view[0], azim=view[1])
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    ax.xaxis.labelpad = ax.yaxis.labelpad = 8
    if title is not None:
        ax.set_title(title, fontsize=10)
    if ax2 is not None:
        _draw_section(ax2, T.polytope, res, names)
    if path is not None:
        out = Path(path)
        if not out.parent.exists():
            raise InvalidInputError("path", f"a file in an existing directory, got {str(out)!r}")
        fig.savefig(out, dpi=dpi, bbox_inches="tight")
    return fig, res


def _draw_section(ax: Any, W: Any, res: Any, names: list[str]) -> None:
    """(fx, fy) section of W at zero moment, with the team maximum and the shares if mz = 0."""
    from da3c_opt.geometry.polytope_ops import section

    S = section(W, (0, 1))
    c = S.vertices.mean(axis=0)
    P = S.vertices[np.argsort(np.arctan2(*(S.vertices - c).T[::-1]))]
    P = np.vstack([P, P[:1]])
    ax.fill(P[:, 0], P[:, 1], color=_TEAM_FACE, alpha=0.5)
    ax.plot(P[:, 0], P[:, 1], color=_TEAM_EDGE, lw=1.4, label="team set at $m_z = 0$")
    if res is not None:
        tail = np.zeros(2)
        for k, s in enumerate(res.shares):
            ax.annotate(
                "",
                xy=tail + s[:2],
                xytext=tail,
                arrowprops={"arrowstyle": "-|>", "color": _ROBOT_COLOURS[k % 6], "lw": 1.6},
            )
            ax.plot([], [], color=_ROBOT_COLOURS[k % 6], label=f"{names[k]}: $G_k F_k$")
            tail = tail + s[:2]
        w = res.wrench[:2]
        ax.plot(
            [w[0]],
            [w[1]],
            "o",
            color=_ARROW,
            mec="white",
            ms=7,
            label=f"team max ($m_z$ = {res.wrench[2]:.2g})",
        )
    ax.plot([0.0], [0.0], "+", color="k", ms=9)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_xlabel("$f_x$ [N]")
    ax.set_ylabel("$f_y$ [N]")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2, fontsize=8, frameon=False)


__all__ = ["plot_team_polytope"]
