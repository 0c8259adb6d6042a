"""How much command lag the E5 loop tolerates, with and without the robot nodes' lag
compensation: :func:`da3c_opt.runtime.lag_e5.simulate` (deterministic, no transport; its
docstring defines the modes).

    python benchmarks/e5_command_lag.py LAG SECONDS [GAMMA_X] [MODE] [HERR]

prints the mean |ẋ − ẋ_des| (x, y) [m/s] over the run, or the time and error of the first
failure, the number of capability updates whose bias exceeded τmax, and the CPU time. The
study of docs/decentralized.md (E5 section) is this script for LAG in 0, 1, 2, 4, modes none
and predict, 20 s, and the sensitivity rows it lists.
"""

from __future__ import annotations

import sys
import time


def run(
    lag: int, seconds: float, gamma_x: float = 6000.0, mode: str = "none", herr: int = 0
) -> str:
    """One line for :func:`simulate`."""
    from da3c_opt.runtime.lag_e5 import simulate

    cpu = time.process_time()
    r = simulate(lag, seconds, gamma_x, mode, herr)
    cpu = time.process_time() - cpu
    head = f"lag {lag} gamma_x {gamma_x:g} mode {mode} herr {herr}:"
    tail = f" (bias > tau_max at {r['collapsed']} capability updates; CPU {cpu:.1f} s)"
    if r["failed_at"] is not None:
        return f"{head} fails at t = {r['failed_at']:.3f} s ({r['error']}){tail}"
    dx, dy = r["mean_abs_deviation"]
    return f"{head} mean |dev| (x, y) = {dx:.4f}, {dy:.4f} m/s{tail}"


if __name__ == "__main__":
    a = sys.argv[1:]
    print(
        run(
            int(a[0]),
            float(a[1]),
            float(a[2]) if len(a) > 2 else 6000.0,
            a[3] if len(a) > 3 else "none",
            int(a[4]) if len(a) > 4 else 0,
        )
    )
