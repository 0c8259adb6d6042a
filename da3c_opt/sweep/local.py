"""Local executor: a spawn-based :class:`concurrent.futures.ProcessPoolExecutor`.

Workers are started with the ``spawn`` method (safe with pinocchio, CasADi, PyBullet and on every
OS); each imports da3c_opt once and runs many tasks, so the robot models and compiled code
caches are reused across the runs of a worker. Results come back in the order runs finish and
are handed to ``on_record`` at once (the caller writes and flushes the table row).

At most ``2 × workers`` tasks are in flight at a time, so results stream back and a huge sweep is
not queued in memory at once.

A worker that dies (a segfault in native code, an out-of-memory kill) breaks the pool and every
task in flight with it. Those tasks are then run again one at a time in a one-worker pool: the
one whose worker dies again is recorded as failed ("worker process died"), the others get their
real results; then the sweep goes on with a fresh pool.

Workers die with the driver: each watches its parent (:func:`~da3c_opt.sweep.execute.watch_parent`:
``PR_SET_PDEATHSIG`` on Linux, and a polling thread), so a driver killed even by SIGKILL leaves
no worker behind; on an exception in the driver (SIGINT, and SIGTERM in the ``da3c`` command)
the workers are terminated at once, not left to finish their runs.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from da3c_opt.sweep.execute import (
    RunRecord,
    RunTask,
    SweepBackendError,
    execute_run,
    failed_record,
    pool_worker_init,
)

#: tasks in flight per worker
IN_FLIGHT_PER_WORKER = 2
#: the driver's longest wait [s] between two looks at its signals: a SIGINT the kernel hands to
#: another thread (the pool's manager or feeder thread) only sets a flag that the main thread
#: reads when it wakes, and a wait without a timeout would not wake until a run finished
SIGNAL_POLL_S = 0.25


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


def _result(fut: Future[RunRecord], task: RunTask) -> RunRecord:
    """The record of a finished future (BrokenProcessPool propagates)."""
    try:
        return fut.result()
    except BrokenProcessPool:
        raise
    except Exception as exc:  # e.g. a record that cannot be unpickled
        return failed_record(task, f"{type(exc).__name__}: {exc}")


def _suspects(
    in_flight: dict[Future[RunRecord], RunTask], on_record: Callable[[RunRecord], None]
) -> list[RunTask]:
    """After the pool broke: record the runs that did finish, return the others (by index)."""
    rest: list[RunTask] = []
    for fut, task in in_flight.items():
        if fut.done():
            try:
                on_record(_result(fut, task))
                continue
            except BrokenProcessPool:
                pass
        rest.append(task)
    return sorted(rest, key=lambda t: t.index)


def _new_pool(ctx: Any, workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=pool_worker_init, initargs=(os.getpid(),)
    )


def _kill_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel queued runs and terminate the workers (running runs included)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(timeout=5.0)
            if p.is_alive():  # pragma: no cover - ignores SIGTERM
                p.kill()


def _isolate(ctx: Any, suspects: list[RunTask], on_record: Callable[[RunRecord], None]) -> None:
    """Run each suspect alone; a task whose worker dies is recorded as failed."""
    pool = _new_pool(ctx, 1)
    try:
        for task in suspects:
            fut = pool.submit(execute_run, task)
            while not fut.done():
                wait([fut], SIGNAL_POLL_S)
            try:
                record = _result(fut, task)
            except BrokenProcessPool:
                record = failed_record(task, "worker process died while running this run")
                pool.shutdown(wait=True)
                pool = _new_pool(ctx, 1)
            on_record(record)
    except BaseException:
        _kill_pool(pool)
        raise
    pool.shutdown(wait=True, cancel_futures=True)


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
    ctx = multiprocessing.get_context("spawn")
    queue = deque(tasks)
    while queue:
        pool = _new_pool(ctx, n_workers)
        in_flight: dict[Future[RunRecord], RunTask] = {}
        suspects: list[RunTask] = []
        try:
            while queue or in_flight:
                broken = False
                while queue and len(in_flight) < IN_FLIGHT_PER_WORKER * n_workers:
                    task = queue.popleft()
                    try:
                        in_flight[pool.submit(execute_run, task)] = task
                    except BrokenProcessPool:
                        # a worker died between two submissions: this task never ran
                        queue.appendleft(task)
                        broken = True
                        break
                if broken:
                    suspects = _suspects(in_flight, on_record)
                    break
                done, _ = wait(list(in_flight), SIGNAL_POLL_S, return_when=FIRST_COMPLETED)
                try:
                    for fut in done:
                        record = _result(fut, in_flight[fut])
                        del in_flight[fut]
                        on_record(record)
                except BrokenProcessPool:
                    suspects = _suspects(in_flight, on_record)
                    break
        except BaseException:
            _kill_pool(pool)
            raise
        pool.shutdown(wait=True)
        if suspects:
            _isolate(ctx, suspects, on_record)


__all__ = ["IN_FLIGHT_PER_WORKER", "SIGNAL_POLL_S", "check_workers", "default_workers", "run_local"]
