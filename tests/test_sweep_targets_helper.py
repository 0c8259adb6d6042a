"""Sweep targets used by the sweep tests (imported through a spec's ``imports``; no tests here).

- ``slow_echo``: sleeps ``delay`` [s] (so a sweep can be killed midway), then returns metrics
  that are exact functions of the parameters and the run seed; fails when ``x > fail_above``;
  ``crash = true`` kills its worker process (os._exit), as a segfault in native code would.
"""

from __future__ import annotations

import os
import time
from typing import Any

from da3c_opt.errors import Da3cError
from da3c_opt.sweep.targets import Param, SweepTarget, register_target


def echo_metrics(config: dict[str, Any], seed: int) -> dict[str, float]:
    """The metrics ``slow_echo`` returns (ground truth for the tests)."""
    return {"y": 2.0 * config["x"] + config["k"], "seed_mod": float(seed % 1000)}


def _run(config: dict[str, Any], seed: int) -> dict[str, float]:
    if config["crash"]:
        os._exit(3)
    time.sleep(config["delay"])
    if config["x"] > config["fail_above"]:
        raise Da3cError(f"x = {config['x']} is above fail_above = {config['fail_above']}")
    return echo_metrics(config, seed)


SLOW_ECHO = register_target(
    SweepTarget(
        name="slow_echo",
        description="test target: sleeps, echoes its parameters",
        defaults={"x": 0.0, "k": 0, "delay": 0.0, "fail_above": 1e9, "crash": False},
        parameters={
            "x": Param(float),
            "k": Param(int, low=0),
            "delay": Param(float, low=0.0, unit="s"),
            "fail_above": Param(float),
            "crash": Param(bool),
        },
        metrics=("y", "seed_mod"),
        run=_run,
    ),
    replace=True,
)


def start_slow_sweep(tmp_path: Any, *options: str, stderr: Any = None) -> Any:
    """``da3c sweep`` of slow_echo runs (60 s each) as a subprocess in its own session."""
    import subprocess
    import sys
    from pathlib import Path

    here = str(Path(__file__).resolve().parent)
    spec = Path(tmp_path) / "slow.toml"
    spec.write_text(
        'target = "slow_echo"\nimports = ["test_sweep_targets_helper"]\nsamples = 6\n'
        "[base]\ndelay = 60.0\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([here, os.environ.get("PYTHONPATH", "")]))
    from conftest import SIGINT_DEFAULT  # the tests send SIGINT: start it as a foreground job

    cmd = [*SIGINT_DEFAULT, sys.executable, "-m", "da3c_opt", "sweep", str(spec), "--workers", "2"]
    cmd += list(options)
    cmd += ["--allow-imports", "--out", str(Path(tmp_path) / "o"), "--no-plot", "--no-progress"]
    return subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL if stderr is None else stderr,
        start_new_session=True,
    )
