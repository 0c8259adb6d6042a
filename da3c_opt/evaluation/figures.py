"""Heat maps of an evaluation sweep table (``results.csv`` of the ``eval_e2``/``eval_e4`` targets).

Each cell is one run: the optimality ratio of a controller (its mean |deviation| over the
oracle's, averaged over the *binding* axes, those where the oracle's deviation is at least
``ORACLE_FLOOR``; 1 = the physical limit) or the agnostic-over-aware deviation ratio averaged over
x and y (> 1: DA3C deviates less than the baseline).

    python -m da3c_opt.evaluation.figures RESULTS.csv ROW_PARAM COL_PARAM OUT.png [PARAM=VALUE ...]

Optimality-ratio cells where the oracle tracks both axes exactly (no limit binds: no ratio) read
"n/a"; runs that failed because a controller's gains diverged read "div." (with which controller
diverged when the table says: "aw", "ag", "both"); both are drawn grey.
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
    "aware / oracle (binding axes)": ("ratio_aware_x", "ratio_aware_y"),
    "agnostic / oracle (binding axes)": ("ratio_agnostic_x", "ratio_agnostic_y"),
    "agnostic / aware": ("agnostic_over_aware_x", "agnostic_over_aware_y"),
}


def read_rows(path: str | Path, ok_only: bool = True) -> list[dict[str, str]]:
    """The ok rows of a sweep table (every row with ``ok_only=False``)."""
    with open(path, newline="") as fh:
        return [r for r in csv.DictReader(fh) if not ok_only or r.get("status") == "ok"]


def _value(r: dict[str, Any], columns: tuple[str, ...]) -> float | None:
    """The cell value of row ``r``: the mean of ``columns``; optimality ratios (``ratio_*_<axis>``)
    only over the axes where the oracle's deviation is >= ``ORACLE_FLOOR`` (``None``: none)."""
    if all(c.startswith("ratio_") for c in columns) and "metric.dev_oracle_x" in r:
        columns = tuple(
            c
            for c in columns
            if float(r[f"metric.dev_oracle_{c.rsplit('_', 1)[1]}"]) >= ORACLE_FLOOR
        )
        if not columns:
            return None
    return float(np.mean([float(r[f"metric.{c}"]) for c in columns]))


def _note(r: dict[str, Any], columns: tuple[str, ...]) -> str:
    """The text of a cell without a value: "n/a" (no binding axis) or "div." (diverged)."""
    if r.get("status") == "ok":
        return "n/a"
    err = str(r.get("error", ""))
    if not err.startswith("DivergenceError"):
        return "failed"
    who = err.split(":", 2)[1].strip() if err.count(":") >= 2 else ""
    tag = {"aware": "aw", "agnostic": "ag", "aware and agnostic": "both"}.get(who)
    return "div." if tag is None else f"div. {tag}"


#: the parameter whose value 0 means "the scenario's own (tuned) gains": labelled and sorted last
TUNED_ZERO = "gamma_scale"


def _label(v: str, param: str = "") -> str:
    try:
        x = float(v)
    except ValueError:
        return v
    return "tuned" if x == 0.0 and param == TUNED_ZERO else f"{x:g}"


def grid(
    rows: list[dict[str, Any]],
    row_param: str,
    col_param: str,
    columns: tuple[str, ...],
    notes: dict[tuple[int, int], str] | None = None,
) -> tuple[list[str], list[str], np.ndarray]:
    """(row labels, column labels, values (R, C)) of the cell values (:func:`_value`) of the ok
    rows; NaN: no value (``notes``, if given, gets each such cell's text, :func:`_note`)."""
    rk, ck = f"param.{row_param}", f"param.{col_param}"
    if not rows or rk not in rows[0] or ck not in rows[0]:
        raise InvalidInputError(
            "row_param", f"parameters of the table, got {row_param}, {col_param}"
        )

    def order(key: str) -> list[str]:
        vals = sorted({r[key] for r in rows}, key=lambda v: (_sortable(v, key[6:]), v))
        return vals

    rv, cv = order(rk), order(ck)
    out = np.full((len(rv), len(cv)), np.nan)
    for r in rows:
        ij = (rv.index(r[rk]), cv.index(r[ck]))
        v = _value(r, columns) if r.get("status", "ok") == "ok" else None
        if v is None:
            if notes is not None:
                notes[ij] = _note(r, columns)
            continue
        out[ij] = v
    return [_label(v, row_param) for v in rv], [_label(v, col_param) for v in cv], out


def _sortable(v: str, param: str) -> float:
    try:
        x = float(v)
    except ValueError:
        return 0.0
    return np.inf if x == 0.0 and param == TUNED_ZERO else x  # "tuned" (0) last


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

    rows = read_rows(csv_path, ok_only=False)
    for k, v in (where or {}).items():
        rows = [r for r in rows if r.get(f"param.{k}") == v]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(5.0 * len(PANELS), 0.45 * 12 + 1.5))
    for ax, (title, cols) in zip(axes, PANELS.items(), strict=True):
        notes: dict[tuple[int, int], str] = {}
        rl, cl, val = grid(rows, row_param, col_param, cols, notes)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="lightgrey")
        im = ax.imshow(np.ma.masked_invalid(val), aspect="auto", cmap=cmap, origin="lower")
        ax.set_xticks(range(len(cl)), cl)
        ax.set_yticks(range(len(rl)), rl)
        ax.set_xlabel(col_param)
        ax.set_ylabel(row_param)
        ax.set_title(
            fontsize=9,
            label=title
            + (
                ""
                if not where
                else "\n" + ", ".join(f"{k}={_label(v, k)}" for k, v in where.items())
            ),
        )
        for i in range(val.shape[0]):
            for j in range(val.shape[1]):
                if np.isfinite(val[i, j]):
                    ax.text(
                        j, i, f"{val[i, j]:.2f}", ha="center", va="center", color="w", fontsize=7
                    )
                elif (i, j) in notes:
                    ax.text(j, i, notes[i, j], ha="center", va="center", color="k", fontsize=7)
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
