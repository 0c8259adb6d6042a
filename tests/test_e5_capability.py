"""E5's compiled team capability (:mod:`da3c_opt.symbolic.e5_capability`, called by
:class:`~da3c_opt.bullet.compiled_step.CompiledCapability`) against the stack's own
:meth:`~da3c_opt.bullet.stack.RobotStack.capability` (pinocchio's Jacobian and RNEA, then
``max_box``) on random states of the three E5 robots: where the cap f_max binds, where a joint's
torque limit binds (f_max raised), and where the bias exceeds the limits (no capability left:
the floor (1 + 1e-6) δ).

In the E5 runs F_kmax sits at its 10 N cap, so ``tests/test_e5_fast.py`` alone would not see a
wrong limit; this test does."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from da3c_opt.experiments.e5 import E5Config  # noqa: E402


@pytest.mark.parametrize("f_max", [10.0, 1e4])
@pytest.mark.parametrize("compiled", [False, True])
def test_team_capability_equals_the_stacks(f_max, compiled):
    """Every robot's base turned 0.3 rad off its built-in yaw (the built-in yaws are multiples
    of 90 degrees, where a wrong sign in the rotation would not show)."""
    from da3c_opt.bullet.compiled_step import CompiledCapability
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus

    cfg = E5Config()
    robots = tuple(replace(s, f_max=f_max, base_yaw=s.base_yaw + 0.3) for s in cfg.robots)
    cfg = replace(cfg, robots=robots)
    bus = CommunicationBus(receivers=[s.label for s in cfg.robots])
    rng = np.random.default_rng(5)
    kinds = {"cap": 0, "joint": 0, "none": 0}
    with PyBulletWorld(cfg.world) as world:
        members = [RobotStack(s, cfg, world, bus, len(cfg.robots)) for s in cfg.robots]
        cap = CompiledCapability(members, compiled=compiled)
        for _ in range(60):
            expected = []
            for k, m in enumerate(members):
                n = m.model.n
                q = m.q0 + 0.3 * rng.standard_normal(n)
                dq = rng.standard_normal(n)
                m.ddq_d = rng.standard_normal(n) * 10.0 ** rng.uniform(-1.0, 2.5)
                sq, sdq, sdd = cap.slices[k]
                cap.u[sq], cap.u[sdq], cap.u[sdd] = q, dq, m.ddq_d
                ref = m.capability(q, dq, m._kin(m._at_q, q)[0])
                expected.append(ref)
                floor = (1 + 1e-6) * m.spec.delta
                kinds["none" if ref[0] == floor else "cap" if ref[0] == f_max else "joint"] += 1
            cap.trigger()
            got = cap.limits()
            assert got.shape == (len(members), 2)
            assert np.allclose(got, np.array(expected), rtol=1e-9, atol=1e-12)
    # every branch was exercised: the cap (f_max = 10 N) or a joint's limit (f_max = 1e4 N),
    # and the floor
    assert kinds["none"] > 10
    assert kinds["cap" if f_max == 10.0 else "joint"] > 10
