"""A runtime robot node's DA3C controller as one compiled call per step.

The per-step path of :class:`~da3c_opt.runtime.roles.ControllerRole` is the controller's own
(:meth:`AdaptiveController.compute` and :meth:`~AdaptiveController.advance`), ≈ 0.3–0.7 ms of
Python per 2 ms step; three robot nodes and the plant then need most of a 2-core machine and
miss deadlines. This module runs the same step as the generated team engine's step function
(:func:`da3c_opt.symbolic.team_step.build_step`, one robot, ``TeamStepLayout(plant=False,
received=True)``): features, semi-implicit gain update with the controller's adaptation law,
control law, µ-modification, deficiency and own broadcast term K_f⁺ᵀ ΔF, the modified reference
model advanced with the received terms (``eqn:modified reference model``), in one call of
generated C through ``Function.buffer()``.

The inputs of a step are what the node has: the measured ẋ_o (3), F_t* (3), the limits F_max (2)
(parameters, rewritten only when they change: events, or an arm's F_kmax), and the deficiency
messages received since the last step, entered as the ``paper`` use enters them (their wrench
terms summed into the reference input; their largest age [s] opens a robust law's leak window
as :meth:`AdaptiveController.advance` does). The controller's divergence guards
(:func:`~da3c_opt.control.guards.check_force`) run on the output, in floats, raising the same
:class:`~da3c_opt.errors.DivergenceError`.

Covered: box saturation, aware or agnostic, every adaptation law, the ``paper`` message use.
:func:`reason` says why not otherwise (the other message-age policies weigh each message by its
age; ``hold``/``predict`` keep per-sender state), and the node then runs the Python path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.control.guards import ABSURD_FORCE_SQ, FORCE_FACTOR, check_force

#: entries of a robot's row of the step's output y (team_step: ẋ_o*, F, F̄, F_applied, ΔF,
#: sent, |F|²)
_XREF, _F, _BAR, _APP, _DF, _SENT = slice(0, 3), slice(3, 5), slice(5, 7), slice(7, 9), 9, 11


def reason(ctrl: Any, saturation: str) -> str | None:
    """``None`` when :class:`CompiledRobot` covers controller ``ctrl`` with ``saturation``,
    else why not (one line)."""
    if saturation != "box":
        return f"{saturation} saturation"
    mode = ctrl.config.exchange.mode
    if mode != "paper":
        return f"the {mode!r} message exchange"
    return None


class CompiledRobot:
    """Robot ``ctrl``'s DA3C step, compiled (module docstring).

    Args:
        ctrl: the node's :class:`~da3c_opt.control.AdaptiveController` (initial gains, reference
            state and constants are read from it; it is not stepped).
        dt: control period [s].
        compiled: generated C (default) or the interpreted CasADi function (tests).
    """

    def __init__(self, ctrl: Any, dt: float, compiled: bool = True) -> None:
        from da3c_opt.symbolic.team_step import TeamStepLayout, build_step
        from da3c_opt.team.generated import _Evaluator, _robot_params
        from da3c_opt.team.generated_adaptation import adaptation_layout

        cfg = ctrl.config
        rbf = cfg.rbf
        self.layout = lay = TeamStepLayout(
            n_robots=1,
            n_centres=0 if rbf is None else int(rbf.centres.shape[0]),
            rbf_input=(0, 1, 2) if rbf is None or rbf.input_indices is None else rbf.input_indices,
            rbf_bias=True if rbf is None else bool(rbf.bias),
            aware=bool(cfg.aware),
            # messages over a network are late: a windowed leak opens on them
            adaptation=adaptation_layout(cfg, ctrl.n_features, late_messages=True),
            plant=False,
            received=True,
        )
        f: Any = build_step(lay)
        if compiled:
            from da3c_opt.symbolic.codegen import compile_function

            f = compile_function(f)
        self._ev = ev = _Evaluator.of(f)  # x, u, p in; x_next, y out (preallocated)
        self.x, self.u, self.p = ev.ins
        self.x_next, self.y = ev.outs
        self._trigger = ev.trigger
        self.ctrl, self.dt, self.name = ctrl, dt, ctrl.name
        self.p[0] = dt
        self.p[1:5] = 1.0  # the plant's parameters (no plant in this step): any positive
        self._ps = lay.param_slices(0)
        self._ss = lay.state_slices(0)
        _robot_params(lay, ctrl, 0, self.p, np.zeros(2))
        self.p[self._ps["on"]] = 1.0
        self._rx = lay.received_offset
        self._fmax, self._fdelta = self._ps["F_max"].start, self._ps["F_delta"].start
        delta = cfg.delta
        self._delta = None if delta is None else (float(delta[0]), float(delta[1]))
        self._timed = lay.adaptation.timed
        self._limits: list[float] | None = None
        self._bound = 0.0
        self.reset(ctrl.xdot_ref)

    def reset(self, xdot0: Any) -> None:
        """The controller's initial gains and reference state ``xdot0`` (3,) (a rejoining robot,
        re-initialised)."""
        from da3c_opt.team.generated_adaptation import law_state

        c, ss = self.ctrl, self._ss
        c.reset(xdot0=xdot0)
        g = c.gains
        self.x[ss["xref"]] = c.xdot_ref
        self.x[ss["theta"]] = np.vstack([g.K_x, g.K_r, g.K_n, g.W_phi]).ravel()
        self.x[ss["K_f"]] = g.K_f.ravel()
        law_state(self.layout.adaptation, ss, self.x)

    def _set_limits(self, F_max: list[float]) -> None:
        """F_max and F_max − δ into p, checked as the controller checks them (in floats; a
        limit the check refuses goes through :func:`~da3c_opt.team.generated.limit_params`,
        which raises its error)."""
        cfg = self.ctrl.config
        f0, f1 = F_max
        d0, d1 = (
            self._delta
            if self._delta is not None
            else (cfg.delta_fraction * f0, cfg.delta_fraction * f1)
        )
        if not (min(f0, f1) > 0.0 and (not cfg.aware or (d0 < f0 and d1 < f1))):
            from da3c_opt.team.generated import limit_params

            lim = np.array(F_max)
            limit_params(self._ps, self.p, lim, cfg.delta, True, cfg.aware, cfg.delta_fraction)
        p = self.p
        p[self._fmax] = f0
        p[self._fmax + 1] = f1
        p[self._fdelta] = f0 - d0
        p[self._fdelta + 1] = f1 - d1
        self._limits = F_max
        self._bound = FORCE_FACTOR * max(f0, f1)

    def step(
        self,
        k: int,
        xdot_o: FloatArray | list[float],
        F_ref: FloatArray,
        F_max: list[float],
        received: list[float],
        age: float,
    ) -> list[float]:
        """Step k (t = k dt): the output at t from ẋ_o (3) [m/s, m/s, rad/s], F_t* (3), F_max
        (2) [N], and the state advanced with the other robots' terms ``received`` (3: their
        sum) of largest age ``age`` [s] (0: none). Returns the output row as floats:
        ẋ_o* (3), F (2), F̄ (2), F_applied (2), ΔF (2), saturated-and-sent flag, |F|², then
        the own term K_f⁺ᵀ ΔF (3).

        Raises:
            DivergenceError: the nominal force of a diverged controller (as ``compute``).
            InvalidInputError: F_max not strictly positive, or δ >= F_max (as ``compute``).
        """
        x, u = self.x, self.u
        if F_max != self._limits:
            self._set_limits(F_max)
        x[3:6] = xdot_o
        u[0:3] = F_ref
        ro = self._rx
        u[ro : ro + 3] = received
        u[ro + 3] = age
        if self._timed:
            u[-1] = k * self.dt
        self._trigger()
        row = self.y[6:].tolist()
        F0, F1 = row[3], row[4]
        if not (F0 * F0 + F1 * F1 < ABSURD_FORCE_SQ and max(abs(F0), abs(F1)) <= self._bound):
            F, t = self.y[9:11].copy(), k * self.dt
            check_force(self.name, t, F, None)
            check_force(self.name, t, F, np.array(F_max))
        x[:] = self.x_next
        return row

    @property
    def theta(self) -> FloatArray:
        """Θ = [K_x; K_r; K_n; W_φ] (nz, 2) of the current state."""
        return self.x[self._ss["theta"]].reshape(self.layout.nz, 2).copy()

    @property
    def K_f(self) -> FloatArray:
        """K_f (2, 3) of the current state."""
        return self.x[self._ss["K_f"]].reshape(2, 3).copy()

    @property
    def xdot_ref(self) -> FloatArray:
        """ẋ_o* (3,) of the current state [m/s, m/s, rad/s]."""
        return self.x[self._ss["xref"]].copy()


__all__ = ["CompiledRobot", "reason"]
