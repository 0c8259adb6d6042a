"""The arms' multi-rate null-space term stays on the every-step law where the law was stiff.

Posture: arm C of E3 (planar4_c) at the configuration it had 0.5 s before the 600-s tuned run
with optimisation stopped at t = 216.3 s. There the force-manipulability Jacobian restricted to
the null space has a singular value ≈ 70× below its largest and the spherical target is out of
reach. With the tracking module's default damping of its pseudo-inverse (0.05) the law had a
local mode of ≈ 150 1/s there; held over 10 steps (20 ms) and interpolated one period late it
chattered (|q̇| ≈ 1 rad/s with the object at rest, 3 rad/s off the every-step law, the bias
H q̈ + C q̇ near τmax). The arms' damping (``PlanarArmTeam.MANIP_DAMPING``) removes the mode:
the held term follows the every-step law (the independent reference) and the bias stays small.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from da3c_opt.robots import load
from da3c_opt.team.arms import PlanarArmTeam
from da3c_opt.team.scenario import load_scenario

Q_STIFF = np.array(
    [-0.4140939368665245, 0.11061345126415294, 0.6675215607512499, 0.3825749500679840]
)
DT = 0.002


def _run(period: int, steps: int = 250) -> tuple[np.ndarray, np.ndarray]:
    """q̇ (steps, 4) and max |bias| / τmax (steps,) of one arm holding a grasp point at rest."""
    robot = load("planar4_c")
    spec = dataclasses.replace(
        load_scenario("e3").arms,
        models=("planar4_c",),
        bases=np.zeros((1, 2)),
        q0=(Q_STIFF.copy(),),
        null_space_period=period,
    )
    grasp = robot.ee_position(Q_STIFF)[:2][None, :]  # the object at the origin, θ = 0
    team = PlanarArmTeam(spec, grasp, np.zeros(3), optimise=True)
    team._steps = int(2 * team.RAMP / DT)  # past the ramp: the full null-space term
    dq, bias = [], []
    for _ in range(steps):
        s = team.sample(np.zeros(3), np.zeros(3), DT)
        dq.append(s[0].dq)
        bias.append(float(np.max(np.abs(s[0].bias) / s[0].tau_max)))
        team.advance(s, DT)
    return np.array(dq), np.array(bias)


def test_held_null_space_term_follows_the_every_step_law_where_it_is_stiff() -> None:
    exact, bias_exact = _run(period=1)
    held, bias_held = _run(period=10)
    assert np.median(np.linalg.norm(exact, axis=1)) < 0.05  # the exact law settles
    # the multi-rate scheme stays on the exact law (it chattered at ~1 rad/s, 3.8 rad/s off)
    assert np.max(np.abs(held - exact)) < 0.1
    assert np.max(bias_held[1:]) < 0.1  # and the dynamics bias stays far below τmax
    assert np.max(bias_exact[1:]) < 0.1
