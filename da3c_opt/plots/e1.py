"""Figures of experiment E1 (like the paper's Fig. 7): arms, WFMEs, force polytopes, the nominal
task ellipsoid and the directional-capability arrow, without / with the optimisation; and the time
series of capability and ellipsoid distance. matplotlib is imported inside the functions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.capability import max_force_along
from da3c_opt.experiments.e1 import ArmRun, E1Result, object_motion
from da3c_opt.geometry.ellipsoids import ellipsoid_from_matrix, wfme_matrix
from da3c_opt.geometry.polytopes import force_polytope
from da3c_opt.geometry.task_ellipsoid import nominal_task_ellipsoid
from da3c_opt.manipulability.tracking import scale_target
from da3c_opt.robots import RobotModel, load

FORCE_SCALE = 0.03  # [m/N] drawing scale of forces (ellipses, polytopes, arrows)
COLOURS = {"A": "tab:blue", "B": "tab:green", "C": "tab:purple"}


def _joint_points(robot: RobotModel, base: FloatArray, q: FloatArray) -> FloatArray:
    """(n + 2, 2) base, joint and end-effector positions [m] (planar chain)."""
    import pinocchio as pin

    pin.framesForwardKinematics(robot.model, robot._data, q)
    pts = [base + np.asarray(robot._data.oMi[j].translation)[:2] for j in range(1, robot.n + 1)]
    return np.vstack([base, *pts, base + robot.ee_position(q)[:2]])


def _ordered(vertices: FloatArray) -> FloatArray:
    c = vertices.mean(axis=0)
    ang = np.arctan2(vertices[:, 1] - c[1], vertices[:, 0] - c[0])
    v = vertices[np.argsort(ang)]
    return np.vstack([v, v[:1]])


def _draw_panel(ax: Any, result: E1Result, runs: tuple[ArmRun, ...], title: str) -> None:
    sc = result.scenario
    Mt = nominal_task_ellipsoid(sc.F_t, sc.c_f, 2)
    u = sc.F_t / np.linalg.norm(sc.F_t)
    p_end, _ = object_motion(sc, sc.duration)
    p_start, _ = object_motion(sc, 0.0)
    # object: its grasp points' hull at start (dashed) and end (filled)
    for pc, style in ((p_start, dict(ls="--", fill=False)), (p_end, dict(fill=True, alpha=0.25))):
        g = _ordered(np.array([pc + a.grasp for a in sc.arms]))
        ax.fill(g[:, 0], g[:, 1], color="0.4", lw=1.0, **style)
    ax.annotate("", xy=p_end, xytext=p_start, arrowprops=dict(arrowstyle="->", color="0.3", lw=1.0))
    for arm, run in zip(sc.arms, runs, strict=True):
        robot = load(arm.model)
        q = run.q[-1]
        col = COLOURS.get(arm.name, "k")
        pts = _joint_points(robot, arm.base, q)
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=col, lw=2.5, ms=4, label=f"robot {arm.name}")
        ax.plot(*arm.base, "s", color="k", ms=7)
        ee = pts[-1]
        J = robot.task_jacobian(q)
        M = wfme_matrix(J, robot.tau_max)
        poly = _ordered(force_polytope(J, robot.tau_max).vertices) * FORCE_SCALE + ee
        ax.fill(poly[:, 0], poly[:, 1], color=col, alpha=0.12)
        ax.plot(poly[:, 0], poly[:, 1], color=col, lw=0.8)
        wf = ellipsoid_from_matrix(M).boundary(120) * FORCE_SCALE + ee
        ax.plot(wf[:, 0], wf[:, 1], color=col, lw=1.6, ls="-")
        nt = ellipsoid_from_matrix(scale_target(Mt, M)).boundary(120) * FORCE_SCALE + ee
        ax.fill(nt[:, 0], nt[:, 1], color="gold", alpha=0.35, lw=0)
        ax.plot(nt[:, 0], nt[:, 1], color="goldenrod", lw=1.0)
        f = max_force_along(J, robot.tau_max, u).force * FORCE_SCALE
        ax.annotate(
            "", xy=ee + f, xytext=ee, arrowprops=dict(arrowstyle="-|>", color="red", lw=2.0)
        )
        ax.text(
            *(ee + f + 0.015 * u),
            f"{run.capability[-1]:.2f} N",
            color="red",
            fontsize=9,
            ha="center",
            va="center",
        )
        ax.text(*(arm.base + np.array([0.02, 0.02])), arm.name, fontsize=11, weight="bold")
    ax.set_title(title)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def e1_figure(result: E1Result, path: str | Path) -> Path:
    """Two panels (without / with optimisation) at the end of the motion; saved as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.8), sharex=True, sharey=True)
    _draw_panel(axes[0], result, result.without, "without manipulability optimisation")
    _draw_panel(axes[1], result, result.with_, "with null-space manipulability optimisation")
    handles = [
        Line2D([], [], color="0.2", lw=1.6, label="WFME"),
        Patch(color="0.5", alpha=0.25, label="force polytope"),
        Patch(color="gold", alpha=0.5, label="nominal ellipsoid (volume-scaled)"),
        Line2D([], [], color="red", lw=2, label="max force along $F_t$"),
    ]
    fig.legend(
        handles=handles, loc="lower center", ncol=4, frameon=False, bbox_to_anchor=(0.5, 0.0)
    )
    fig.suptitle(
        f"E1: object [0, 0] → [−0.1, −0.2] m, end of motion; forces drawn at "
        f"{FORCE_SCALE * 100:.0f} cm/N; $c_f$ = {result.scenario.c_f}"
    )
    fig.tight_layout(rect=(0, 0.07, 1, 0.96))
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def e1_timeseries_figure(result: E1Result, path: str | Path) -> Path:
    """Capability along F_t [N] and ellipsoid distance against time, every arm, both runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for wo, wi in zip(result.without, result.with_, strict=True):
        col = COLOURS.get(wi.name, "k")
        axes[0].plot(wo.t, wo.capability, color=col, ls="--", label=f"{wi.name} without")
        axes[0].plot(wi.t, wi.capability, color=col, ls="-", label=f"{wi.name} with")
        axes[1].plot(wo.t, wo.distance, color=col, ls="--", label=f"{wi.name} without")
        axes[1].plot(wi.t, wi.distance, color=col, ls="-", label=f"{wi.name} with")
    axes[0].set_ylabel("max force along $F_t$ [N]")
    axes[1].set_ylabel("distance WFME ↔ nominal ellipsoid")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


__all__ = ["FORCE_SCALE", "e1_figure", "e1_timeseries_figure"]
