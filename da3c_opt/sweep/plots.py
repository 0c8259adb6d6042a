"""The figure of a sweep: one row per metric — its histogram, then the metric against each
swept parameter (scatter for numbers, jittered strips for categories and booleans).

When a categorical (string or boolean) parameter with at most :data:`MAX_HUES` values is swept,
the first such parameter colours every panel (stacked histograms, coloured points) so that, e.g.,
the two controller variants of an experiment are told apart."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from da3c_opt.sweep.spec import SweepSpec
from da3c_opt.sweep.store import Row
from da3c_opt.sweep.targets import get_target

#: most metrics / parameters drawn (the first ones in spec order)
MAX_METRICS = 6
MAX_PARAMETERS = 6
#: most categories used to colour the points
MAX_HUES = 8


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def plot_sweep(spec: SweepSpec, rows: Sequence[Row], path: str | Path) -> Path:
    """Draw the sweep figure of ``rows`` (ok runs only) to ``path`` (PNG); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    target = get_target(spec.target)
    metrics = list(spec.metrics[:MAX_METRICS])
    params = list(spec.parameter_names[:MAX_PARAMETERS])
    ok = [r for r in rows if r.status == "ok"]
    hue = next(
        (
            p.name
            for p in spec.parameters
            if target.parameters[p.name].type in (str, bool)
            and len({r.param(p.name) for r in ok}) in range(2, MAX_HUES + 1)
        ),
        None,
    )
    groups = sorted({r.param(hue) for r in ok}) if hue else [""]
    member = [np.array([hue is None or r.param(hue) == g for r in ok], dtype=bool) for g in groups]
    colors = [f"C{k}" for k in range(len(groups))]
    ncols = 1 + len(params)
    fig, axes = plt.subplots(
        len(metrics),
        ncols,
        figsize=(3.2 * ncols, 2.6 * len(metrics)),
        squeeze=False,
    )
    rng = np.random.default_rng(0)  # jitter of the category strips only
    for i, m in enumerate(metrics):
        values = np.array([r.metric(m) for r in ok], dtype=float)
        ax = axes[i][0]
        if values.size:
            bins = np.histogram_bin_edges(values, bins=min(30, max(5, int(np.sqrt(values.size)))))
            ax.hist(
                [values[m] for m in member],
                bins=bins,
                stacked=True,
                color=colors,
                label=[f"{hue} = {g}" for g in groups] if hue else None,
            )
            if hue and i == 0:
                ax.legend(fontsize=7)
        mlabel = _label(m, target.metric_units.get(m, ""))
        ax.set_xlabel(mlabel)
        ax.set_ylabel("runs")
        for j, p in enumerate(params):
            ax = axes[i][j + 1]
            kind = target.parameters[p].type
            raw = [r.param(p) for r in ok]
            if kind in (float, int) and raw:
                x = np.array(raw, dtype=float)
            elif raw:
                cats = sorted(set(raw))
                pos = np.array([cats.index(c) for c in raw], dtype=float)
                x = pos + rng.uniform(-0.2, 0.2, pos.size)
                ax.set_xticks(range(len(cats)))
                ax.set_xticklabels(cats, rotation=20, fontsize=7)
            if raw:
                for sel, c in zip(member, colors, strict=True):
                    ax.scatter(x[sel], values[sel], s=8, alpha=0.6, color=c)
            ax.set_xlabel(_label(p, target.parameters[p].unit))
            if j == 0:
                ax.set_ylabel(mlabel)
    n_failed = len(rows) - len(ok)
    fig.suptitle(
        f"sweep {spec.name}: target {spec.target}, {len(ok)} ok, {n_failed} failed runs",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / fig.get_figheight()))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


__all__ = ["plot_sweep"]
