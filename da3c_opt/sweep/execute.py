"""The unit of work of a sweep: :class:`RunTask` in, :class:`RunRecord` out.

:func:`execute_run` is what every executor (process pool, Ray) calls in its workers. It never
raises for a failed run: any exception of the target becomes a record with ``status =
"failed"`` and the exception's type and message, so one bad run never stops a sweep. A metric
that is missing or not finite also fails the run (a table never holds NaN).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from da3c_opt.errors import Da3cError

#: longest error message kept in the table [characters]
MAX_ERROR_CHARS = 500


class SweepBackendError(Da3cError):
    """An executor cannot start: Ray missing, a Ray address unreachable, a bad worker count.

    Attributes:
        backend: ``"local"`` or ``"ray"``.
        address: the Ray address when one was given.
    """

    def __init__(self, message: str, backend: str, address: str | None = None) -> None:
        self.backend = backend
        self.address = address
        super().__init__(message)


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (picklable).

    Attributes:
        target: registered target name.
        imports: plug-in modules to import before looking the target up.
        config: the full configuration (defaults ← base ← params).
        index, run_id, seed, params: see :class:`da3c_opt.sweep.spec.RunSpec`.
        metrics: the metric names to keep.
    """

    target: str
    imports: tuple[str, ...]
    config: dict[str, Any]
    index: int
    run_id: str
    seed: int
    params: dict[str, Any]
    metrics: tuple[str, ...]


@dataclass(frozen=True)
class RunRecord:
    """One row of the results table.

    Attributes:
        run_id, index, seed, params: of the run.
        status: ``"ok"`` or ``"failed"``.
        error: ``"ExceptionType: message"`` of a failed run ("" when ok), one line.
        metrics: metric → value (empty for a failed run).
        elapsed_s: duration of the run inside the worker [s].
    """

    run_id: str
    index: int
    seed: int
    params: dict[str, Any]
    status: str
    error: str
    metrics: dict[str, float]
    elapsed_s: float

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def worker_stdout_to_stderr() -> None:
    """Send this process's stdout (fd 1, native libraries included) to stderr for good.

    Pool workers call it at start, so that nothing a target prints (PyBullet's banner, solver
    logs) can end up in the driver's stdout, which ``--json`` keeps for one JSON object.
    """
    with contextlib.suppress(OSError, ValueError, AttributeError):
        sys.stdout.flush()
        os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    sys.stdout = sys.stderr


#: seconds between two checks of the parent by a worker's watchdog thread
WATCH_INTERVAL = 0.5


def watch_parent(parent_pid: int) -> None:
    """End this worker process as soon as the driver ``parent_pid`` is gone.

    On Linux the kernel kills the worker when its parent dies (``prctl(PR_SET_PDEATHSIG,
    SIGKILL)``, set through ctypes); everywhere, a daemon thread polls ``os.getppid()`` every
    :data:`WATCH_INTERVAL` s and exits the process when the worker has been re-parented. A driver
    killed by SIGKILL therefore leaves no worker running its run to the end.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent_pid:  # the driver died before the prctl took effect
        os._exit(1)

    def _watch() -> None:
        while True:
            time.sleep(WATCH_INTERVAL)
            if os.getppid() != parent_pid:
                os._exit(1)

    import threading

    threading.Thread(target=_watch, name="da3c-watch-parent", daemon=True).start()


def pool_worker_init(parent_pid: int) -> None:
    """Initializer of a local pool worker: stdout to stderr, and die with the driver."""
    worker_stdout_to_stderr()
    watch_parent(parent_pid)


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Within the block, fd 1 (and ``sys.stdout``) write to stderr; restored afterwards."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
        saved = os.dup(fd)
    except (OSError, ValueError, AttributeError):  # no real stdout (e.g. captured): Python only
        with contextlib.redirect_stdout(sys.stderr):
            yield
        return
    try:
        os.dup2(sys.stderr.fileno(), fd)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        with contextlib.suppress(OSError, ValueError):
            sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


def one_line(message: str) -> str:
    """A message on one line, at most :data:`MAX_ERROR_CHARS` characters."""
    text = " | ".join(part.strip() for part in str(message).splitlines() if part.strip())
    return text if len(text) <= MAX_ERROR_CHARS else text[: MAX_ERROR_CHARS - 3] + "..."


def failed_record(task: RunTask, error: str, elapsed_s: float = 0.0) -> RunRecord:
    """The record of a run that failed with ``error``."""
    return _record(task, "failed", one_line(error) or "failed (no message)", {}, elapsed_s)


def _record(
    task: RunTask, status: str, error: str, metrics: dict[str, float], elapsed_s: float
) -> RunRecord:
    """The record of ``task`` with its outcome (elapsed_s [s])."""
    return RunRecord(
        run_id=task.run_id,
        index=task.index,
        seed=task.seed,
        params=dict(task.params),
        status=status,
        error=error,
        metrics=metrics,
        elapsed_s=elapsed_s,
    )


def execute_run(task: RunTask) -> RunRecord:
    """Run one task in this process and return its record (never raises for a failed run)."""
    from da3c_opt.sweep.spec import import_modules
    from da3c_opt.sweep.targets import get_target

    t0 = time.perf_counter()
    try:
        import_modules(task.imports)
        target = get_target(task.target)
        out = target.run(dict(task.config), task.seed)
        metrics: dict[str, float] = {}
        for name in task.metrics:
            if name not in out:
                raise Da3cError(f"target {task.target!r} returned no metric {name!r}")
            value = float(out[name])
            if not math.isfinite(value):
                raise Da3cError(f"metric {name!r} is not finite ({value})")
            metrics[name] = value
    except Exception as exc:  # a failed run is recorded, never raised
        return failed_record(task, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
    return _record(task, "ok", "", metrics, time.perf_counter() - t0)


__all__ = [
    "MAX_ERROR_CHARS",
    "RunRecord",
    "RunTask",
    "SweepBackendError",
    "execute_run",
    "failed_record",
    "one_line",
    "pool_worker_init",
    "stdout_to_stderr",
    "watch_parent",
    "worker_stdout_to_stderr",
]
