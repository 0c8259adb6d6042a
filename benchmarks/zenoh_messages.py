"""What a message costs a 500 Hz node over zenoh on loopback: CPU per step of one publisher
process (puts per step) and of subscriber processes (each a 2 ms paced loop), with the
subscriber taking samples by callback (what the runtime's transport does: the arrival time is
stamped on zenoh's thread) or from a FIFO channel drained at each step.

    python benchmarks/zenoh_messages.py SECONDS

prints, for each case (subscribers, handler, messages per step), the publisher's process CPU
per step, its loop thread's CPU in ``put`` per step, and each subscriber's process CPU per step
[µs], all in the same run; ``msgs 0`` is the cost of the paced loops alone. Every process uses
the runtime's zenoh settings (``da3c_opt.runtime.zenoh_transport``: peer mode, 127.0.0.1,
multicast scouting off, low-latency unicast). CPU time, not wall time: meaningful on a loaded
machine (report the load with it).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections import deque
from typing import Any

DT = 0.002
CASES = [(1, "callback", 0), (1, "callback", 1), (1, "channel", 1), (1, "callback", 3)]
CASES += [(1, "channel", 3), (2, "callback", 1), (2, "channel", 1)]


def _session(port: int, connect: list[int]) -> Any:
    from da3c_opt.runtime.zenoh_transport import ZenohTransport

    return ZenohTransport([f"tcp/127.0.0.1:{port}"], [f"tcp/127.0.0.1:{p}" for p in connect])


def _paced(seconds: float, body: Any) -> int:
    t0, k = time.monotonic(), 0
    while time.monotonic() < t0 + seconds:
        k += 1
        slot = t0 + k * DT
        now = time.monotonic()
        if now < slot:
            time.sleep(slot - now)
        body()
    return k


def subscriber(port: int, connect: list[int], handler: str, seconds: float) -> None:
    import zenoh

    tr = _session(port, connect)
    q: deque[tuple[int, bytes]] = deque()
    poll: Any = lambda: None  # noqa: E731
    if handler == "callback":
        tr.subscribe("bench/*/x", lambda k, d: q.append((time.time_ns(), d)))
    else:
        sub = tr._session.declare_subscriber("bench/*/x", zenoh.handlers.FifoChannel(1024))
        recv = sub.try_recv

        def poll() -> None:
            while (m := recv()) is not None:
                q.append((time.time_ns(), m.payload.to_bytes()))

    print("ready", flush=True)
    sys.stdin.readline()
    got = [0]

    def body() -> None:
        poll()
        got[0] += len(q)
        q.clear()

    c0 = time.process_time()
    steps = _paced(seconds, body)
    print(json.dumps({"cpu": time.process_time() - c0, "steps": steps, "n": got[0]}), flush=True)
    tr.close()


def publisher(port: int, n: int, seconds: float) -> None:
    tr = _session(port, [])
    data = b"x" * 140
    keys = [f"bench/p{i}/x" for i in range(n)]
    print("ready", flush=True)
    sys.stdin.readline()
    time.sleep(0.5)
    put = [0.0]

    def body() -> None:
        a = time.thread_time()
        for k in keys:
            tr.put(k, data)
        put[0] += time.thread_time() - a

    c0 = time.process_time()
    steps = _paced(seconds, body)
    print(json.dumps({"cpu": time.process_time() - c0, "steps": steps, "put": put[0]}), flush=True)
    tr.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def case(n_sub: int, handler: str, n_msg: int, seconds: float) -> str:
    """One case (module docstring) as a printed line."""
    pp, sps = _free_port(), [_free_port() for _ in range(n_sub)]
    me = [sys.executable, __file__]
    cmds = [[*me, "pub", str(pp), str(n_msg), str(seconds)]]
    for i, p in enumerate(sps):
        conn = json.dumps([pp, *sps[:i]])
        cmds.append([*me, "sub", str(p), conn, handler, str(seconds + 1.0)])
    procs = [
        subprocess.Popen(c, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for c in cmds
    ]
    try:
        for p in procs:
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        time.sleep(2.0)  # the sessions meet
        for p in procs:
            assert p.stdin is not None
            p.stdin.write("go\n")
            p.stdin.flush()
        res = [json.loads(p.stdout.readline()) for p in procs if p.stdout is not None]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    pub, subs = res[0], res[1:]
    st = pub["steps"]
    line = f"subs {n_sub} {handler:8s} msgs {n_msg}: pub {pub['cpu'] / st * 1e6:5.0f} us/step"
    line += f" (put {pub['put'] / st * 1e6:4.0f})"
    for s in subs:
        line += f", sub {s['cpu'] / s['steps'] * 1e6:5.0f} us/step ({s['n']} msgs)"
    return line


def main(argv: list[str]) -> int:
    if argv and argv[0] == "sub":
        subscriber(int(argv[1]), json.loads(argv[2]), argv[3], float(argv[4]))
        return 0
    if argv and argv[0] == "pub":
        publisher(int(argv[1]), int(argv[2]), float(argv[3]))
        return 0
    seconds = float(argv[0]) if argv else 5.0
    print(f"load average {os.getloadavg()[0]:.1f}")
    for n_sub, handler, n_msg in CASES:
        print(case(n_sub, handler, n_msg, seconds), flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
