"""Shared fixtures and helpers for the test-suite."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

# CI runs a fixed, reproducible set of examples; locally hypothesis explores new ones each run
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

os.environ.setdefault("MPLBACKEND", "Agg")


#: test modules that take the longest (measured), started first so that the parallel workers
#: (pytest-xdist, ``--dist loadfile``) do not end on one long module; the rest keep their order
SLOW_FIRST = (
    "test_reliability_cli.py",
    "test_faults.py",
    "test_control_adaptive.py",
    "test_recorded_outputs.py",
    "test_sweep_run.py",
    "test_team_capability.py",
    "test_capability_backends.py",
    "test_edges_and_cli_lines.py",
    "test_e5_fast.py",
    "test_safety_property.py",
    "test_evaluation_compare.py",
    "test_e3.py",
    "test_sweep_ray.py",
    "test_reliability_campaigns.py",
    "test_generated_polytope.py",
    "test_generated_laws.py",
    "test_manipulability_jacobian.py",
    "test_generated_bus.py",
    "test_e1.py",
    "test_sweep_hardening.py",
)


#: modules started last: real-time multi-process team runs, least disturbed once the other
#: worker has (nearly) finished (under load a node's first force can come late)
LAST = ("test_runtime_team.py",)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    rank.update({name: len(SLOW_FIRST) + 1 + i for i, name in enumerate(LAST)})
    # stable sort: every other module keeps its place, after SLOW_FIRST and before LAST
    items.sort(key=lambda it: rank.get(it.path.name, len(SLOW_FIRST)))


@pytest.fixture(scope="session", autouse=True)
def _private_codegen_cache(tmp_path_factory: pytest.TempPathFactory):
    """Generated C code goes to a private cache of this test run (never a fixed shared path),
    one for all the run's parallel workers (each compiled function is built once; the cache
    writes atomically); subprocesses started by the tests inherit it through the environment."""
    old = os.environ.get("DA3C_CACHE")
    if os.environ.get("PYTEST_XDIST_WORKER"):  # the run's base directory, above the workers'
        path = tmp_path_factory.getbasetemp().parent / "codegen_cache"
        path.mkdir(mode=0o700, exist_ok=True)
    else:
        path = tmp_path_factory.mktemp("codegen_cache")
    path.chmod(0o700)
    os.environ["DA3C_CACHE"] = str(path)
    yield path
    if old is None:
        os.environ.pop("DA3C_CACHE", None)
    else:
        os.environ["DA3C_CACHE"] = old


def random_problem(rng: np.random.Generator, m: int, n: int, bias_frac: float = 0.6):
    """Random well-conditioned (J, tau_max, bias) with |bias| < bias_frac * tau_max."""
    J = rng.normal(size=(m, n))
    tau = rng.uniform(0.5, 5.0, size=n)
    bias = rng.uniform(-bias_frac, bias_frac, size=n) * tau
    return J, tau, bias


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def tgkill(pid: int, tid: int, sig: int) -> None:
    """Send ``sig`` to one thread ``tid`` of process ``pid`` (Linux ``tgkill``)."""
    import ctypes
    import platform

    number = {"x86_64": 234, "aarch64": 131}.get(platform.machine())
    if number is None:
        pytest.skip(f"tgkill's syscall number on {platform.machine()} not known here")
    if ctypes.CDLL(None, use_errno=True).syscall(number, pid, tid, sig) != 0:
        raise OSError(ctypes.get_errno(), "tgkill")


#: argv prefix that runs a command with SIGINT at its default action, as a shell runs a
#: foreground job: a suite started in the background (``pytest &``) ignores SIGINT, and its
#: children would inherit that (Python then keeps SIGINT ignored: no KeyboardInterrupt)
SIGINT_DEFAULT = [
    sys.executable,
    "-c",
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "os.execv(sys.argv[1], sys.argv[1:])",
]


@contextlib.contextmanager
def ended(proc: Any) -> Iterator[Any]:
    """Yield the ``subprocess.Popen`` ``proc`` (started with ``start_new_session=True``); after
    the block, kill its process group if it still runs and close its stderr pipe."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if proc.stderr:
            proc.stderr.close()
