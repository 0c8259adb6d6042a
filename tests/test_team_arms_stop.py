"""An arm team whose capability becomes infeasible mid-run: the error says when, and a hook's
``stop_on_error`` keeps the steps done (no NaN, no untyped error)."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.errors import InfeasibleError
from da3c_opt.team.loop import TeamHooks, run
from da3c_opt.team.scenario import load_scenario
from da3c_opt.team.setup import build_setup

FAIL_AT = 7  # the arms' sample of step 7 raises


def _failing_setup():
    setup = build_setup(load_scenario("e3"), "with", duration=0.04, optimise=True)
    real = setup.arms.sample
    calls = {"n": 0}

    def sample(pose, xdot, dt):
        calls["n"] += 1  # the setup sampled step 0; call n samples step n
        if calls["n"] >= FAIL_AT:
            raise InfeasibleError("bias", "problem 0: the bias already exceeds the torque limits")
        return real(pose, xdot, dt)

    setup.arms.sample = sample
    return setup


def test_the_error_names_the_time() -> None:
    setup = _failing_setup()
    with pytest.raises(InfeasibleError) as exc:
        run(setup)
    assert exc.value.argument == f"arms at t = {FAIL_AT * setup.dt:.3f} s"
    assert "bias already exceeds" in str(exc.value)


def test_a_hook_keeps_the_steps_done() -> None:
    class Stop(TeamHooks):
        seen: list[tuple[int, float]] = []

        def stop_on_error(self, k, t, exc):
            self.seen.append((k, t))
            return True

    setup = _failing_setup()
    hook = Stop()
    r = run(setup, hooks=[hook])
    assert hook.seen == [(FAIL_AT, pytest.approx(FAIL_AT * setup.dt))]
    assert r.t.size == FAIL_AT  # steps 0 .. FAIL_AT - 1 logged
    assert np.all(np.isfinite(r.xdot)) and np.all(np.isfinite(r.tau))
