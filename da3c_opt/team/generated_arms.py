"""The planar arms (E3) on the generated team engine: what :mod:`da3c_opt.team.generated` needs
besides the team step — which arm runs it covers, the layout fields, the arms' initial state and
parameters, and the arm logs (q, τ, F_kmax) read back from each chunk, with the errors the Python
path raises (:mod:`da3c_opt.team.arms`, :func:`da3c_opt.team.loop.run`).

The symbolic arm step is :mod:`da3c_opt.symbolic.arm_step`. The generated engine starts from the
arms as :func:`~da3c_opt.team.setup.build_setup` leaves them *before* their first sample (q, no
previous q̇, the null-space term before its first evaluation) and recomputes that sample in its
first step, so both engines run the same sequence of samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InfeasibleError
from da3c_opt.team.scenario import Scenario
from da3c_opt.team.setup import TeamSetup


def arms_reason(sc: Scenario, saturation: str | None) -> str | None:
    """``None`` when the generated engine covers the arms of ``sc`` (box or polytope
    ``saturation``), else why not."""
    from da3c_opt.symbolic.arm_step import model_joints

    arms = sc.arms
    assert arms is not None
    if not arms.damping > 0.0:
        return "arms without damping (the SVD pseudo-inverse)"
    if len({model_joints(m) for m in arms.models}) != 1:
        return "arms with different numbers of joints"
    return None


def arm_layout_fields(setup: TeamSetup) -> dict[str, Any]:
    """The arm fields of the :class:`~da3c_opt.symbolic.team_step.TeamStepLayout` of ``setup``
    (none without arms)."""
    arms = setup.arms
    if arms is None:
        return {}
    spec = arms.spec
    return {
        "arm_models": tuple(spec.models),
        "arm_aspect": spec.capability_aspect,
        "arm_optimise": bool(arms.optimise and spec.manipulability_gain > 0.0),
        "arm_period": int(spec.null_space_period),
        "arm_polytope": setup.saturation == "polytope",
    }


def arm_initial_state(setup: TeamSetup, layout: Any, x_in: FloatArray, p_in: FloatArray) -> None:
    """The arms' state before their first sample and their constant parameters."""
    from da3c_opt.symbolic.arm_step import arm_param_slices, arm_state_slices

    arms = setup.arms
    assert arms is not None
    spec = arms.spec
    for k, robot in enumerate(arms.robots):
        ss, ps = arm_state_slices(layout, k), arm_param_slices(layout, k)
        x_in[ss["q"]] = arms.q[k]
        x_in[ss["dq_prev"]] = 0.0  # unused at s = 0 (q̈ = 0)
        if layout.arm_optimise:  # the first sample moved z_to to z_from: undo it
            x_in[ss["z_from"]] = arms._z_from[k]
            x_in[ss["z_to"]] = arms._z_from[k]
        x_in[ss["s"]] = 0.0
        p_in[ps["base"]] = arms.bases[k]
        p_in[ps["tau_max"]] = robot.tau_max
        p_in[ps["scale"]] = 1.0
    ps = arm_param_slices(layout, 0)
    p_in[ps["K_p"]] = spec.position_gain
    p_in[ps["damping"]] = spec.damping
    p_in[ps["delta_fraction"]] = setup.scenario.team.delta_fraction
    p_in[ps["gain"]] = spec.manipulability_gain
    p_in[ps["ramp"]] = arms.RAMP


def _columns(slices: list[dict[str, slice]], key: str) -> Any:
    """(K, width) index array of the entries ``key`` of every arm."""
    return np.array([np.arange(s[key].start, s[key].stop) for s in slices])


class ArmLogs:
    """The arm logs of a run on the generated engine: q, τ (N, K, n), and per chunk the limits
    F_lim (n, K, 2) the controllers used; the force-limit scales of the next chunk."""

    def __init__(self, setup: TeamSetup, layout: Any) -> None:
        from da3c_opt.symbolic.arm_step import arm_joints, arm_out_slices, arm_param_slices
        from da3c_opt.symbolic.team_step import ROBOT_OUT

        N, K, n = setup.N, layout.n_robots, arm_joints(layout)
        self.setup = setup
        self.layout = layout
        self.q = np.empty((N, K, n))
        self.tau = np.empty((N, K, n))
        slices = [arm_out_slices(layout, k, ROBOT_OUT) for k in range(K)]
        self.cols = {key: _columns(slices, key) for key in ("q", "bias", "tau", "F_lim")}
        self.ok = _columns(slices, "ok")[:, 0]
        self.scale = _columns([arm_param_slices(layout, k) for k in range(K)], "scale")[:, 0]
        self._scale = np.ones(K)

    def chunk_params(self, p_in: FloatArray, scale: FloatArray) -> None:
        """The force-limit scale (K,) of each robot for the next chunk."""
        p_in[self.scale] = scale
        self._scale = scale.copy()

    def limits(self, Yn: FloatArray) -> FloatArray:
        """(n, K, 2) [N] F_lim of every step of a chunk's outputs Yn (n, ny)."""
        return Yn[:, self.cols["F_lim"]]

    def first_error(self, Yn: FloatArray) -> int | None:
        """The first step of the chunk at which an arm's sample fails (the Python path raises
        there), or ``None``."""
        ok = (Yn[:, self.ok] != 0.0).all(axis=1)
        return None if ok.all() else int(np.argmin(ok))

    def raise_error(self, Yn: FloatArray, i: int, k: int) -> None:
        """Raise the error of the Python path at step k (row i of the chunk): its capability
        (or null-space) call on the logged q and bias, wrapped as :func:`~da3c_opt.team.loop.
        run` wraps it; then (the controllers run after the arms' samples) the controller's
        error of a δ-eroded polygon without the zero force (polytope saturation)."""
        arms = self.setup.arms
        assert arms is not None
        t = k * self.setup.dt
        failed = [j for j in range(len(arms.robots)) if Yn[i, self.ok[j]] == 0.0]
        for j in failed:
            robot = arms.robots[j]
            q, bias = Yn[i, self.cols["q"][j]], Yn[i, self.cols["bias"][j]]
            if self.layout.arm_optimise and k % self.layout.arm_period == 0:
                arms._null_space(robot, q, np.zeros(2))  # raises as sample() does
            J = robot.task_jacobian(q)
            try:
                F_kmax = arms._capability(J, robot.tau_max, bias)
            except InfeasibleError as exc:
                raise InfeasibleError(f"arms at t = {t:.3f} s", str(exc), exc.detail) from None
            if self.layout.arm_polytope and self.setup.aware:
                self._erode(j, J, bias, F_kmax)
        bias = Yn[i, self.cols["bias"][failed[0]]]
        raise InfeasibleError(
            f"arms at t = {t:.3f} s",
            f"arm {failed[0]}: no force is feasible (bias {bias.round(6).tolist()} N m)",
        )

    def _erode(self, j: int, J: FloatArray, bias: FloatArray, F_kmax: FloatArray) -> None:
        """Raise the controller's error (names ``delta``) where robot j's δ-eroded polygon
        (:mod:`da3c_opt.symbolic.arm_polytope`) does not contain the zero force."""
        from da3c_opt.control.saturation import _erode
        from da3c_opt.team.force_sets import torque_force_set

        arms = self.setup.arms
        assert arms is not None
        s = float(self._scale[j])
        A, b = torque_force_set(J, arms.robots[j].tau_max, bias, s)
        keep = np.abs(A).sum(axis=1) > 0.0
        _erode(A[keep], b[keep], self.setup.scenario.team.delta_fraction * (F_kmax * s))

    def store(self, sl: slice, Yn: FloatArray) -> None:
        """Copy one chunk's q and τ into the logs."""
        self.q[sl] = Yn[:, self.cols["q"]]
        self.tau[sl] = Yn[:, self.cols["tau"]]


__all__ = ["ArmLogs", "arm_initial_state", "arm_layout_fields", "arms_reason"]
