"""E5's robots stepped with their motion laws in one compiled call per control step.

:class:`CompiledMotion` replaces, for the whole team, the motion half of
:meth:`~da3c_opt.bullet.stack.RobotStack.step` (the arms' IK, null-space blend and computed
torque around the RNEA; the admittance robot's admittance and IK) by one call of the generated
C of :func:`da3c_opt.symbolic.e5_step.compiled_motion_function`, through a CasADi
``FunctionBuffer`` bound once to two NumPy vectors (no argument conversion per call). Each
robot still reads its joints with one ``getJointStates`` and sends its command with one
``setJointMotorControlArray``. With Python controllers each robot runs its capability
(:meth:`RobotStack.sense`) and its DA3C controller (:meth:`RobotStack.control`); with the
compiled ones (:mod:`da3c_opt.bullet.compiled_control`) the joint reads go straight into the
input vector, the team's capability F_kmax is one compiled call every ``capability_every``
steps (:mod:`da3c_opt.symbolic.e5_capability`, the twin of :meth:`RobotStack.capability`) and
the controllers one more. :meth:`CompiledMotion.couple` applies every robot's coupling force
in one pass (:meth:`RobotStack.couple`'s operations).

The robots' carried state (arms: q_d, q̇_d, q̈_d, q̇_N; admittance: v_a, x_cmd, q_cmd) lives in
the input vector: the stacks' attributes are views into it (what the capability, the null-space
tracking and ``hold`` read), and after each call the new state is copied from the output vector
with one slice per robot.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.bullet.world import point_kinematics

#: values of ``run_e5(engine=...)``: everything in Python; the motion laws compiled; the
#: controllers and the motion laws compiled; ``generated`` where it covers the configuration
ENGINES = ("python", "motion", "generated", "auto")


def _motion_spec(m: Any) -> Any:
    """The :class:`~da3c_opt.symbolic.e5_step.RobotMotion` of a stack (its constants)."""
    from da3c_opt.symbolic.e5_step import RobotMotion, as_floats

    cfg = m.cfg
    if m.ct is not None:
        g = m.ct.gains
        gains = (*as_floats(g.kp), *as_floats(g.kv), float(cfg.ik_gain))
        gains += (float(cfg.manipulability_every),)
    else:
        a = m.adm.gains
        gains = (float(a.mass), float(a.damping), float(a.ik_gain), float(a.ik_damping))
        gains += (float(a.rest_gain), *as_floats(m.adm.q_rest))
    return RobotMotion(
        robot=m.spec.robot,
        control=m.spec.control,
        yaw_c=float(m._c),
        yaw_s=float(m._s),
        base=as_floats(m._base_t),
        tau_max=as_floats(m.model.tau_max),
        gains=gains,
        dt=float(m.dt),
    )


def _capability_spec(m: Any) -> Any:
    """The :class:`~da3c_opt.symbolic.e5_capability.RobotCapability` of a stack."""
    from da3c_opt.symbolic.e5_capability import RobotCapability
    from da3c_opt.symbolic.e5_step import as_floats

    lo, hi = as_floats(m._tau_lo), as_floats(m._tau_hi)
    spec = m.spec
    return RobotCapability(
        spec.robot, float(m._c), float(m._s), lo, hi, float(spec.f_max), float(spec.delta)
    )


def _span(blocks: dict[str, slice], first: str, last: str) -> slice:
    """The slice from block ``first`` to block ``last`` of a robot's input blocks (checked to
    hold exactly the blocks between them, in the layout's order)."""
    names = list(blocks)
    inner = names[names.index(first) : names.index(last) + 1]
    for a, b in zip(inner, inner[1:], strict=False):
        assert blocks[a].stop == blocks[b].start, (a, b)
    return slice(blocks[first].start, blocks[last].stop)


class CompiledCapability:
    """The team's per-axis capability F_kmax (:meth:`RobotStack.capability` of every robot) as
    one compiled call through a buffer bound to :attr:`u` (per robot q, q̇, q̈_d) and :attr:`y`
    (per robot F_kmax (2) [N]); :attr:`slices` [k] = robot k's (q, q̇, q̈_d) slices of u.

    Args:
        members: the team's stacks, in order; compiled: generated C (default) or interpreted.
    """

    def __init__(self, members: list[Any], compiled: bool = True) -> None:
        from da3c_opt.symbolic.e5_capability import (
            capability_function,
            compiled_capability_function,
        )

        team = tuple(_capability_spec(m) for m in members)
        f, ns = compiled_capability_function(team) if compiled else capability_function(team)
        self.u = np.zeros(3 * sum(ns))
        self.y = np.zeros(2 * len(ns))
        self._f = f
        self._buf, self.trigger = f.buffer()
        self._buf.set_arg(0, self.u.data)
        self._buf.set_res(0, self.y.data)
        self.slices: list[tuple[slice, slice, slice]] = []
        o = 0
        for n in ns:
            self.slices.append(
                (slice(o, o + n), slice(o + n, o + 2 * n), slice(o + 2 * n, o + 3 * n))
            )
            o += 3 * n
        self.every = int(members[0].cfg.capability_every)

    def limits(self) -> FloatArray:
        """(K, 2) F_kmax of the last call [N] (a fresh array: the controllers' limits are
        rewritten when their array changes)."""
        return self.y.reshape(-1, 2).copy()


class CompiledMotion:
    """The team's motion laws as one compiled call (module docstring).

    Args:
        members: the team's :class:`~da3c_opt.bullet.stack.RobotStack` (fast path), in order.
        controllers: the team's compiled controllers
            (:class:`~da3c_opt.bullet.compiled_control.CompiledControllers`), or None (each
            stack's Python controller).
        compiled: generated C (default) or the interpreted CasADi function (tests).
    """

    #: the per-robot outputs read every step: (block, entry)
    _RATIO_FIELDS = (("ratio", 0), ("joint_error", 0), ("probe", 0), ("probe", 1))

    def __init__(self, members: list[Any], controllers: Any = None, compiled: bool = True) -> None:
        from da3c_opt.symbolic.e5_step import compiled_motion_function, motion_function

        team = tuple(_motion_spec(m) for m in members)
        f, lay = compiled_motion_function(team) if compiled else motion_function(team)
        self.layout = lay
        self.u = np.zeros(lay.n_in)
        self.y = np.zeros(lay.n_out)
        self._f = f  # keeps the function alive as long as its buffer
        buf, self._trigger = f.buffer()
        buf.set_arg(0, self.u.data)
        buf.set_res(0, self.y.data)
        self._buf = buf
        self.members = members
        self.controllers = controllers
        self._index = {id(m): k for k, m in enumerate(members)}
        u = self.u
        for m, blk in zip(members, lay.inputs, strict=True):
            if m.ct is not None:  # the stack's state becomes views into the input vector
                for name in ("q_d", "dq_d", "ddq_d"):
                    u[blk[name]] = getattr(m, name)
                    setattr(m, name, u[blk[name]])
                u[blk["dq_null"]] = m._dq_null
                m._dq_null = u[blk["dq_null"]]
            else:
                for name in ("v_a", "x_cmd", "q_cmd"):
                    u[blk[name]] = getattr(m.adm, name)
                    setattr(m.adm, name, u[blk[name]])
        self._pairs = list(zip(lay.state_in, lay.state_out, strict=True))
        # per robot: (q, q̇ or τ_applied), (F ... grasp point), q̇_N* slices of the input vector
        self._head: list[slice] = []
        self._tail: list[slice] = []
        self._null: list[slice | None] = []
        for m, blk in zip(members, lay.inputs, strict=True):
            names = ("dq", "r_g") if m.ct is not None else ("tau_applied", "v_g")
            self._head.append(_span(blk, "q", names[0]))
            self._tail.append(_span(blk, "F", names[1]))
            self._null.append(blk.get("dq_null_target"))
        # (ratio, joint error, probe τ, probe q) of every robot, in team order
        self._ratio_index = np.array(
            [o[nm].start + j for o in lay.outputs for nm, j in self._RATIO_FIELDS]
        )
        self._rows: Any = None
        self._ratios: Any = None
        self._limits: Any = None
        self._on: Any = None
        self._stepped = [False] * len(members)  # robot k was stepped in this step
        self._lim_now = np.zeros((len(members), 2))  # F_kmax of the active robots [N]
        self.capability = CompiledCapability(members, compiled) if controllers else None

    def _fill(self, k: int, m: Any, i: int, q: FloatArray, dq: FloatArray, tau: Any) -> None:
        """Robot k's inputs of this step after :meth:`RobotStack.control` (Python controllers)."""
        second = dq if m.ct is not None else tau
        self.u[self._head[k]] = (*q.tolist(), *second.tolist())
        out = m._out
        self._fill_control(k, m, i, out.F_applied.tolist(), out.xdot_ref.tolist())

    def _fill_control(self, k: int, m: Any, i: int, F: Any, xdot_ref: Any) -> None:
        """Robot k's inputs that follow its controller's output of step i (F_applied (2) [N],
        the reference ẋ_o* (3), as floats) and the grasp point (one slice: the layout's
        blocks F, p_g, ẋ_o*, r_g of an arm, F, F_meas, v_g of the admittance robot)."""
        u = self.u
        if m.ct is not None:
            cfg = m.cfg
            if cfg.manipulability_gain > 0 and i % cfg.manipulability_every == 0:
                # the tracking law's null-space term does not depend on the task velocity
                u[self._null[k]] = m._null_velocity(np.zeros(3))
            u[self._tail[k]] = (*F, *m._p_g, *xdot_ref, *m._r_g)
        else:
            u[self._tail[k]] = (*F, *m.F_meas.tolist(), *m._v_g)

    def _sense(self, active: list[Any], i: int, obj: Any) -> None:
        """:meth:`RobotStack.sense` of the active robots with compiled controllers: joints read
        into the input vector, the grasp point kept (for :meth:`couple` and
        :meth:`_fill_control`), and the capability of every robot in one compiled call every
        ``capability_every`` steps."""
        u, cap = self.u, self.capability
        assert cap is not None
        update = i % cap.every == 0 or any(m._F_kmax is None for m in active)
        pos, rot, vel, om = obj
        for m in active:
            k = self._index[id(m)]
            q, dq, tau = m.pb.joint_tuples()
            u[self._head[k]] = q + dq if m.ct is not None else q + tau
            m._p_g, m._v_g, (rx, ry, _) = point_kinematics(pos, rot, vel, om, m._g)
            m._r_g = (rx, ry)
            if update:
                sq, sdq, sdd = cap.slices[k]
                cap.u[sq] = q
                cap.u[sdq] = dq
                cap.u[sdd] = m.ddq_d
        if update:
            cap.trigger()
            F = cap.limits()
            for m in active:
                k = self._index[id(m)]
                m._F_kmax = F[k]
                self._lim_now[k] = F[k]

    def step(self, active: list[Any], i: int, t: float, obj: Any, xdot_o: Any, F_ref: Any) -> None:
        """Step i at t [s] of the active robots: their controllers (compiled, given
        :attr:`controllers`), one compiled call of the motion laws, their commands sent and
        log rows written (ratios returned through :attr:`ratios`; with compiled controllers
        the rows are kept per step and written by :meth:`flush_logs`)."""
        lay = self.layout
        index = self._index
        ctl = self.controllers
        ks = [index[id(m)] for m in active]
        if ctl is None:
            for k, m in zip(ks, active, strict=True):
                q, dq, tau = m.control(i, t, obj, xdot_o, F_ref, False)[:3]
                self._fill(k, m, i, q, dq, tau)
        else:
            self._sense(active, i, obj)
            ctl.step(self.members, [m.active for m in self.members], i, xdot_o, F_ref)
            rows = ctl.rows
            for k, m in zip(ks, active, strict=True):
                row = rows[k]
                self._fill_control(k, m, i, row[7:9], row[0:3])
        self._trigger()
        y = self.y
        ratios = y[self._ratio_index].tolist()  # (ratio, joint error, 2 probes) per robot
        self.ratios: dict[int, float] = {}
        stepped = self._stepped
        for j in range(len(stepped)):
            stepped[j] = False
        for k, m in zip(ks, active, strict=True):
            blk = lay.outputs[k]
            ratio, je, p_tau, p_diff = ratios[4 * k : 4 * k + 4]
            if p_tau != p_tau:  # NaN torque: NumPy's max would report NaN
                ratio = math.nan
            if p_diff != p_diff:
                je = math.nan
            if m.ct is not None:
                m.pb._apply_torques(y[blk["tau"]])
            else:
                m.pb._position_control(y[blk["q_cmd"]], y[blk["dq_cmd"]])
            si, so = self._pairs[k]
            self.u[si] = y[so]
            if ctl is None:
                m.log_row(i, m._out, ratio, je)
            self.ratios[id(m)] = ratio
            stepped[k] = True
        if ctl is not None:
            self._keep_rows(i, ratios)

    def couple(self, i: int, obj: Any) -> None:
        """:meth:`RobotStack.couple` of every robot in one pass (step i, object state ``obj``,
        an :class:`~da3c_opt.bullet.world.ObjectFloats`): the coupling force applied on the
        object and the end effector, kept as the measured force and logged; the grasp point
        of this step's :meth:`step` (recomputed for a robot it did not step)."""
        for k, m in enumerate(self.members):
            cp = m.coupling
            if not cp.enabled:  # a switched-off robot lets go; its log row stays zero
                m.F_meas = np.zeros(3)
                continue
            if not self._stepped[k]:
                m._p_g, m._v_g, _ = m._grasp_kinematics(obj)
            row = m._L_Fm[i]
            row[:] = cp._apply_at(m._p_g, m._v_g)
            m.F_meas = row

    def _keep_rows(self, i: int, ratios: list[float]) -> None:
        """Keep step i's log rows (the controllers' outputs, the limits, the ratios)."""
        if self._rows is None or self._rows.shape[0] <= i:
            T = self.members[0]._L_on.shape[0]
            K = len(self.members)
            self._rows = np.zeros((T, K, self.controllers.R.shape[1]))
            self._ratios = np.zeros((T, K, 4))
            self._limits = np.zeros((T, K, 2))
            self._on = np.zeros((T, K), dtype=bool)
        self._rows[i] = self.controllers.R
        self._ratios[i].flat = ratios  # (off robots' rows are masked out by _on)
        self._limits[i] = self._lim_now
        self._on[i] = self._stepped

    def flush_logs(self) -> None:
        """Write the kept rows into the stacks' logs (:meth:`RobotStack.log_row`'s fields; the
        rows of a robot that was off stay zero). Nothing to do with Python controllers."""
        if self._rows is None:
            return
        for k, m in enumerate(self.members):
            on = self._on[:, k]
            R, r = self._rows[on, k], self._ratios[on, k]
            m._L_Fd[on] = R[:, 7:9]
            m._L_Fn[on] = R[:, 3:5]
            m._L_Fk[on] = self._limits[on, k]
            m._L_dF[on] = R[:, 9:11]
            m._L_tr[on] = np.where(np.isnan(r[:, 2]), np.nan, r[:, 0])
            m._L_xr[on] = R[:, 0:3]
            m._L_je[on] = np.where(np.isnan(r[:, 3]), np.nan, r[:, 1])
            m._L_on[on] = 1.0
        self._rows = None


__all__ = ["ENGINES", "CompiledMotion"]
