"""A deterministic lag harness for E5's robot nodes: how much command lag the E5 loop
tolerates, with and without the nodes' lag compensation (:mod:`da3c_opt.runtime.predict_e5`).

No transport, no clocks: the PyBullet world with the arms and couplings (the plant side of
``da3c team e5``) and one robot-node controller per robot
(:class:`~da3c_opt.runtime.roles_e5.RobotE5Role`, the code a robot node runs, on the joints
samples the plant would send, exchanging deficiency messages on an in-process bus in two
phases as ``run_e5`` does). Every command acts on the plant ``lag`` steps after the sample it
was computed from. Modes:

- ``none``: the controller steps slot i on sample i; its command acts at slot i + lag. With
  lag = 0 this is ``run_e5``'s loop.
- ``predict``: the nodes' compensation: the controller steps slot i + lag + herr on sample i
  predicted (lag + herr) dt ahead; its command acts at slot i + lag. ``herr`` is an error of
  the node's horizon estimate [slots] (0: the measured age is right).
- ``shift``: ablation of ``predict``: the same time shift on the raw sample (no prediction).

``adaptation``: every robot's adaptation law (:attr:`E5Config.adaptation
<da3c_opt.experiments.e5_config.E5Config>`; default the paper's).

``benchmarks/e5_command_lag.py`` prints it; ``tests/test_runtime_e5_lag.py`` checks it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.adaptation import BLOCKS
from da3c_opt.errors import InvalidInputError

MODES = ("none", "predict", "shift")


class _Bus:
    """The in-process bus as a robot node's bus (``sent`` flag of the node's command)."""

    def __init__(self, bus: Any) -> None:
        self._bus, self.sent = bus, False

    def publish(self, msg: Any) -> None:
        self._bus.publish(msg)
        self.sent = True

    def deliver(self, t: float, receiver: str) -> Any:
        return self._bus.deliver(t, receiver)


def simulate(
    lag: int,
    seconds: float,
    gamma_x: float = 6000.0,
    mode: str = "none",
    herr: int = 0,
    adaptation: Any = "paper",
) -> dict[str, Any]:
    """One run of ``seconds`` [s] (module docstring), E5 with ``gamma_x`` and ``adaptation``:

    {"failed_at": t [s] or None, "error": str, "mean_abs_deviation": [x, y] [m/s] or None,
    "xdot", "xdot_des": (T, 3) object and desired velocity, "collapsed": capability updates
    with the bias beyond τmax, "logs": {label: the node's stack log (RobotLog fields)},
    "max_gains": {block: the largest |entry| of K_x, K_r, K_n, W_φ, K_f over the team,
    sampled every 10 slots}}."""
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus
    from da3c_opt.errors import Da3cError
    from da3c_opt.experiments.e5 import E5Config, nominal_reference, reference_inputs
    from da3c_opt.runtime import codec_e5
    from da3c_opt.runtime.roles_e5 import RobotE5Role

    if mode not in MODES:
        raise InvalidInputError("mode", f"one of {MODES}", mode)
    if lag < 0 or lag + herr < 0:
        raise InvalidInputError("lag", "lag >= 0 and lag + herr >= 0 [slots]", (lag, herr))
    cfg = replace(E5Config(), duration=seconds, gamma_x=gamma_x, adaptation=adaptation)
    dt = cfg.world.dt
    T = int(round(seconds / dt))
    labels = [s.label for s in cfg.robots]
    bus = CommunicationBus(0.0, 0.0, 0, receivers=labels, dt=dt)
    V, _ = reference_inputs(
        nominal_reference(cfg), np.arange(T) * dt, cfg.circle_radius, cfg.circle_period
    )
    vel = np.zeros((T, 3))
    lead = 0 if mode == "none" else max(0, lag + herr)
    out: dict[str, Any] = {"failed_at": None, "error": "", "mean_abs_deviation": None}
    peak = np.zeros(5)
    with PyBulletWorld(cfg.world) as world:
        plant = [RobotStack(s, cfg, world, None, len(labels)) for s in cfg.robots]
        roles = [RobotE5Role(cfg, j, predict=mode == "predict") for j in range(len(labels))]
        for r in roles:
            r.bus = r.stack.bus = _Bus(bus)  # type: ignore[assignment]
            if mode == "shift":
                r.predictor = SimpleNamespace(
                    predict=lambda js, k_s, i: js, record=lambda k, tau: None
                )
        for m in plant:
            m.attach_log(T)
        queues: list[deque[Any]] = [deque() for _ in plant]
        last = -1
        i = 0
        try:
            for i in range(T):
                obj = world.object_floats()
                vel[i] = (obj.velocity[0], obj.velocity[1], obj.omega[2])
                wire = []
                for j, m in enumerate(plant):
                    v = codec_e5.joints_values(i * dt, j, m.F_meas, obj, m.pb.read_state())
                    wire.append(codec_e5.parse_joints(tuple(v)))  # what the node parses
                k_a = min(i + lead, T - 1)
                for k in range(last + 1 if last >= 0 else i, k_a + 1):
                    for r, js in zip(roles, wire, strict=True):
                        r.begin(k, r.sample_for(k, js, i))
                    values = [r.end(k, i) for r in roles]
                last = max(last, k_a)
                if i % 10 == 0:
                    peak = np.maximum(peak, _peak_gains(roles))
                for q, v in zip(queues, values, strict=True):
                    q.append(v)
                for q, m in zip(queues, plant, strict=True):
                    if len(q) > lag:
                        _, flags, a, b = codec_e5.command_parts(q.popleft())
                        if flags & codec_e5.POSITION:
                            m.pb._position_control(a, b)
                        else:
                            m.pb._apply_torques(a)
                for m in plant:
                    m.couple(i, obj)
                world._apply_viscous(obj.position, obj.velocity, obj.omega)
                world.step()
        except Da3cError as exc:
            out.update(failed_at=i * dt, error=" ".join(str(exc).split())[:160])
    if out["failed_at"] is None:
        dev = np.abs(vel[:, :2] - V[:, :2]).mean(axis=0)
        out["mean_abs_deviation"] = [float(dev[0]), float(dev[1])]
    out.update(
        xdot=vel,
        xdot_des=V,
        collapsed=sum(r.stack.bias_beyond_limits for r in roles),
        logs={r.stack.spec.label: r.stack._log for r in roles},
        max_gains=dict(zip(BLOCKS, peak.tolist(), strict=True)),
    )
    return out


def _peak_gains(roles: list[Any]) -> FloatArray:
    """(5,) the largest |entry| of each gain block (:data:`BLOCKS`) over the roles' controllers."""
    out = np.zeros(5)
    for r in roles:
        g = r.stack.ctl.gains.as_tuple()
        out = np.maximum(out, [float(np.abs(K).max()) if K.size else 0.0 for K in g])
    return out


__all__ = ["MODES", "simulate"]
