"""The compiled chunk (da3c_opt/symbolic/chunk_driver.py: the inner step in a C loop, the bus's
delay line a ring buffer) against its specification, the interpreted ``mapaccum`` chunk of
team_step.build_chunk: same final state (delay line included) and the same outputs of the steps
run, for every number of steps used, with a chunk longer and shorter than the delay line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from da3c_opt.symbolic import codegen, step_cache, team_step
from da3c_opt.symbolic.team_step import TeamStepLayout

pytestmark = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")


def _layout(lag: int) -> TeamStepLayout:
    return TeamStepLayout(
        n_robots=2,
        n_centres=2,
        rbf_input=(0, 1),
        rbf_bias=True,
        aware=True,
        bus_lag=lag,
        bus_lossy=True,
    )


@pytest.mark.parametrize(("lag", "n"), [(3, 7), (5, 3), (0, 4)])
def test_the_compiled_chunk_equals_the_interpreted_one(
    lag: int, n: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    d = tmp_path / "cache"
    d.mkdir(mode=0o700)
    monkeypatch.setenv("DA3C_CACHE", str(d))
    monkeypatch.setattr(codegen, "_LOADED", {})
    layout = _layout(lag)
    compiled = step_cache.compiled_chunk(layout, n)
    assert step_cache.TIMES["hit"] is False
    truth = team_step.build_chunk(layout, n)
    rng = np.random.default_rng(lag)
    x0 = rng.normal(size=layout.n_state)
    U = rng.normal(size=(layout.n_input, n))
    U[3 : 3 + 4] = rng.uniform(size=(4, n))  # the keep flags: 0/1 per link and step
    U[3 : 3 + 4] = (U[3 : 3 + 4] > 0.3).astype(float)
    p = np.abs(rng.normal(size=layout.n_param)) + 0.1
    p[0] = 0.002  # dt [s]
    for used in range(n + 1):
        want = [np.asarray(v, dtype=float) for v in truth(x0, U, p, float(used))]
        got = [np.asarray(v, dtype=float) for v in compiled(x0, U, p, float(used))]
        assert np.isfinite(want[0]).all() and np.isfinite(want[1]).all()
        np.testing.assert_array_equal(got[0], want[0])  # the state, the delay line included
        np.testing.assert_array_equal(got[1][:, :used], want[1][:, :used])
        np.testing.assert_array_equal(got[1][:, used:], 0.0)  # steps not run: zeros
        if lag and used:  # the line moved: the test sees the ring buffer's order
            line = slice(layout.line_offset, layout.line_offset + layout.bus_lag * 10)
            assert not np.array_equal(got[0][line], x0[line])
