"""The ability-aware adaptive controller of one robot (paper Sec. IV-B).

Control law (after ``eqn:actual_model``)

    F_k = K_xkᵀ ẋ_o + K_rkᵀ F_t* + K_nkᵀ N_cg + W_φkᵀ Φ_k,

saturated by the µ-modification of Appendix A (:mod:`da3c_opt.control.saturation`), applied
force F_k + ΔF_k (``eqn:constrained system dynamics``). Each robot integrates its own copy of
the modified reference model (``eqn:modified reference model``)

    ẍ_o* = A* ẋ_o* + B* (F_t* + Σ_j K_fjᵀ ΔF_j − N_cg),

its own term K_fkᵀ ΔF_k plus the terms received from the bus, and the adaptive laws
(``eqn:adaptive_law``) with e = ẋ_o − ẋ_o*:

    K̇_xk = −Γ_xk ẋ_o eᵀ P B̂_k,  K̇_rk = −Γ_rk F_t* eᵀ P B̂_k,  K̇_nk = −Γ_nk N_cg eᵀ P B̂_k,
    Ẇ_φk = −Γ_φk Φ_k eᵀ P B̂_k,   K̇_fk = Γ_fk ΔF_k eᵀ P B*.

Departures from the paper, and choices where it is silent:

* B_k in the adaptive laws is unknown (it contains the true mass and inertia); we use the nominal
  B̂_k = M_o*⁻¹ G_k from the nominal parameters and the robot's own grasp point.
* Integration over the control period dt given to :meth:`AdaptiveController.step`. The
  reference model uses explicit (forward) Euler with the signals at t. The gains use, by
  default, *semi-implicit* Euler: K(t+dt) = K(t) + dt·K̇(e(t)) is computed first and the output
  at t (and the broadcast K_fᵀ ΔF_k) already uses K(t+dt) (no extra cost, still explicit). With
  plain forward Euler (``integration="explicit"``: the output uses K(t)) the loop
  "e → K → F → e" is an undamped oscillator discretised by forward Euler, which grows by
  √(1 + ω²dt²) per step; it diverges quickly for stiff channels (e.g. a light object driven
  through a full wrench, or saturated runs, see ``docs/controller.md``). The semi-implicit
  ordering is the symplectic Euler of that oscillator: stable for ω dt < 2, and its
  Lyapunov increment is V⁺ − V = −dt eᵀQe + dt²(ėᵀPė − Σ tr(K̇ᵀΓ⁻¹K̇)) instead of
  −dt eᵀQe + dt²(ėᵀPė + Σ tr(K̇ᵀΓ⁻¹K̇)) (both checked exactly in the tests).
* Initial gains, when not given: K_x = K_n = 0, W_φ = 0, K_rᵀ = S / K (each of the K robots
  supplies 1/K of the linear part of F_t*; S selects the force rows), K_fᵀ = G_k (the ideal
  K_fk* = B*⁻¹ B_k of Appendix B when the nominal parameters are the true ones).
* :meth:`AdaptiveController.step` only receives an :class:`Observation`: the measured object
  velocity, the reference input, the robot's own current limits and the bus messages. The
  constructor only receives the nominal parameters, the robot's own grasp point and the public
  team size. The true parameters and the other robots are never visible to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray, as_array, as_spd, as_vector
from da3c_opt.control.adaptation import AdaptationLaw, GainUpdater
from da3c_opt.control.adaptive_types import (
    AdaptiveConfig,
    ControllerState,
    ControlOutput,
    Gains,
    Observation,
    _gamma,
)
from da3c_opt.control.bus import DeficiencyMessage
from da3c_opt.control.guards import check_force
from da3c_opt.control.lyapunov import solve_lyapunov, trace_term
from da3c_opt.control.message_age import LateMessages, MessagePolicy, receive
from da3c_opt.control.object_model import (
    ObjectParams,
    cross3,
    grasp_point,
    grasp_wrench_map,
    state_dim,
)
from da3c_opt.control.rbf import RBFFeatures
from da3c_opt.control.reference import ReferenceModel
from da3c_opt.control.saturation import (
    SaturationResult,
    _clip_box,
    _clip_polytope,
    _erode,
    _mu_box,
    _mu_polytope,
)
from da3c_opt.errors import InvalidInputError


@dataclass(slots=True)
class _Pending:
    output: ControlOutput
    z: FloatArray
    e: FloatArray
    n_cg: FloatArray
    F_ref: FloatArray
    deficiency: FloatArray
    own_wrench: FloatArray
    saturated: bool = False
    theta: FloatArray | None = None
    K_f: FloatArray | None = None
    dt: float | None = None


class AdaptiveController:
    """DA3C controller of one robot (ability-aware unless ``config.aware`` is False).

    Args:
        name: robot name (the sender of its bus messages).
        grasp: r_k (2,) planar or (3,) spatial [m], from the object's centre of mass to this
            robot's grasp point, world frame.
        nominal: nominal object parameters (m_o*, I_o*, µ_l*, µ_r*); NOT the true ones.
        config: design parameters.
        n_robots: K, the (public) team size, used for the default initial gains.
        xdot0: (d,) initial reference state ẋ_o*(0) (default zeros).
    """

    def __init__(
        self,
        name: str,
        grasp: Any,
        nominal: ObjectParams,
        config: AdaptiveConfig,
        n_robots: int,
        xdot0: Any = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InvalidInputError("name", "a non-empty robot name", name)
        if not isinstance(config, AdaptiveConfig):
            raise InvalidInputError("config", "an AdaptiveConfig", config)
        if isinstance(n_robots, bool) or not isinstance(n_robots, (int, np.integer)):
            raise InvalidInputError("n_robots", "a positive integer", n_robots)
        if n_robots < 1:
            raise InvalidInputError("n_robots", "a positive integer", n_robots)
        r, planar = grasp_point(grasp, "grasp")
        self.name = name
        self.config = config
        self.n_robots = int(n_robots)
        self.planar = planar
        self.grasp = r
        d = state_dim(planar)
        if planar:
            if config.force_dim not in (None, 2):
                raise InvalidInputError("force_dim", "2 for a planar problem", config.force_dim)
            f = 2
        else:
            f = config.force_dim if config.force_dim is not None else 3
            if f == 2:
                raise InvalidInputError("force_dim", "3 or 6 for a spatial problem", f)
        self.d, self.f = d, f
        self.reference = ReferenceModel.from_params(nominal, planar)
        self._A = self.reference.A_star
        self._B = self.reference.B_star
        self._nominal_mass = nominal.mass
        self._nominal_inertia = nominal.inertia_matrix
        self._g = np.array(nominal.gravity, dtype=float)
        self._mg_neg = -nominal.mass * self._g  # linear part of N_cg
        Q = config.Q
        Qm = float(Q) * np.eye(d) if np.ndim(Q) == 0 else Q
        if np.ndim(Q) == 0 and not (np.isfinite(float(Q)) and float(Q) > 0):
            raise InvalidInputError("Q", "a positive scalar or an SPD (d, d) matrix", Q)
        self.P = solve_lyapunov(self._A, Qm)
        self.Q = as_spd(Qm, "Q", d)
        self.G = grasp_wrench_map(r, planar, wrench=(f == 6))  # (d, f)
        self.B_hat = self._B @ self.G  # nominal B_k (d, f)
        self._PB = self.P @ self.B_hat  # (d, f)
        self._PBs = self.P @ self._B  # (d, d)
        self._rbf = RBFFeatures(config.rbf, d) if config.rbf is not None else None
        p = self._rbf.n_features if self._rbf is not None else 0
        self.n_features = p
        self._nz = 3 * d + p
        # adaptation gains: block structure over z = [ẋ_o, F_t*, N_cg, Φ]
        blocks = [
            _gamma(config.gamma_x, d, "gamma_x"),
            _gamma(config.gamma_r, d, "gamma_r"),
            _gamma(config.gamma_n, d, "gamma_n"),
            _gamma(config.gamma_phi, p, "gamma_phi") if p else (None, 1.0),
        ]
        sizes = [d, d, d, p]
        self._gamma_scalar = all(m is None for m, _ in blocks)
        gvec = np.concatenate([np.full(s, g) for (_, g), s in zip(blocks, sizes, strict=True)])
        self._gamma_vec = gvec
        Gm = np.zeros((self._nz, self._nz))
        o = 0
        for (mat, g), s in zip(blocks, sizes, strict=True):
            Gm[o : o + s, o : o + s] = mat if mat is not None else g * np.eye(s)
            o += s
        self._gamma_mat = Gm
        gf_mat, gf = _gamma(config.gamma_f, f, "gamma_f")
        self._gamma_f = gf_mat if gf_mat is not None else gf * np.eye(f)
        self._gammas_for_v = (
            Gm[:d, :d],
            Gm[d : 2 * d, d : 2 * d],
            Gm[2 * d : 3 * d, 2 * d : 3 * d],
            Gm[3 * d :, 3 * d :],
            self._gamma_f,
        )
        if config.delta is not None and config.delta.shape != (f,):
            raise InvalidInputError(
                "delta", f"shape ({f},), got {config.delta.shape}", config.delta
            )
        self._delta = None if config.delta is None else np.array(config.delta, dtype=float)
        self._delta_l = [] if self._delta is None else self._delta.tolist()
        gains = config.initial_gains or self.default_gains()
        self._theta = np.zeros((self._nz, f))
        self._K_f = np.zeros((f, d))
        self._set_gains(gains)
        law: AdaptationLaw = config.adaptation  # robust adaptation (control.adaptation)
        if law.bounds is not None:
            law.bounds.check_contains(self.gains.as_tuple())
        gamma = self._gamma_vec if self._gamma_scalar else self._gamma_mat
        self._updater = GainUpdater(law, gamma, self._gamma_f, d, p)
        self._updater.reset(self._theta, self._K_f)
        policy: MessagePolicy = config.exchange
        self._late = LateMessages(policy, self._A, self._B) if policy.mode != "paper" else None
        self._xref = np.zeros(d) if xdot0 is None else as_vector(xdot0, "xdot0", d).copy()
        #: ``hold``/``predict`` exchange: predicted effect of the messages in flight (d,), or None
        self._pred: FloatArray | None = None
        self._steps = 0
        self._pending: _Pending | None = None
        self._zero_d = np.zeros(d)
        self._shape_d = (d,)
        # warm-start active sets of the two polytope projections (a cache: the output does not
        # depend on it, only the time to find it)
        self._hints: tuple[list[tuple[int, ...]], list[tuple[int, ...]]] = ([], [])

    # ------------------------------------------------------------------ gains and state

    def default_gains(self) -> Gains:
        """Initial gains from nominal knowledge only (module docstring)."""
        d, f, p = self.d, self.f, self.n_features
        S = np.zeros((f, d))
        S[np.arange(f), np.arange(f)] = 1.0
        return Gains(
            K_x=np.zeros((d, f)),
            K_r=S.T / self.n_robots,
            K_n=np.zeros((d, f)),
            W_phi=np.zeros((p, f)),
            K_f=self.G.T.copy(),
        )

    def _set_gains(self, gains: Gains) -> None:
        d, f, p = self.d, self.f, self.n_features
        shapes = {"K_x": (d, f), "K_r": (d, f), "K_n": (d, f), "W_phi": (p, f), "K_f": (f, d)}
        values = {}
        for key, shape in shapes.items():
            values[key] = as_array(
                getattr(gains, key), f"initial_gains.{key}", shape=shape, allow_empty=True
            )
        self._theta[:d] = values["K_x"]
        self._theta[d : 2 * d] = values["K_r"]
        self._theta[2 * d : 3 * d] = values["K_n"]
        self._theta[3 * d :] = values["W_phi"]
        self._K_f[:] = values["K_f"]

    @property
    def gains(self) -> Gains:
        """Current gains (copies)."""
        d = self.d
        th = self._theta
        return Gains(
            K_x=th[:d].copy(),
            K_r=th[d : 2 * d].copy(),
            K_n=th[2 * d : 3 * d].copy(),
            W_phi=th[3 * d :].copy(),
            K_f=self._K_f.copy(),
        )

    @property
    def K_x(self) -> FloatArray:
        """(d, f) current K_x."""
        return self._theta[: self.d].copy()

    @property
    def K_r(self) -> FloatArray:
        """(d, f) current K_r."""
        return self._theta[self.d : 2 * self.d].copy()

    @property
    def K_n(self) -> FloatArray:
        """(d, f) current K_n."""
        return self._theta[2 * self.d : 3 * self.d].copy()

    @property
    def W_phi(self) -> FloatArray:
        """(p, f) current RBF weights."""
        return self._theta[3 * self.d :].copy()

    @property
    def K_f(self) -> FloatArray:
        """(f, d) current K_f."""
        return self._K_f.copy()

    @property
    def xdot_ref(self) -> FloatArray:
        """(d,) this robot's copy of the reference state ẋ_o* (with ``hold`` or ``predict``:
        the received part plus the prediction of the messages in flight)."""
        return self._xref.copy() if self._pred is None else self._xref + self._pred

    @property
    def state(self) -> ControllerState:
        """Snapshot of the reference state and gains."""
        return ControllerState(xdot_ref=self.xdot_ref, gains=self.gains, steps=self._steps)

    @property
    def gammas(self) -> tuple[FloatArray, ...]:
        """(Γ_x, Γ_r, Γ_n, Γ_φ, Γ_f) as matrices."""
        return tuple(g.copy() for g in self._gammas_for_v)

    def lyapunov_gain_term(self, ideal: Gains) -> float:
        """This robot's share Σ tr(K̃ᵀ Γ⁻¹ K̃) of the Lyapunov function V (Appendix B), with
        K̃ = K − K* for the given ideal gains."""
        total = 0.0
        for K, Ks, g in zip(
            self.gains.as_tuple(), ideal.as_tuple(), self._gammas_for_v, strict=True
        ):
            if K.size:
                total += trace_term(K - Ks, g)
        return total

    def lyapunov_error_term(self, xdot_o: Any) -> float:
        """eᵀ P e with e = ẋ_o − ẋ_o* (this robot's reference copy)."""
        e = as_vector(xdot_o, "xdot_o", self.d) - self.xdot_ref
        return float(e @ self.P @ e)

    # --------------------------------------------------------------------------- stepping

    def _check_obs(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        """(ẋ_o, F_ref) of a validated observation, after checking they fit this robot (d,)."""
        if not isinstance(obs, Observation):
            raise InvalidInputError("obs", "an Observation", obs)
        x = obs.xdot_o
        if x.shape != self._shape_d:  # F_ref has the shape of ẋ_o (Observation)
            raise InvalidInputError("obs.xdot_o", f"shape ({self.d},), got {x.shape}", x)
        return x, obs.F_ref

    def _f_max(self, obs: Observation, required: bool) -> FloatArray | None:
        if obs.F_max is None:
            if required:
                raise InvalidInputError("obs.F_max", f"the ({self.f},) per-axis force limit [N]")
            return None
        Fm: FloatArray = obs.F_max
        if Fm.shape != (self.f,):
            raise InvalidInputError("obs.F_max", f"shape ({self.f},), got {Fm.shape}", Fm)
        return Fm

    def _delta_for(self, F_max: FloatArray) -> FloatArray:
        if self._delta is None:
            return self.config.delta_fraction * F_max
        if any(d >= m for d, m in zip(self._delta_l, F_max.tolist(), strict=True)):
            raise InvalidInputError(
                "delta", f"delta < F_max on every axis (F_max = {F_max.tolist()})", self._delta
            )
        return self._delta

    def _saturate(self, F: FloatArray, obs: Observation) -> SaturationResult:
        cfg = self.config
        if cfg.saturation == "box":
            F_max = self._f_max(obs, required=True)
            assert F_max is not None
            if not cfg.aware:
                return _clip_box(F, F_max)
            return _mu_box(F, F_max, F_max - self._delta_for(F_max), cfg.mu)
        if obs.polytope is None:
            raise InvalidInputError("obs.polytope", "(A, b) of the robot's force polytope")
        A, b = obs.polytope
        if A.shape[1] != self.f:
            raise InvalidInputError("obs.polytope", f"(A (p, {self.f}), b (p,)), got {A.shape}")
        absA = np.abs(A)
        row = absA.sum(axis=1)
        if not row.min() > 0.0:  # 0·F <= b > 0: rows that never bind (e.g. a joint with Jᵀ = 0)
            keep = row > 0.0
            A, b, row, absA = A[keep], b[keep], row[keep], absA[keep]
        if not cfg.aware:
            return _clip_polytope(F, A, b, self._hints[1])
        F_max = self._f_max(obs, required=False)
        if F_max is None:
            # the largest centred cube inside the polytope scales delta_fraction
            F_max = np.full(self.f, float((b / row).min()))
        delta = self._delta_for(F_max)
        b_delta = b - absA @ delta  # the δ-eroded polytope (saturation.erode_polytope)
        if not b_delta.min() > 0.0:
            _erode(A, b, delta)  # raises the documented error naming ``delta``
        return _mu_polytope(F, A, b, b_delta, cfg.mu, self._hints)

    def _n_cg(self, x: FloatArray) -> FloatArray:
        if self.planar:
            return self._zero_d
        om = x[3:]
        out = np.empty(6)
        out[:3] = self._mg_neg
        out[3:] = cross3(om, self._nominal_inertia @ om)
        return out

    @staticmethod
    def _check_dt(dt: Any) -> float:
        if type(dt) is float and 0.0 < dt < math.inf:
            return dt
        if isinstance(dt, bool) or not isinstance(dt, (float, int, np.floating)):
            raise InvalidInputError("dt", "a positive finite time step [s]", dt)
        if not (np.isfinite(dt) and dt > 0.0):
            raise InvalidInputError("dt", "a positive finite time step [s]", dt)
        return float(dt)

    def compute(self, obs: Observation, dt: float | None = None) -> ControlOutput:
        """The control output at obs.t from the current state; does not change the state.

        With ``integration="semi_implicit"`` (default) the output uses the gains already
        updated with e(t) over the coming step, so ``dt`` [s] is required (unless
        ``adapt=False``). Call :meth:`advance` with the returned output to move the state by the
        same dt, or use :meth:`step` for both.

        The observation's values were validated where it was built (:class:`Observation`);
        here only their shapes are checked against this robot (d, f), with ``dt``.
        """
        x, F_ref = self._check_obs(obs)
        n_cg = self._n_cg(x)
        # z = [ẋ_o, F_t*, N_cg, Φ] (float64: the observation's arrays are)
        z = np.concatenate(
            (x, F_ref, n_cg) if self._rbf is None else (x, F_ref, n_cg, self._rbf(x))
        )
        xref = self._xref if self._pred is None else self._xref + self._pred
        e = x - xref
        theta = self._theta
        step_dt = None
        if self.config.adapt and self.config.integration == "semi_implicit":
            if dt is None:
                raise InvalidInputError(
                    "dt", "the step [s] (compute() with integration='semi_implicit')"
                )
            step_dt = self._check_dt(dt)
            theta = self._updater.theta_step(theta, z, e @ self._PB, step_dt, float(obs.t))
        F = z @ theta  # (f,)
        check_force(self.name, float(obs.t), F, None)  # NaN, or |F| >= 1e100
        sat = self._saturate(F, obs)
        if obs.F_max is not None:  # validated by the Observation: beyond 1e3 x F_max is diverged
            check_force(self.name, float(obs.t), F, obs.F_max)
        message = None
        K_f_new = None
        leaking = self._updater.leaking(float(obs.t))
        if step_dt is not None and self.config.aware and (sat.saturated or leaking):
            # semi-implicit: K_f(t + dt) first (``eqn:adaptive_law``)
            ePBs = e @ self._PBs
            K_f_new = self._updater.K_f_step(self._K_f, sat.deficiency, ePBs, step_dt, leaking)
        if self.config.aware and sat.saturated:
            K_f = self._K_f if K_f_new is None else K_f_new
            own = sat.deficiency @ K_f  # K_fᵀ ΔF (d,)
            message = DeficiencyMessage(
                sender=self.name, t=float(obs.t), deficiency=sat.deficiency, wrench=own
            )
        else:
            own = self._zero_d
        out = ControlOutput._trusted(
            t=float(obs.t),
            F_nominal=F,
            F_bar=sat.F_bar,
            F_applied=sat.F_applied,
            deficiency=sat.deficiency,
            xdot_ref=xref.copy(),
            error=e,
            deficiency_wrench=own,
            message=message,
        )
        self._pending = _Pending(
            output=out,
            z=z,
            e=e,
            n_cg=n_cg,
            F_ref=F_ref,
            deficiency=sat.deficiency,
            own_wrench=own,
            saturated=sat.saturated,
            theta=theta if step_dt is not None else None,
            K_f=K_f_new,
            dt=step_dt,
        )
        return out

    def advance(
        self,
        output: ControlOutput,
        messages: tuple[DeficiencyMessage, ...],
        dt: float,
    ) -> None:
        """Integrate the modified reference model and the adaptive laws over dt [s], using the
        signals of ``output`` (from the last :meth:`compute`) and the other robots' deficiency
        messages delivered for this step (module docstring: integration).
        """
        pend = self._pending
        if pend is None or pend.output is not output:
            raise InvalidInputError("output", "the ControlOutput of the last compute() call")
        dt = self._check_dt(dt)
        if pend.dt is not None and abs(pend.dt - dt) > 1e-12 * dt:
            raise InvalidInputError("dt", f"the dt given to compute() ({pend.dt})", dt)
        self._pending = None
        u = pend.F_ref - pend.n_cg
        late, t, upd = None, pend.output.t, self._updater
        if self.config.aware:  # message ages: control.message_age
            u, late, age = receive(messages, self.name, u + pend.own_wrench, t, dt, self._late)
            if age > 0.5 * dt:
                upd.saw_late(t)
        e = pend.e
        if self.config.adapt:
            if pend.theta is not None:
                self._theta = pend.theta
            else:
                self._theta = upd.theta_step(self._theta, pend.z, e @ self._PB, dt, t)
            if pend.K_f is not None:
                self._K_f = pend.K_f
            elif pend.dt is None and self.config.aware and (pend.saturated or upd.leaking(t)):
                ePBs = e @ self._PBs
                self._K_f = upd.K_f_step(self._K_f, pend.deficiency, ePBs, dt, upd.leaking(t))
        self._xref = self._xref + dt * (self._A @ self._xref + self._B @ u)
        if late is not None:
            self._xref = self._xref + late
        if self._late is not None and self._late.predicts:
            self._pred = self._late.prediction(t, dt)
        self._steps += 1

    def step(self, obs: Observation, dt: float) -> ControlOutput:
        """One control period: :meth:`compute` at obs.t, then :meth:`advance` by dt with
        obs.messages. Returns the output at obs.t."""
        out = self.compute(obs, dt)
        self.advance(out, obs.messages, dt)
        return out

    def reset(self, xdot0: Any = None, gains: Gains | None = None) -> None:
        """Reset the reference state (default zeros) and the gains (default initial gains)."""
        self._xref = np.zeros(self.d) if xdot0 is None else as_vector(xdot0, "xdot0", self.d)
        self._set_gains(gains or self.config.initial_gains or self.default_gains())
        self._updater.reset(self._theta, self._K_f)
        if self._late is not None:
            self._late.reset()
        self._pred = None
        self._steps = 0
        self._pending = None


__all__ = [
    "AdaptiveConfig",
    "AdaptiveController",
    "ControlOutput",
    "ControllerState",
    "Gains",
    "Observation",
]
