"""A reaper for the processes of a local Ray instance: they are stopped when the driver dies,
even by SIGKILL.

Ray's own fate sharing stops the GCS, the raylet and the workers when the driver is killed, but
Ray 2.61 leaves its dashboard agent and runtime-env agent running (re-parented to init). So after
starting a local instance, the driver records every process below it (pid and start time, from
``/proc``, Linux only) and starts this module as a detached process (``python -m
da3c_opt.sweep.reaper DRIVER_PID PID:START ...``). It polls the driver every
:data:`POLL_INTERVAL` s; once the driver is gone it sends SIGKILL to each recorded process that
still has the same start time (a pid reused by an unrelated process is left alone), then exits.
A normal end of the sweep stops the reaper first (:func:`stop_reaper`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: seconds between two checks of the driver
POLL_INTERVAL = 0.5


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of ``pid``, or None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """pid → start time of every live process below ``root`` (Linux; empty elsewhere)."""
    children: dict[int, list[int]] = {}
    starts: dict[int, int] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return {}
    for name in entries:
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                children.setdefault(st[0], []).append(int(name))
                starts[int(name)] = st[1]
    out: dict[int, int] = {}
    todo = [root]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out[c] = starts[c]
                todo.append(c)
    return out


def start_reaper(driver: int, processes: dict[int, int]) -> subprocess.Popen[bytes] | None:
    """Start the detached reaper of ``processes`` (pid → start time); None when there are none
    or it cannot start."""
    if not processes or not sys.platform.startswith("linux"):
        return None
    args = [f"{pid}:{start}" for pid, start in sorted(processes.items())]
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "da3c_opt.sweep.reaper", str(driver), *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # not in the driver's process group: survives Ctrl-C
        )
    except OSError:  # pragma: no cover
        return None


def stop_reaper(reaper: subprocess.Popen[bytes] | None) -> None:
    """Stop a reaper after a normal shutdown."""
    if reaper is None:
        return
    with contextlib.suppress(OSError):
        reaper.kill()
    with contextlib.suppress(Exception):
        reaper.wait(timeout=5.0)


def _reap(driver: int, processes: dict[int, int]) -> None:
    while _stat(driver) is not None:
        time.sleep(POLL_INTERVAL)
    for pid, start in processes.items():
        st = _stat(pid)
        if st is not None and st[1] == start:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def main(argv: list[str]) -> int:
    driver = int(argv[0])
    processes = {int(a): int(b) for a, b in (x.split(":") for x in argv[1:])}
    _reap(driver, processes)
    return 0


if __name__ == "__main__":  # pragma: no cover - run as a separate process
    sys.exit(main(sys.argv[1:]))
