"""Run a sweep: expand the spec, skip the runs already in the table, execute the rest on a
backend, write each row as it finishes, then summarise and plot.

:func:`run_sweep` is the library entry point behind ``da3c sweep``. Output directory layout::

    OUT/results.csv     one row per run (see :mod:`da3c_opt.sweep.store`)
    OUT/summary.json    counts, per-metric statistics, throughput, paths
    OUT/sweep.png       metric histograms and metric-vs-parameter scatter plots
    OUT/spec.toml       a copy of the spec file (when the spec came from a file)
    OUT/sweep.json      the normalised spec and its SHA-256 (a resume must match it)

Every file is written without following a symbolic link (:mod:`da3c_opt.sweep.outdir`); a resume
with a changed spec is refused naming the changed fields, and ``new=True`` starts a separate run
in a fresh directory (``OUT-2``, ``OUT-3``, …).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from da3c_opt.errors import UnknownNameError
from da3c_opt.sweep.execute import RunRecord, RunTask
from da3c_opt.sweep.outdir import (
    check_spec_record,
    fresh_run_dir,
    prepare_out_dir,
    write_atomic,
    write_spec_record,
)
from da3c_opt.sweep.spec import SweepSpec, expand
from da3c_opt.sweep.store import ResultsTable, Row, columns

#: executor name -> module:function (imported on use; Ray is optional)
BACKENDS = ("local", "ray")
#: failures listed in the summary
MAX_LISTED_FAILURES = 10


@dataclass(frozen=True)
class MetricStats:
    """Statistics of one metric over the successful runs (population std)."""

    count: int
    mean: float
    std: float
    min: float
    max: float


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did.

    Attributes:
        name, target: of the spec.
        backend, workers: executor used (workers = None: the backend's default).
        n_runs: runs in the spec.
        n_ok, n_failed: rows of this spec in the table after the sweep.
        n_skipped: runs found already done in the table (resumed).
        n_executed: runs executed by this call.
        wall_time_s: time of the execution phase, executor start-up included [s].
        throughput: n_executed / wall_time_s [runs/s] (0 when nothing ran).
        steady_throughput: runs/s between the first and the last result of this call
            (start-up excluded; 0 with fewer than 2 results).
        metrics: metric -> :class:`MetricStats` over the ok runs (absent when none is ok).
        failures: up to :data:`MAX_LISTED_FAILURES` (index, error) of failed runs.
        table, figure, summary_file: paths (figure ``None`` when not drawn).
    """

    name: str
    target: str
    backend: str
    workers: int | None
    n_runs: int
    n_ok: int
    n_failed: int
    n_skipped: int
    n_executed: int
    wall_time_s: float
    throughput: float
    steady_throughput: float
    metrics: dict[str, MetricStats] = field(default_factory=dict)
    failures: tuple[tuple[int, str], ...] = ()
    table: str = ""
    figure: str | None = None
    summary_file: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        d = asdict(self)
        d["failures"] = [{"index": i, "error": e} for i, e in self.failures]
        return d

    def format(self) -> str:
        """A human-readable report."""
        lines = [
            f"sweep {self.name} (target {self.target}, backend {self.backend}, "
            f"workers {self.workers if self.workers is not None else 'default'})",
            f"  runs: {self.n_runs} total, {self.n_ok} ok, {self.n_failed} failed; "
            f"{self.n_executed} executed now, {self.n_skipped} already in the table",
            f"  time: {self.wall_time_s:.2f} s, {self.throughput:.2f} runs/s "
            f"({self.steady_throughput:.2f} runs/s after start-up)",
        ]
        if self.metrics:
            width = max(len(m) for m in self.metrics)
            lines.append(f"  {'metric':<{width}}  {'mean':>12} {'std':>12} {'min':>12} {'max':>12}")
            for name, s in self.metrics.items():
                lines.append(
                    f"  {name:<{width}}  {s.mean:>12.5g} {s.std:>12.5g} {s.min:>12.5g} "
                    f"{s.max:>12.5g}"
                )
        for index, error in self.failures:
            lines.append(f"  failed run {index}: {error}")
        lines.append(f"  table: {self.table}")
        if self.figure:
            lines.append(f"  figure: {self.figure}")
        return "\n".join(lines)


def metric_stats(rows: Sequence[Row], metrics: Sequence[str]) -> dict[str, MetricStats]:
    """Per-metric statistics over the ok rows."""
    out: dict[str, MetricStats] = {}
    for m in metrics:
        vals = [v for r in rows if r.status == "ok" and (v := r.metric(m)) is not None]
        if not vals:
            continue
        mean = math.fsum(vals) / len(vals)
        var = math.fsum((v - mean) ** 2 for v in vals) / len(vals)
        out[m] = MetricStats(len(vals), mean, math.sqrt(var), min(vals), max(vals))
    return out


def _executor(backend: str) -> Callable[..., None]:
    if backend == "local":
        from da3c_opt.sweep.local import run_local

        return run_local
    if backend == "ray":
        from da3c_opt.sweep.ray_backend import run_ray

        return run_ray
    raise UnknownNameError("backend", str(backend), list(BACKENDS))


def _progress(total: int, initial: int, enabled: bool) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, initial=initial, file=sys.stderr, unit="run", dynamic_ncols=True)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    plot: bool = True,
    new: bool = False,
) -> SweepSummary:
    """Run (or resume) ``spec``; every finished run is appended to ``OUT/results.csv`` at once.

    Args:
        spec: a validated spec (:func:`da3c_opt.sweep.load_spec`).
        out_dir: output directory (created).
        backend: ``"local"`` (process pool) or ``"ray"``.
        workers: worker processes / Ray CPUs (default: all CPUs).
        address: Ray cluster address (``backend="ray"`` only; default: a local instance).
        progress: show a tqdm bar on stderr.
        retry_failed: run again the runs recorded as failed (default: they count as done).
        plot: draw ``OUT/sweep.png``.
        new: start a separate run in a fresh directory (``out_dir``, else ``out_dir-2``, …)
            instead of resuming the one in ``out_dir``.

    Raises:
        UnknownNameError: unknown backend. SweepBackendError: the executor cannot start (bad
        worker count, Ray missing or unreachable) — before any run. ScenarioError: the table
        in ``out_dir`` belongs to another sweep or to another version of this spec (the
        message names the changed fields). OutputError: ``out_dir`` or one of its files is a
        symbolic link, or cannot be written. Da3cError: another sweep holds the table.
    """
    execute = _executor(backend)
    if address is not None and backend != "ray":
        from da3c_opt.sweep.execute import SweepBackendError

        raise SweepBackendError("address: only meaningful with backend 'ray'", backend, address)
    if workers is not None:
        from da3c_opt.sweep.local import check_workers

        check_workers(workers)
    if backend == "ray" and address is not None:
        from da3c_opt.sweep.ray_backend import probe_address

        probe_address(address)
    out = fresh_run_dir(Path(out_dir)) if new else Path(out_dir)
    table_path = out / "results.csv"
    prepare_out_dir(out)
    check_spec_record(out, spec, table_path)
    runs = expand(spec)
    header = columns(spec.parameter_names, spec.metrics)
    ids = {r.run_id for r in runs}
    with ResultsTable(table_path, header) as table:
        check_spec_record(out, spec, table_path)  # again, under the table's lock
        write_spec_record(out, spec)
        done = table.done(include_failed=not retry_failed)
        todo = [r for r in runs if r.run_id not in done]
        tasks = [
            RunTask(
                target=spec.target,
                imports=spec.imports,
                config=spec.config(r),
                index=r.index,
                run_id=r.run_id,
                seed=r.seed,
                params=dict(r.params),
                metrics=spec.metrics,
            )
            for r in todo
        ]
        n_skipped = len(runs) - len(todo)
        bar = _progress(len(runs), n_skipped, progress and bool(tasks))
        stamps: list[float] = []
        n_failed_now = [0]

        def on_record(record: RunRecord) -> None:
            table.append(record)
            stamps.append(time.perf_counter())
            if bar is not None:
                bar.update(1)
                if not record.ok:
                    n_failed_now[0] += 1
                    bar.set_postfix_str(f"{n_failed_now[0]} failed")

        t0 = time.perf_counter()
        try:
            if tasks:
                if backend == "ray":
                    execute(tasks, on_record, workers=workers, address=address)
                else:
                    execute(tasks, on_record, workers=workers)
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - t0
        rows = table.rows_of(ids)
    n_ok = sum(1 for r in rows if r.status == "ok")
    failures = tuple((r.index, r.cells["error"]) for r in rows if r.status != "ok")[
        :MAX_LISTED_FAILURES
    ]
    figure = None
    if plot and rows:
        from da3c_opt.sweep.plots import plot_sweep

        figure = str(write_atomic(out / "sweep.png", lambda p: plot_sweep(spec, rows, p)))
    if spec.source is not None and spec.source.is_file():
        dest = out / "spec.toml"
        if dest.resolve() != spec.source.resolve():
            write_atomic(dest, spec.source.read_bytes())
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) >= 2 else 0.0
    summary = SweepSummary(
        name=spec.name,
        target=spec.target,
        backend=backend,
        workers=workers,
        n_runs=len(runs),
        n_ok=n_ok,
        n_failed=len(rows) - n_ok,
        n_skipped=n_skipped,
        n_executed=len(stamps),
        wall_time_s=wall,
        throughput=len(stamps) / wall if stamps and wall > 0 else 0.0,
        steady_throughput=steady if math.isfinite(steady) else 0.0,
        metrics=metric_stats(rows, spec.metrics),
        failures=failures,
        table=str(out / "results.csv"),
        figure=figure,
        summary_file=str(out / "summary.json"),
    )
    write_atomic(out / "summary.json", (json.dumps(summary.to_dict(), indent=2) + "\n").encode())
    return summary


__all__ = ["BACKENDS", "MetricStats", "SweepSummary", "metric_stats", "run_sweep"]
