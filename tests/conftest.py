"""Shared fixtures and helpers for the test-suite."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

# CI runs a fixed, reproducible set of examples; locally hypothesis explores new ones each run
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def _private_codegen_cache(tmp_path_factory: pytest.TempPathFactory):
    """Generated C code goes to a private cache of this test run (never a fixed shared path);
    subprocesses started by the tests inherit it through the environment."""
    old = os.environ.get("DA3C_CACHE")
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
