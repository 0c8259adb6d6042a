"""Local executor: a spawn-based :class:`concurrent.futures.ProcessPoolExecutor`.

Workers are started with the ``spawn`` method (safe with pinocchio, CasADi, PyBullet and on every
OS); each imports da3c_opt once and runs many tasks, so the robot models and compiled code
caches are reused across the runs of a worker. Results come back in the order runs finish and
are handed to ``on_record`` at once (the caller writes and flushes the table row).

A worker that dies (a segfault in native code, an out-of-memory kill) breaks the pool: the pool
is restarted and the unfinished tasks are submitted again; a task that was in flight during
:data:`MAX_CRASHES` pool failures is recorded as failed ("worker process died") rather than
retried forever.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from da3c_opt.sweep.execute import RunRecord, RunTask, SweepBackendError, execute_run, failed_record

#: pool failures a task may be caught in before it is recorded as failed
MAX_CRASHES = 2


def default_workers() -> int:
    """``os.cpu_count()`` (1 when unknown)."""
    return os.cpu_count() or 1


def check_workers(workers: int | None) -> int:
    """A valid worker count (default :func:`default_workers`)."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepBackendError(f"workers: expected an integer >= 1, got {workers!r}", "local")
    return workers


def run_local(
    tasks: Sequence[RunTask],
    on_record: Callable[[RunRecord], None],
    workers: int | None = None,
) -> None:
    """Run ``tasks`` on a local process pool, calling ``on_record`` as each finishes.

    Args:
        tasks: the runs to do.
        on_record: called in this process with each finished run's record.
        workers: number of worker processes (default ``os.cpu_count()``).
    """
    n_workers = min(check_workers(workers), max(1, len(tasks)))
    if not tasks:
        return
    ctx = multiprocessing.get_context("spawn")
    crashes: dict[int, int] = {}
    remaining = list(tasks)
    while remaining:
        pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx)
        futures: dict[Future[RunRecord], RunTask] = {}
        broken: list[RunTask] = []
        try:
            for task in remaining:
                futures[pool.submit(execute_run, task)] = task
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = futures[fut]
                    try:
                        record = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    except Exception as exc:  # e.g. a record that cannot be unpickled
                        record = failed_record(task, f"{type(exc).__name__}: {exc}")
                    on_record(record)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        remaining = []
        for task in broken:
            crashes[task.index] = crashes.get(task.index, 0) + 1
            if crashes[task.index] >= MAX_CRASHES:
                on_record(failed_record(task, "worker process died while running this run"))
            else:
                remaining.append(task)
        remaining.sort(key=lambda t: t.index)


__all__ = ["MAX_CRASHES", "check_workers", "default_workers", "run_local"]
