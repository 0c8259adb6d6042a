"""Heat maps of an evaluation sweep table (``results.csv`` of the ``eval_e2``/``eval_e4`` targets).

Each cell is one run: the optimality ratio of a controller (its mean |deviation| over the
oracle's, averaged over x and y; 1 = the physical limit) or the agnostic-over-aware deviation
ratio (> 1: DA3C deviates less than the baseline).

    python -m da3c_opt.evaluation.figures RESULTS.csv ROW_PARAM COL_PARAM OUT.png [PARAM=VALUE ...]

Optimality-ratio cells where the oracle tracks exactly (deviation below ``ORACLE_FLOOR``) are
left blank.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError
from da3c_opt.evaluation.metrics import ORACLE_FLOOR

#: panel title → metric columns averaged over x and y
PANELS = {
    "aware / oracle": ("ratio_aware_x", "ratio_aware_y"),
    "agnostic / oracle": ("ratio_agnostic_x", "ratio_agnostic_y"),
    "agnostic / aware": ("agnostic_over_aware_x", "agnostic_over_aware_y"),
}


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The ok rows of a sweep table."""
    with open(path, newline="") as fh:
        return [r for r in csv.DictReader(fh) if r.get("status") == "ok"]


def _label(v: str) -> str:
    try:
        x = float(v)
    except ValueError:
        return v
    return "tuned" if x == 0.0 else f"{x:g}"


def grid(
    rows: list[dict[str, Any]], row_param: str, col_param: str, columns: tuple[str, ...]
) -> tuple[list[str], list[str], np.ndarray]:
    """(row labels, column labels, values (R, C)) of the mean of ``columns``; NaN: no run."""
    rk, ck = f"param.{row_param}", f"param.{col_param}"
    if not rows or rk not in rows[0] or ck not in rows[0]:
        raise InvalidInputError(
            "row_param", f"parameters of the table, got {row_param}, {col_param}"
        )

    def order(key: str) -> list[str]:
        vals = sorted({r[key] for r in rows}, key=lambda v: (_sortable(v), v))
        return vals

    rv, cv = order(rk), order(ck)
    out = np.full((len(rv), len(cv)), np.nan)
    for r in rows:
        vals = [float(r[f"metric.{c}"]) for c in columns]
        if any(c.startswith("ratio_") for c in columns) and "metric.dev_oracle_x" in r:
            oracle = min(float(r["metric.dev_oracle_x"]), float(r["metric.dev_oracle_y"]))
            if oracle < ORACLE_FLOOR:
                continue  # the oracle tracks exactly: no optimality ratio (blank cell)
        out[rv.index(r[rk]), cv.index(r[ck])] = float(np.mean(vals))
    return [_label(v) for v in rv], [_label(v) for v in cv], out


def _sortable(v: str) -> float:
    try:
        x = float(v)
    except ValueError:
        return 0.0
    return np.inf if x == 0.0 else x  # "tuned" (0) last


def heatmaps(
    csv_path: str | Path,
    row_param: str,
    col_param: str,
    out: str | Path,
    where: dict[str, str] | None = None,
) -> Path:
    """One PNG with a heat map per panel of :data:`PANELS`; returns its path.

    ``where``: only the rows whose parameters have these values (e.g. ``{"gamma_scale": "1.0"}``
    when the table sweeps a third parameter).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_rows(csv_path)
    for k, v in (where or {}).items():
        rows = [r for r in rows if r.get(f"param.{k}") == v]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 0.45 * 12 + 1.5))
    for ax, (title, cols) in zip(axes, PANELS.items(), strict=True):
        rl, cl, val = grid(rows, row_param, col_param, cols)
        im = ax.imshow(val, aspect="auto", cmap="viridis", origin="lower")
        ax.set_xticks(range(len(cl)), cl)
        ax.set_yticks(range(len(rl)), rl)
        ax.set_xlabel(col_param)
        ax.set_ylabel(row_param)
        ax.set_title(
            title
            + ("" if not where else f" ({', '.join(f'{k}={_label(v)}' for k, v in where.items())})")
        )
        for i in range(val.shape[0]):
            for j in range(val.shape[1]):
                if np.isfinite(val[i, j]):
                    ax.text(
                        j, i, f"{val[i, j]:.2f}", ha="center", va="center", color="w", fontsize=7
                    )
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":  # pragma: no cover - command-line use
    if len(sys.argv) < 5 or any("=" not in a for a in sys.argv[5:]):
        sys.stderr.write("usage: python -m da3c_opt.evaluation.figures CSV ROW COL OUT [P=V ...]\n")
        raise SystemExit(2)
    filt = dict(a.split("=", 1) for a in sys.argv[5:])
    print(heatmaps(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], filt))
