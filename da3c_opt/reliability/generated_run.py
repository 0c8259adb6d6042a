"""A perturbed team run on the generated-code engine, where it gives the same result.

:func:`da3c_opt.reliability.simulate_perturbed` with ``engine="auto"`` (or ``"generated"`` /
``"casadi"``) runs here when nothing in the run needs the Python loop's hooks: no measurement
noise, no bus change, no grasp-point error, no scenario events, and a team the generated engine
covers (:func:`da3c_opt.team.generated.applicable`) without arms (the probes need each step's
arm polytope, which the engine's logs do not hold); a lossy and delayed bus included. The
safety probes are then computed from the logs afterwards, with the same formulas as
:class:`~da3c_opt.reliability.perturbed.SafetyProbes` (each robot's fixed force set at scale 1:
no events), and the gains are checked finite on the engine's final state.
A run the controller stops (a :class:`~da3c_opt.errors.Da3cError`, e.g. diverged gains) is run
again on the Python loop, so that a ``truncate`` run keeps exactly the Python loop's steps and
message.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from da3c_opt.errors import Da3cError


def generated_reason(case: Any, pert: Any, duration: float | None) -> str | None:
    """Why this run needs the Python loop (``None``: the generated engine gives it)."""
    from da3c_opt.team.generated import applicable

    sc = case.scenario
    if any(s != 0.0 for s in pert.noise_std) or pert.bus_from is not None:
        return "measurement noise or a bus change"
    if pert.grasp_error is not None:
        return "grasp-point errors"
    if sc.events:
        return "scenario events"
    if sc.arms is not None:  # the probes below read fixed force sets, not the arms' of each step
        return "arms (the safety probes need each step's arm polytope)"
    return applicable(sc, True, case.saturation, None, duration)


def run_generated_case(case: Any, setup: Any, engine: str) -> tuple[Any, Any, Any, bool] | None:
    """(logs, poly_ratio (N, K), virtual_tau_ratio (N, K) or None, gains finite) of ``setup``
    on the generated engine; ``None`` when a controller error stopped it (module docstring)."""
    from da3c_opt.team.generated import _config_reason, run_generated

    if _config_reason(setup.controllers[0].config) is not None:
        return None
    final: list[Any] = []
    try:
        run = run_generated(setup, engine != "casadi", final_state=final)
    except Da3cError:
        return None
    return _probes(case, setup, run, final[0])


def _probes(case: Any, setup: Any, run: Any, final: Any) -> tuple[Any, Any, Any, bool]:
    F = run.F_applied  # (N, K, 2); robots off never happen without events
    N, K = F.shape[0], F.shape[1]
    poly = np.zeros((N, K))
    vtau = np.zeros((N, K)) if case.limits is not None else None
    for j in range(K):
        if setup.force_sets is not None:
            A, b = setup.force_sets[j].polytope(1.0)
        else:
            eye = np.eye(2)
            A, b = np.vstack([eye, -eye]), np.concatenate([setup.F_lim0[j], setup.F_lim0[j]])
        poly[:, j] = np.max((F[:, j] @ A.T) / b, axis=1)
        if vtau is not None:
            lim = case.limits[j]
            vtau[:, j] = np.max(np.abs(lim.bias + F[:, j] @ lim.J) / lim.tau_max, axis=1)
    return run, poly, vtau, bool(np.isfinite(final).all())


__all__ = ["generated_reason", "run_generated_case"]
