"""Ray executor: the runs of a sweep as Ray tasks, on a cluster or on a local Ray instance.

- ``address=None``: a new local Ray instance with ``num_cpus = workers`` (no dashboard, worker
  logs not forwarded; ``ray.init(address="local")``, so an existing cluster on this machine or
  ``RAY_ADDRESS`` is not used), shut down at the end.
- ``address="HOST:PORT"`` (the GCS address printed by ``ray start --head``), ``"ray://HOST:PORT"``
  (Ray client) or ``"auto"``: an existing cluster; the address is probed with a TCP connection
  first, so an unreachable cluster fails with :class:`SweepBackendError` before any run.

Every cluster node needs da3c_opt (and the modules of the spec's ``imports``) installed in the
Python that Ray runs. Each task reserves one CPU; at most ``2 × workers`` tasks are in flight
(``workers`` defaults to the cluster's CPU count), so results stream back and are written as they
finish. A task whose worker dies is recorded as failed with Ray's message (Ray's own retry is
disabled so that no run is done twice).

Exposure (see ``docs/security.md``): a local instance listens on several TCP ports on all
interfaces (GCS, raylet, object manager, workers; Ray replaces a loopback node address by a
reachable one, so it cannot be bound to 127.0.0.1), and anyone who reaches a Ray port can run
code. Ray (2.61, the version tested) protects its ports with token authentication by default
(token in ``~/.ray/auth_token``, mode 0600; ``RAY_AUTH_MODE=disabled`` turns it off: don't).
The local instance runs without dashboard and lives only as long as the sweep: it is shut down
at the end and on an exception (SIGINT, and SIGTERM in the ``da3c`` command), and a detached
reaper (:mod:`da3c_opt.sweep.reaper`) kills what is left of it when the driver is killed.

Ray is an optional dependency: ``pip install da3c_opt[ray]``.
"""

from __future__ import annotations

import os
import socket
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from da3c_opt.sweep.execute import (
    RunRecord,
    RunTask,
    SweepBackendError,
    execute_run,
    failed_record,
    worker_stdout_to_stderr,
)

#: seconds to wait for a TCP connection to a Ray address
PROBE_TIMEOUT = 5.0


def ray_available() -> bool:
    """True when the ``ray`` package can be imported."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SweepBackendError(
            "backend 'ray' needs the ray package: pip install 'da3c_opt[ray]'", "ray"
        ) from None
    return ray


def parse_address(address: str) -> tuple[str, int] | None:
    """(host, port) of ``HOST:PORT`` or ``ray://HOST:PORT``; ``None`` for ``"auto"``.

    Raises:
        SweepBackendError: not of one of these forms.
    """
    if address == "auto":
        return None
    text = address[len("ray://") :] if address.startswith("ray://") else address
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepBackendError(
            f"address: expected HOST:PORT, ray://HOST:PORT or auto, got {address!r}",
            "ray",
            address,
        )
    return host.strip("[]"), int(port)


def resolve_auto() -> str:
    """The cluster ``"auto"`` means: ``RAY_ADDRESS``, else the address ``ray start`` recorded
    in ``<tmp>/ray/ray_current_cluster``.

    Raises:
        SweepBackendError: neither exists (no cluster was started on this machine).
    """
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if env and env != "auto":
        return env
    record = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    try:
        text = record.read_text().strip()
    except OSError:
        text = ""
    if not text:
        raise SweepBackendError(
            "address 'auto': no Ray cluster found on this machine (RAY_ADDRESS unset, no "
            f"{record}); start one with 'ray start --head' or pass HOST:PORT",
            "ray",
            "auto",
        )
    return text.splitlines()[0].strip()


def probe_address(address: str, timeout: float = PROBE_TIMEOUT) -> None:
    """Check that a TCP connection to the Ray address can be opened (``"auto"`` is resolved
    with :func:`resolve_auto` first).

    Raises:
        SweepBackendError: the address is malformed or nothing answers there.
    """
    hp = parse_address(address)
    if hp is None:
        resolved = resolve_auto()
        hp = parse_address(resolved)
        if hp is None:  # pragma: no cover - RAY_ADDRESS=auto is handled in resolve_auto
            return
        address = f"auto = {resolved}"
    try:
        with socket.create_connection(hp, timeout=timeout):
            pass
    except OSError as exc:
        raise SweepBackendError(
            f"cannot reach a Ray cluster at {address!r} ({exc}); start one with "
            "'ray start --head' and pass the address it prints",
            "ray",
            address,
        ) from None


def connect(address: str | None, workers: int | None) -> bool:
    """Initialise Ray (unless it already is); returns True when this call started it."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": True}
    if address is None:
        # "local": always a new instance, even if a cluster runs here or RAY_ADDRESS is set
        kwargs.update(address="local", num_cpus=workers, include_dashboard=False)
    else:
        probe_address(address)
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except Exception as exc:
        raise SweepBackendError(
            f"ray.init failed{'' if address is None else f' for address {address!r}'}: "
            f"{type(exc).__name__}: {exc}",
            "ray",
            address,
        ) from None
    return True


def _ray_task(task: RunTask) -> RunRecord:
    """:func:`execute_run` in a Ray worker, its stdout sent to stderr (Ray worker log)."""
    worker_stdout_to_stderr()
    return execute_run(task)


def run_ray(
    tasks: Sequence[RunTask],
    on_record: Callable[[RunRecord], None],
    workers: int | None = None,
    address: str | None = None,
    shutdown: bool = True,
) -> None:
    """Run ``tasks`` as Ray tasks, calling ``on_record`` as each finishes.

    Args:
        tasks: the runs to do.
        on_record: called in this process with each finished run's record.
        workers: CPUs of a local instance / tasks run at once (default: the cluster's CPUs).
        address: Ray address (``None`` = start a local instance).
        shutdown: shut Ray down at the end when this call started it.
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise SweepBackendError(f"workers: expected an integer >= 1, got {workers!r}", "ray")
    ray = _import_ray()
    started = connect(address, workers)
    reaper = None
    if started and address is None:
        from da3c_opt.sweep.reaper import descendants, start_reaper

        reaper = start_reaper(os.getpid(), descendants(os.getpid()))
    try:
        if not tasks:
            return
        slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        todo = list(tasks)[::-1]
        in_flight: dict[Any, RunTask] = {}
        try:
            while todo or in_flight:
                while todo and len(in_flight) < 2 * slots:
                    task = todo.pop()
                    in_flight[remote.remote(task)] = task
                done, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in done:
                    task = in_flight.pop(ref)
                    try:
                        record = ray.get(ref)
                    except Exception as exc:  # worker died, task error outside execute_run
                        record = failed_record(task, f"{type(exc).__name__}: {exc}")
                    on_record(record)
        except BaseException:
            for ref in in_flight:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started and shutdown:
            ray.shutdown()
            from da3c_opt.sweep.reaper import stop_reaper

            stop_reaper(reaper)


__all__ = [
    "connect",
    "parse_address",
    "probe_address",
    "ray_available",
    "resolve_auto",
    "run_ray",
]
