"""A perturbed team run on the generated-code engine, where it gives the same result.

:func:`da3c_opt.reliability.simulate_perturbed` with ``engine="auto"`` (or ``"generated"`` /
``"casadi"``) runs here when nothing in the run needs the Python loop's hooks: no measurement
noise, no bus change, no grasp-point error (the scenario's events are the engine's), and a team
the generated engine covers (:func:`da3c_opt.team.generated.applicable`: fixed limits or force
sets with the box or the polytope saturation, arms with the box saturation; a lossy and delayed
bus included). The safety probes are then computed from the logs afterwards, with the same
formulas as :class:`~da3c_opt.reliability.perturbed.SafetyProbes`: each robot's fixed force set,
or its arm's torque force set of the logged configuration, shrunk by the step's force-limit
scale of the events, and zero for a robot switched off. The reference copies and gains are
checked finite on the engine's final state. A run the controller stops (a
:class:`~da3c_opt.errors.Da3cError`, e.g. diverged gains) is run again on the Python loop, so
that a ``truncate`` run keeps exactly the Python loop's steps and message.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from da3c_opt.errors import Da3cError


def generated_reason(case: Any, pert: Any, duration: float | None) -> str | None:
    """Why this run needs the Python loop (``None``: the generated engine gives it)."""
    from da3c_opt.team.generated import applicable

    if any(s != 0.0 for s in pert.noise_std) or pert.bus_from is not None:
        return "measurement noise or a bus change"
    if pert.grasp_error is not None:
        return "grasp-point errors"
    return applicable(case.scenario, True, case.saturation, None, duration)


def run_generated_case(case: Any, setup: Any, engine: str) -> tuple[Any, Any, Any, bool] | None:
    """(logs, poly_ratio (N, K), virtual_tau_ratio (N, K) or None, gains finite) of ``setup``
    on the generated engine; ``None`` when a controller error stopped it (module docstring)."""
    from da3c_opt.team.generated import _config_reason, _layout, run_generated

    if _config_reason(setup.controllers[0].config) is not None:
        return None
    final: list[Any] = []
    try:
        run = run_generated(setup, engine != "casadi", final_state=final)
    except Da3cError:
        return None
    return _probes(case, setup, run, _gains_finite(_layout(setup), setup, final[0]))


def _gains_finite(layout: Any, setup: Any, x: Any) -> bool:
    """Every robot's reference copy and gains (Θ, K_f) in the final state ``x`` are finite: the
    entries the Python loop checks (the state's other entries may hold sentinels, e.g. the
    leak window's t_late = −inf before any late message)."""
    for k in range(setup.scenario.n_robots):
        ss = layout.state_slices(k)
        if not all(np.isfinite(x[ss[name]]).all() for name in ("xref", "theta", "K_f")):
            return False
    return True


def _probes(case: Any, setup: Any, run: Any, gains_finite: bool) -> tuple[Any, Any, Any, bool]:
    F = run.F_applied  # (N, K, 2)
    N, K = F.shape[0], F.shape[1]
    scale = _scales(setup, N)
    act = np.asarray(run.active, dtype=bool)
    poly = np.zeros((N, K))
    vtau = np.zeros((N, K)) if case.limits is not None else None
    for j in range(K):
        on = act[:, j]
        if setup.arms is not None:
            poly[on, j] = _arm_ratio(setup.arms.robots[j], run, j, scale[:, j])[on]
            continue
        if setup.force_sets is not None:
            A, b = setup.force_sets[j].polytope(1.0)
            b = scale[:, j, None] * b[None, :]  # polytope(s): b shrunk by s
        else:
            eye = np.eye(2)
            A, b = np.vstack([eye, -eye]), np.concatenate([run.F_max[:, j], run.F_max[:, j]], 1)
        poly[on, j] = np.max((F[:, j] @ A.T) / b, axis=1)[on]
        if vtau is not None:
            lim = case.limits[j]
            r = np.max(np.abs(lim.bias + F[:, j] @ lim.J) / lim.tau_max, axis=1)
            vtau[on, j] = r[on]
    return run, poly, vtau, gains_finite


class _NoPlant:
    """Stands for the plant when the events are replayed for the force-limit scales only."""

    def set_param(self, kind: str, value: float) -> None:
        pass


def _scales(setup: Any, N: int) -> Any:
    """(N, K) every robot's force-limit scale at every step: the scenario's ``force_scale``
    events replayed as both engines apply them (:func:`~da3c_opt.team.logs.apply_due_events`
    at t = k dt)."""
    from da3c_opt.team.logs import apply_due_events

    sc = setup.scenario
    K = sc.n_robots
    scale, on = np.ones(K), np.ones(K, dtype=bool)
    out = np.ones((N, K))
    events, ev_i, plant = list(sc.events), 0, cast(Any, _NoPlant())
    for k in range(N):
        ev_i = apply_due_events(events, ev_i, k * setup.dt, plant, setup.names, scale, on)
        out[k] = scale
    return out


def _arm_ratio(robot: Any, run: Any, j: int, scale: Any) -> Any:
    """(N,) arm j's largest (A F_applied)_i / b_i over its torque force set of each step
    (:func:`~da3c_opt.team.force_sets.torque_force_set` at the step's ``scale`` (N,), as the
    loop's probes): J from the logged q, the bias from the logged τ = bias + Jᵀ F_applied."""
    from da3c_opt.team.force_sets import torque_force_set

    F, q, tau = run.F_applied[:, j], run.q[:, j], run.tau[:, j]
    out = np.empty(F.shape[0])
    for n in range(F.shape[0]):
        J = robot.task_jacobian(q[n])
        A, b = torque_force_set(J, run.tau_max[j], tau[n] - J.T @ F[n], float(scale[n]))
        out[n] = np.max((A @ F[n]) / b)
    return out


__all__ = ["generated_reason", "run_generated_case"]
