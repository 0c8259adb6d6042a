"""E5's DA3C controllers and their deficiency exchange in one compiled call per control step.

The generated team engine's step (:func:`da3c_opt.symbolic.team_step.build_step`: every robot's
features, semi-implicit gain update, control law, µ-modification or clipping, deficiency and
broadcast term, then each robot's modified reference advanced with the terms the bus delivers,
lossless or lossy) is the same controller as :class:`~da3c_opt.control.AdaptiveController`
with box saturation; here it runs with E5's inputs: the measured object velocity (written into
the state's ẋ_o before each call; the step is built without the engine's planar plant,
``TeamStepLayout(plant=False)``),
F_t*, and each robot's capability F_kmax and F_kmax − δ (parameters, rewritten when the
capability is). A switched-off robot is ``on = 0`` (state kept, nothing published).

Covered: the aware and the agnostic controller, a lossless or lossy bus without delay (the keep
flags drawn from the run's bus, :class:`~da3c_opt.team.generated_bus.LinkInputs`);
:func:`reason` says why not otherwise (a delayed bus). The messages and bytes are counted on the
bus as :meth:`~da3c_opt.control.bus.CommunicationBus.publish` counts them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.guards import ABSURD_FORCE_SQ, FORCE_FACTOR, check_force


def reason(cfg: Any) -> str | None:
    """``None`` when the compiled controllers cover E5 configuration ``cfg``, else why not."""
    if cfg.aware and cfg.bus_delay > 0.0:
        return f"a delayed bus ({cfg.bus_delay} s)"
    return None


class _Output:
    """The parts of a ``ControlOutput`` the E5 loop reads (views of one step's outputs)."""

    __slots__ = ("F_applied", "F_nominal", "deficiency", "xdot_ref")

    def __init__(self, row: FloatArray) -> None:
        self.xdot_ref = row[0:3]
        self.F_nominal = row[3:5]
        self.F_applied = row[7:9]
        self.deficiency = row[9:11]


class CompiledControllers:
    """The team's DA3C controllers as one compiled call (module docstring).

    Args:
        members: the team's :class:`~da3c_opt.bullet.stack.RobotStack`, in order.
        bus: the run's :class:`~da3c_opt.control.bus.CommunicationBus` (fresh).
        dt: control step [s].
        compiled: generated C (default) or the interpreted CasADi function.
    """

    def __init__(self, members: list[Any], bus: Any, dt: float, compiled: bool = True) -> None:
        from da3c_opt.control.bus import DeficiencyMessage
        from da3c_opt.symbolic.team_step import ROBOT_OUT, TeamStepLayout, build_step
        from da3c_opt.team.generated import _robot_params
        from da3c_opt.team.generated_adaptation import adaptation_layout, law_state, step_inputs
        from da3c_opt.team.generated_bus import LinkInputs

        ctls = [m.ctl for m in members]
        c0 = ctls[0]
        aware = bool(c0.config.aware)
        K = len(members)
        self.layout = lay = TeamStepLayout(
            n_robots=K,
            n_centres=0,
            rbf_input=(0, 1, 2),
            rbf_bias=True,
            aware=aware,
            adaptation=adaptation_layout(c0.config, c0.n_features, late_messages=False),
            bus_lossy=aware and bus.drop_probability > 0.0,
            plant=False,
        )
        f: Any = build_step(lay)
        if compiled:
            from da3c_opt.symbolic.codegen import compile_function

            f = compile_function(f)
        self._f = f
        self.x = np.zeros(lay.n_state)
        self.u = np.zeros(lay.n_input)
        self.p = np.zeros(lay.n_param)
        self.x_next = np.zeros(lay.n_state)
        self.y = np.zeros(lay.n_out)
        buf, self._trigger = f.buffer()
        for j, a in enumerate((self.x, self.u, self.p)):
            buf.set_arg(j, a.data)
        for j, a in enumerate((self.x_next, self.y)):
            buf.set_res(j, a.data)
        self._buf = buf
        self.p[0] = dt
        self.p[1:5] = 1.0  # the plant's parameters (no plant in this step): any positive
        for k, c in enumerate(ctls):
            ss = lay.state_slices(k)
            g = c.gains
            self.x[ss["xref"]] = c.xdot_ref
            self.x[ss["theta"]] = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]).ravel()
            self.x[ss["K_f"]] = g.K_f.ravel()
            law_state(lay.adaptation, ss, self.x)
            _robot_params(lay, c, k, self.p, np.zeros(2))
        self.R = self.y[6 : 6 + K * ROBOT_OUT].reshape(K, ROBOT_OUT)
        self._ps = [lay.param_slices(k) for k in range(K)]
        self._links = LinkInputs(bus, K) if lay.bus_lossy else None
        self._flags = np.zeros((1, K * K))
        self.bus = bus
        self.dt = dt
        self.names = [m.spec.label for m in members]
        self._deltas = [(c.config.delta, c.config.delta_fraction) for c in ctls]
        self._limits: list[Any] = [None] * K
        self._bound = [0.0] * K  # FORCE_FACTOR × max(F_kmax) per robot [N]
        self._on_at = [ps["on"].start for ps in self._ps]
        self._on: list[bool | None] = [None] * K  # the on flags written into p
        self.Rc = np.zeros_like(self.R)  # this step's outputs, copied (the stacks' ``_out``)
        self.rows: list[list[float]] = []  # :attr:`Rc` as floats
        self._U = self.u.reshape(1, -1)  # the per-step inputs as the engine's (1, n) block
        self._step_inputs = step_inputs
        self._outs = [_Output(self.Rc[k]) for k in range(K)]
        z2, z3 = np.zeros(2), np.zeros(3)
        self._size = [len(DeficiencyMessage(nm, 0.0, z2, z3).encode()) for nm in self.names]

    def _set_limits(self, k: int, F_kmax: FloatArray) -> None:
        """Robot k's F_max and F_max − δ (checked as the controller checks them)."""
        from da3c_opt.team.generated import limit_params

        if self._limits[k] is not F_kmax:
            delta, fraction = self._deltas[k]
            limit_params(self._ps[k], self.p, F_kmax, delta, True, self.layout.aware, fraction)
            self._limits[k] = F_kmax
            self._bound[k] = FORCE_FACTOR * float(np.max(F_kmax))  # NaN kept

    def step(self, members: list[Any], on: list[bool], i: int, xdot_o: Any, F_ref: Any) -> None:
        """Step i of every robot's controller (``on``: robot k active); each active stack's
        ``_out`` is set to its output (the reference at t_i, F, F_applied, ΔF: views of
        :attr:`Rc`, rewritten every step)."""
        x, p = self.x, self.p
        for k, m in enumerate(members):
            if on[k] != self._on[k]:
                p[self._on_at[k]] = 1.0 if on[k] else 0.0
                self._on[k] = on[k]
            if on[k] and self._limits[k] is not m._F_kmax:
                self._set_limits(k, m._F_kmax)
        x[3:6] = xdot_o
        U = self._U
        self._step_inputs(self.layout.adaptation, U, F_ref.reshape(1, 3), i, self.dt)
        if self._links is not None:
            self._links.fill(self._flags, 1)
            U[0, 3 : 3 + self._flags.shape[1]] = self._flags[0]
        self._trigger()
        Rc = self.Rc
        np.copyto(Rc, self.R)
        self.rows = rows = Rc.tolist()  # the same outputs as floats
        for k, m in enumerate(members):
            if not on[k]:
                continue
            row = rows[k]
            F0, F1 = row[3], row[4]
            # the controller's guards (check_force without, then with the limits) in floats;
            # called only to raise their error
            if not (
                F0 * F0 + F1 * F1 < ABSURD_FORCE_SQ and max(abs(F0), abs(F1)) <= self._bound[k]
            ):
                F, t = Rc[k, 3:5], i * self.dt
                check_force(self.names[k], t, F, None)
                check_force(self.names[k], t, F, m._F_kmax)
            m._out = self._outs[k]
            if row[11] != 0.0:
                self.bus.messages += 1
                self.bus.bytes += self._size[k]
        x[:] = self.x_next


__all__ = ["CompiledControllers", "reason"]
