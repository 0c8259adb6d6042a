"""Shared fixtures and helpers for the test-suite."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest
from hypothesis import settings

# CI runs a fixed, reproducible set of examples; locally hypothesis explores new ones each run
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

# generated C code goes to a per-run cache unless the user set one
os.environ.setdefault("DA3C_CACHE", os.path.join(tempfile.gettempdir(), "da3c_test_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")


def random_problem(rng: np.random.Generator, m: int, n: int, bias_frac: float = 0.6):
    """Random well-conditioned (J, tau_max, bias) with |bias| < bias_frac * tau_max."""
    J = rng.normal(size=(m, n))
    tau = rng.uniform(0.5, 5.0, size=n)
    bias = rng.uniform(-bias_frac, bias_frac, size=n) * tau
    return J, tau, bias


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
