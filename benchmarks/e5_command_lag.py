"""How much command lag the E5 loop tolerates, with and without the robot nodes' lag
compensation, and with each adaptation law: :func:`da3c_opt.runtime.lag_e5.simulate`
(deterministic, no transport; its docstring defines the modes).

    python benchmarks/e5_command_lag.py LAG SECONDS [GAMMA_X] [MODE] [HERR] [LAW]
    python benchmarks/e5_command_lag.py laws [SECONDS]

The first form prints one line: the mean |ẋ − ẋ_des| (x, y) [m/s] over the run, or the time
and error of the first failure, the number of capability updates whose bias exceeded τmax,
the largest |gain| of K_x and K_f, and the CPU time. LAW is a name of
:data:`~da3c_opt.control.adaptation.ADAPTATIONS` with optional parameters,
``name:key=value,...`` (``e_mod:nu=10``, ``robust:leak_window=none``: the robust law with
its leak always on). The study of docs/decentralized.md (E5 section) is this script for LAG
in 0, 1, 2, 4, modes none and predict, 20 s, and the sensitivity rows it lists; the second
form prints the laws table of that section (:data:`LAWS` x lag, both modes; slow: about 40
runs of 5-25 s CPU each).
"""

from __future__ import annotations

import sys
import time
from typing import Any

#: the laws of the study (LAW strings of the module docstring)
LAWS = (
    "paper",
    "projection",
    "sigma",
    "e_mod",
    "normalized",
    "robust",
    "robust:leak_window=none",
)


def parse_law(text: str) -> Any:
    """The :class:`~da3c_opt.control.adaptation.AdaptationLaw` of a LAW string: its name,
    then ``sigma``, ``nu``, ``kappa``, ``leak_window`` (a number or ``none``) and ``K_x``
    (the projection box's K_x bound, the other blocks' defaults)."""
    from da3c_opt.control.adaptation import AdaptationLaw, GainBounds
    from da3c_opt.errors import InvalidInputError

    name, _, rest = text.partition(":")
    changes: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq or key not in ("sigma", "nu", "kappa", "leak_window", "K_x"):
            raise InvalidInputError(
                "LAW", "name:key=value, key sigma|nu|kappa|leak_window|K_x", text
            )
        if key == "K_x":
            changes["bounds"] = GainBounds(K_x=float(value))
        else:
            changes[key] = None if value.lower() == "none" else float(value)
    return AdaptationLaw.named(name, **changes)


def run(
    lag: int,
    seconds: float,
    gamma_x: float = 6000.0,
    mode: str = "none",
    herr: int = 0,
    law: str = "paper",
) -> str:
    """One line for :func:`simulate`."""
    from da3c_opt.runtime.lag_e5 import simulate

    cpu = time.process_time()
    r = simulate(lag, seconds, gamma_x, mode, herr, parse_law(law))
    cpu = time.process_time() - cpu
    g = r["max_gains"]
    head = f"lag {lag} gamma_x {gamma_x:g} mode {mode} herr {herr} law {law}:"
    tail = (
        f" (bias > tau_max at {r['collapsed']} capability updates; max |K_x| {g['K_x']:.3g},"
        f" |K_f| {g['K_f']:.3g}; CPU {cpu:.1f} s)"
    )
    if r["failed_at"] is not None:
        return f"{head} fails at t = {r['failed_at']:.3f} s ({r['error']}){tail}"
    dx, dy = r["mean_abs_deviation"]
    return f"{head} mean |dev| (x, y) = {dx:.4f}, {dy:.4f} m/s{tail}"


def laws_table(seconds: float = 20.0) -> None:
    """Print the laws x lag table (modes none / predict) with the paper's γ_x = 6000."""
    for law in LAWS:
        for lag in (0, 1, 2, 4):
            for mode in ("none",) if lag == 0 else ("none", "predict"):
                print(run(lag, seconds, 6000.0, mode, 0, law), flush=True)


if __name__ == "__main__":
    a = sys.argv[1:]
    if a and a[0] == "laws":
        laws_table(float(a[1]) if len(a) > 1 else 20.0)
    else:
        print(
            run(
                int(a[0]),
                float(a[1]),
                float(a[2]) if len(a) > 2 else 6000.0,
                a[3] if len(a) > 3 else "none",
                int(a[4]) if len(a) > 4 else 0,
                a[5] if len(a) > 5 else "paper",
            )
        )
