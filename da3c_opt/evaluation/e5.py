"""E5 (the PyBullet team) scored with the same metrics as E2–E4.

:func:`run_view` presents an :class:`~da3c_opt.experiments.e5_result.E5Result` with the fields
:func:`~da3c_opt.evaluation.metrics.controller_metrics` reads (one implementation of every
metric; only the input is adapted):

* ``F_nominal`` ← each robot's command F_k before saturation, ``F_applied`` ← the saturated
  command F_k + ΔF_k sent to the robot controller (the same definition as the numeric team loop;
  the force the coupling *measures* is in the E5 summary's ``max_force``), ``F_max`` ← the
  per-axis limit F_kmax in use, ``active`` ← the robot is on;
* ``xdot_team_ref`` ← the mean of the active robots' reference copies (DA3C: its modified
  reference; baseline: its own unmodified reference-model state);
* ``tau`` ← the logged max_i |τ_i| / τmax_i per robot with ``tau_max`` = 1, so
  ``torque_ratio_max`` is the same ratio as in E3.

There is no oracle for E5: its plant (PyBullet contacts, spring-damper couplings, 7-DOF arm
dynamics and a mobile base) is not the planar rigid-body model the oracle's exact programme
(:mod:`da3c_opt.evaluation.oracle`) is built on; ``controllers.oracle`` is ``None`` with the
reason in ``oracle_reason``.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from da3c_opt.evaluation.metrics import controller_metrics

ORACLE_REASON = (
    "no oracle for E5: the PyBullet plant (contacts, spring-damper couplings, arm dynamics) is "
    "not the planar rigid-body model of the oracle's exact programme"
)
AGNOSTIC_REASON = "not run (add --compare to run the ability-agnostic controller on the same world)"


def run_view(result: Any) -> SimpleNamespace:
    """The team-run fields of an E5 result: ``t`` (T,), ``pose``/``xdot``/``xdot_des``/
    ``xdot_team_ref`` (T, 3), ``F_nominal``/``F_applied``/``F_max`` (T, K, 2) [N], ``active``
    (T, K) bool, ``tau`` (T, K, 1) torque ratios with ``tau_max`` (K, 1) = 1, ``messages``,
    ``bytes``."""
    robots = result.robots

    def stack(field: str) -> Any:
        return np.stack([np.asarray(getattr(r, field), dtype=float) for r in robots], axis=1)

    K = len(robots)
    return SimpleNamespace(
        t=np.asarray(result.t, dtype=float),
        pose=np.asarray(result.position, dtype=float),
        xdot=np.asarray(result.velocity, dtype=float),
        xdot_des=np.asarray(result.xdot_des, dtype=float),
        xdot_team_ref=np.asarray(result.xdot_ref, dtype=float),
        F_nominal=stack("F_nominal"),
        F_applied=stack("F_desired"),
        F_max=stack("F_kmax"),
        active=stack("active") > 0.0,
        tau=stack("torque_ratio")[:, :, None],
        tau_max=np.ones((K, 1)),
        messages=int(result.messages),
        bytes=int(result.bytes),
    )


def e5_table(aware: Any, agnostic: Any = None, scenario: str = "e5") -> dict[str, Any]:
    """The ``--json`` evaluation keys of ``da3c demo`` / ``da3c sim e5``:
    ``{"scenario", "preset", "controllers": {"aware", "agnostic", "oracle"}, ...}``.

    ``aware``/``agnostic`` are E5 results of the same configuration (``agnostic``: with
    ``aware=False``, or ``None`` when not run: then ``agnostic_reason`` says so). ``preset`` is
    ``"file"``: E5's gains are its scenario file's (the ``paper``/``tuned`` presets are E2–E4's).
    """
    controllers: dict[str, Any] = {
        "aware": controller_metrics(run_view(aware)),
        "agnostic": None if agnostic is None else controller_metrics(run_view(agnostic)),
        "oracle": None,
        "oracle_reason": ORACLE_REASON,
    }
    if agnostic is None:
        controllers["agnostic_reason"] = AGNOSTIC_REASON
    return {"scenario": scenario, "preset": "file", "controllers": controllers}
