"""E5's fast path (the stack's kernels, plain-float state reads, trusted observations) with
each engine: robot by robot in Python (``engine="python"``), the motion laws in one generated-C
call per step (``"motion"``), the controllers with their exchange too (``"generated"``, the
default), equals the same configuration run through the validated public functions
(``run_e5(..., validated=True)``): every log array within 1e-9, the same bus traffic.

1 s simulated per configuration (the validated run shared by the engines), with the
capability and the null-space tracking recomputed often enough that both are exercised many
times."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.experiments.e5 import E5Config, run_e5  # noqa: E402

TOL = 1e-9
#: configurations: the built-in scenario (the paper's team and gains), the ability-agnostic
#: baseline on a lossy bus, robot C (admittance) switched off mid-run, robot A (an arm)
#: switched off mid-run on a lossy bus (the others saturate and publish: messages dropped)
CASES = {
    "paper": {},
    "agnostic_lossy_bus": {"aware": False, "bus_drop": 0.3, "seed": 3},
    "shutdown": {"shutdown": ("C", 0.25)},
    "shutdown_arm_lossy_bus": {"shutdown": ("A", 0.5), "bus_drop": 0.3, "seed": 3},
}


def _log_arrays(result) -> dict[str, np.ndarray]:
    out = {k: getattr(result, k) for k in ("position", "velocity", "xdot_ref", "pos_ref")}
    for rb in result.robots:
        for f in fields(rb):
            v = getattr(rb, f.name)
            if isinstance(v, np.ndarray):
                out[f"{rb.label}.{f.name}"] = v
    return out


_VALIDATED: dict[str, object] = {}


def _config(case: str) -> E5Config:
    return replace(
        E5Config(duration=1.0), manipulability_every=10, capability_every=4, **CASES[case]
    )


@pytest.mark.parametrize("engine", ["python", "motion", "generated"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_fast_path_equals_validated_path(case, engine):
    cfg = _config(case)
    fast = run_e5(cfg, engine=engine)
    if case not in _VALIDATED:  # one validated run per configuration (the same process)
        _VALIDATED[case] = run_e5(cfg, validated=True)
    slow = _VALIDATED[case]
    a, b = _log_arrays(fast), _log_arrays(slow)
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        assert x.shape == y.shape, key
        assert np.all(np.isfinite(x)), key
        assert np.allclose(x, y, rtol=TOL, atol=TOL), (key, float(np.max(np.abs(x - y))))
    assert fast.messages == slow.messages and fast.bytes == slow.bytes
    if case.startswith("shutdown"):  # the exchange is exercised: deficiencies are published
        assert slow.messages > 0
    assert fast.notes == slow.notes
    # the run does something: the object moves and forces are transmitted
    assert np.max(np.abs(fast.velocity[:, :2])) > 1e-3
    assert min(np.max(np.abs(rb.F_measured)) for rb in fast.robots) > 0.1


def test_generated_engine_follows_a_binding_capability():
    """With the force cap raised to 1e4 N, F_kmax is set by the joints' torque limits and the
    dynamics bias and changes at every capability update (in the other configurations it sits
    at its 10 N cap): the generated engine's compiled team capability, recomputed every
    ``capability_every`` steps, logs the validated path's F_kmax and forces within 1e-9."""
    base = E5Config(duration=0.5)
    robots = tuple(replace(s, f_max=1e4) for s in base.robots)
    cfg = replace(base, robots=robots, manipulability_every=10, capability_every=4)
    fast, slow = run_e5(cfg, engine="generated"), run_e5(cfg, validated=True)
    a, b = _log_arrays(fast), _log_arrays(slow)
    for key in a:
        assert np.allclose(a[key], b[key], rtol=TOL, atol=TOL), key
    for rb in fast.robots:  # the limit moves between updates and stays below the cap
        assert np.all(rb.F_kmax < 1e4) and np.ptp(rb.F_kmax[:, 0]) > 1.0


def test_float_rewrites_keep_numpys_answers():
    """The loop's float rewrites give NumPy's answer, NaN included: the computed-torque ratio
    max |τ_i| / τmax_i and the divergence guard's maxima (random and non-finite inputs)."""
    from da3c_opt.control.computed_torque import ComputedTorqueController, ComputedTorqueGains
    from da3c_opt.control.guards import FORCE_FACTOR, check_force
    from da3c_opt.errors import DivergenceError
    from da3c_opt.robots import load

    rng = np.random.default_rng(7)
    robot = load("iiwa14")
    ct = ComputedTorqueController(robot, ComputedTorqueGains.paper())
    for bad in (False, True):
        q = robot.q_home + 0.1 * rng.standard_normal(7)
        dq = rng.standard_normal(7)
        J = robot.jacobian(q)[:3]
        if bad:  # one torque NaN, not the first: a plain max() of floats would skip it
            J[:, 5] = np.nan
        cmd = ct._command(q, dq, q, dq, np.zeros(7), rng.standard_normal(3), J)
        expected = float((np.abs(cmd.tau) / robot.tau_max).max())
        if bad:
            assert np.isnan(expected) and np.isnan(cmd.limit_ratio)
        else:
            assert cmd.limit_ratio == expected
    for _ in range(200):
        F = rng.standard_normal(2) * 10.0 ** rng.uniform(-2, 5)
        F_max = np.abs(rng.standard_normal(2)) * 10.0 ** rng.uniform(-2, 2) + 1e-3
        diverged = float(np.max(np.abs(F))) > FORCE_FACTOR * float(np.max(F_max))
        try:
            check_force("A", 0.0, F, F_max)
            raised = False
        except DivergenceError:
            raised = True
        assert raised == diverged
    with pytest.raises(DivergenceError):  # a NaN limit: NumPy's max is NaN, nothing passes
        check_force("A", 0.0, np.array([1.0, 1.0]), np.array([10.0, np.nan]))
