"""Figures of the team experiments, laid out like the paper's Figs. 4–6 (E2), 8 (E3) and 9 (E4).

matplotlib is imported inside the functions (Agg backend) so that importing this module is cheap.
Every function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.team.logs import TeamRun

_AXES = ("x", "y")
_REGION_COLOURS = ("white", "#d8f0d0", "#d0e4f7", "#e6d8f2")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=130)
    _plt().close(fig)
    return p


def plot_e2_state(aware: TeamRun, agnostic: TeamRun, path: str | Path) -> Path:
    """Fig. 4: object velocity with the ability-agnostic (green) and ability-aware (blue)
    controllers, the desired reference (blue dashed) and the modified reference (red dashed)."""
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    ref = aware.xdot_team_ref
    for j, ax in enumerate(axs):
        ax.plot(aware.t, aware.xdot_des[:, j], "--", color="tab:blue", lw=1.2, label="desired")
        ax.plot(aware.t, ref[:, j], "--", color="tab:red", lw=1.2, label="modified reference")
        ax.plot(
            agnostic.t, agnostic.xdot[:, j], color="tab:green", lw=1.0, label="ability-agnostic"
        )
        ax.plot(aware.t, aware.xdot[:, j], color="tab:blue", lw=1.0, label="ability-aware (DA3C)")
        ax.set_ylabel(f"$v_{_AXES[j]}$ [m/s]")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8, ncol=2, loc="upper right")
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title("E2: object velocity (cf. paper Fig. 4)")
    fig.tight_layout()
    return _save(fig, path)


def plot_inputs(run: TeamRun, path: str | Path, title: str) -> Path:
    """Figs. 5/6: each robot's control input per axis — nominal F_k (dashed, what the adaptive
    law asks for), applied F_k + ΔF_k (solid) — inside its limits ±F_max (grey band)."""
    plt = _plt()
    K = len(run.robots)
    fig, axs = plt.subplots(2, K, figsize=(3.3 * K, 5), sharex=True, squeeze=False)
    for k, name in enumerate(run.robots):
        for j in range(2):
            ax = axs[j, k]
            fm = run.F_max[:, k, j]
            ax.fill_between(run.t, -fm, fm, color="0.88", lw=0, label="±F_max")
            ax.plot(run.t, run.F_nominal[:, k, j], "--", color="tab:orange", lw=0.9, label="F_k")
            ax.plot(run.t, run.F_applied[:, k, j], color="tab:blue", lw=1.0, label="applied")
            fmax = float(np.max(fm))
            peak = float(np.max(np.abs(run.F_nominal[:, k, j])))
            lim = max(1.3 * fmax, 1.05 * float(np.max(np.abs(run.F_applied[:, k, j]))))
            lim = max(lim, min(1.1 * peak, 4.0 * fmax))  # F_k may wind up far beyond the limit
            ax.set_ylim(-lim, lim)
            if peak > lim:
                ax.text(
                    0.02,
                    0.03,
                    f"max |F_k| = {peak:.0f} N (off scale)",
                    fontsize=7,
                    transform=ax.transAxes,
                    color="tab:orange",
                )
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_title(f"robot {name}")
            if k == 0:
                ax.set_ylabel(f"$F_{_AXES[j]}$ [N]")
            if j == 1:
                ax.set_xlabel("t [s]")
    axs[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_e3(with_run: TeamRun, without_run: TeamRun, path: str | Path, robot: int = 0) -> Path:
    """Fig. 8: velocity tracking errors against the desired circle with and without
    manipulability optimisation (left) and
    robot A's input with its capability envelope ±F_kmax (cyan without, orange with)."""
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(10, 5.5), sharex=True)
    for j in range(2):
        ax = axs[j, 0]
        for run, col, lab in (
            (without_run, "tab:cyan", "without"),
            (with_run, "tab:orange", "with"),
        ):
            e = run.xdot[:, j] - run.xdot_des[:, j]
            ax.plot(run.t, e, color=col, lw=1.0, label=f"{lab} optimisation")
        ax.set_ylabel(f"$v_{_AXES[j]} - v_{{{_AXES[j]},des}}$ [m/s]")
        ax.grid(alpha=0.3)
        ax = axs[j, 1]
        for run, col, lab in (
            (without_run, "tab:cyan", "without"),
            (with_run, "tab:orange", "with"),
        ):
            fm = run.F_max[:, robot, j]
            ax.fill_between(run.t, -fm, fm, color=col, alpha=0.25, lw=0)
            ax.plot(run.t, run.F_applied[:, robot, j], color=col, lw=1.0, label=f"{lab}")
        ax.set_ylabel(f"robot {with_run.robots[robot]} $F_{_AXES[j]}$ [N]")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    axs[0, 1].legend(fontsize=8, title="input / envelope", title_fontsize=8)
    axs[1, 0].set_xlabel("t [s]")
    axs[1, 1].set_xlabel("t [s]")
    fig.suptitle("E3: DA3C with and without manipulability optimisation (cf. paper Fig. 8)")
    fig.tight_layout()
    return _save(fig, path)


def plot_e4(run: TeamRun, boundaries: Sequence[float], path: str | Path) -> Path:
    """Fig. 9: object velocity (desired, modified reference, actual; 1st column) and the inputs
    of robots A, B, C (columns 2–4) with the regions ①–④ between the events shaded."""
    plt = _plt()
    K = len(run.robots)
    fig, axs = plt.subplots(2, K + 1, figsize=(3.4 * (K + 1), 5.2), sharex=True, squeeze=False)
    edges = [float(run.t[0]), *[float(b) for b in boundaries], float(run.t[-1])]
    for ax in axs.ravel():
        for i in range(len(edges) - 1):
            ax.axvspan(edges[i], edges[i + 1], color=_REGION_COLOURS[i % 4], alpha=0.8, lw=0)
    ref = run.xdot_team_ref
    for j in range(2):
        ax = axs[j, 0]
        ax.plot(run.t, run.xdot_des[:, j], "--", color="tab:blue", lw=1.0, label="desired")
        ax.plot(run.t, ref[:, j], "--", color="tab:red", lw=1.0, label="modified ref.")
        ax.plot(run.t, run.xdot[:, j], color="k", lw=0.8, label="actual")
        ax.set_ylabel(f"$v_{_AXES[j]}$ [m/s]")
        for k, name in enumerate(run.robots):
            ax = axs[j, k + 1]
            fm = run.F_max[:, k, j] * run.active[:, k]
            ax.fill_between(run.t, -fm, fm, color="0.6", alpha=0.25, lw=0)
            ax.plot(run.t, run.F_applied[:, k, j], color="tab:blue", lw=0.9)
            if j == 0:
                ax.set_title(f"robot {name}")
            ax.set_ylabel(f"$F_{_AXES[j]}$ [N]")
    for i in range(len(edges) - 1):
        axs[0, 0].text(
            0.5 * (edges[i] + edges[i + 1]),
            1.02,
            f"({i + 1})",
            transform=axs[0, 0].get_xaxis_transform(),
            ha="center",
            fontsize=8,
        )
    axs[0, 0].legend(fontsize=7, loc="lower left")
    for ax in axs[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("E4: on-the-fly adaptation (cf. paper Fig. 9)")
    fig.tight_layout()
    return _save(fig, path)
