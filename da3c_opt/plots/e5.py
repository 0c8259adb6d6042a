"""Figures of experiment E5, like the paper's Fig. 11.

:func:`plot_e5` draws, in one figure with 2 rows and 1 + K columns:

* column 1, top: the object's path in the plane — desired (from the desired velocity), modified
  reference (from the robots' modified reference model) and actual;
* column 1, bottom: the object's velocity vx, vy — desired, modified reference, actual;
* one column per robot: desired (dashed) and measured (solid) end-effector force along x (top)
  and y (bottom), with the robot's safe zone |F| <= F_max − δ shaded green and the limit F_max
  drawn as a red line; a robot switched off is greyed from that time.

:func:`save_gif` writes frames rendered headless (TinyRenderer) to an animated GIF with Pillow.
matplotlib is imported inside the functions so that importing this module stays cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError


def plot_e5(result: Any, path: str | Path, title: str | None = None) -> Path:
    """Write the Fig.-11-like figure of an :class:`~da3c_opt.experiments.e5.E5Result` to ``path``
    (format from the suffix, e.g. ``.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result
    K = len(r.robots)
    fig, axes = plt.subplots(2, 1 + K, figsize=(4.2 * (1 + K), 6.6), squeeze=False)
    t = r.t
    ax = axes[0, 0]
    ax.plot(r.pos_des[:, 0], r.pos_des[:, 1], "k--", lw=1.2, label="desired")
    ax.plot(r.pos_ref[:, 0], r.pos_ref[:, 1], "r:", lw=1.6, label="modified reference")
    ax.plot(r.position[:, 0], r.position[:, 1], "b-", lw=1.2, label="actual")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("object path")
    ax.legend(fontsize=7, loc="best")
    ax = axes[1, 0]
    for j, (nm, col) in enumerate((("v_x", "tab:blue"), ("v_y", "tab:orange"))):
        ax.plot(t, r.xdot_des[:, j], "--", color=col, lw=1.0, label=f"{nm} desired")
        ax.plot(t, r.xdot_ref[:, j], ":", color=col, lw=1.6, label=f"{nm} modified")
        ax.plot(t, r.velocity[:, j], "-", color=col, lw=0.9, alpha=0.85, label=f"{nm} actual")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("object velocity [m/s]")
    ax.legend(fontsize=6, ncol=2, loc="best")
    for k, rb in enumerate(r.robots):
        safe = rb.f_max - rb.delta
        off = np.flatnonzero(rb.active < 0.5)
        for j, axis_name in enumerate(("x", "y")):
            ax = axes[j, 1 + k]
            ax.axhspan(-safe, safe, color="tab:green", alpha=0.15, lw=0, label="safe zone")
            ax.axhline(rb.f_max, color="tab:red", lw=0.8, label="F_max")
            ax.axhline(-rb.f_max, color="tab:red", lw=0.8)
            on = rb.active > 0.5
            ax.plot(
                t[on], rb.F_desired[on, j], "--", color="k", lw=1.0, label="desired (F_k + ΔF_k)"
            )
            ax.plot(t, rb.F_measured[:, j], "-", color="tab:blue", lw=0.9, label="measured")
            if off.size:
                ax.axvspan(t[off[0]], t[-1], color="0.85", alpha=0.6, lw=0, label="switched off")
            ax.set_ylim(-1.25 * rb.f_max, 1.25 * rb.f_max)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"F_{axis_name} [N]")
            if j == 0:
                ax.set_title(
                    f"{rb.label}: {rb.robot} ({rb.control}), δ = {rb.delta:g} N", fontsize=9
                )
                ax.legend(fontsize=6, loc="lower right")
    fig.suptitle(title or "E5: heterogeneous team in PyBullet (DA3C)")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def save_gif(frames: Sequence[Any], path: str | Path, fps: float = 10.0) -> Path:
    """Write RGB frames (each (h, w, 3) uint8) to an animated GIF at ``fps`` frames/s."""
    from PIL import Image

    if not frames:
        raise InvalidInputError("frames", "at least one rendered frame", len(frames))
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    out = Path(path)
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=int(round(1000.0 / fps)),
        loop=0,
    )
    return out
