"""Writers for team-run logs: one ``.npz`` with every array and one ``.csv`` time series.

CSV columns: ``t``, object pose ``x, y, theta``, velocity ``vx, vy, wz``, desired ``vx_des,
vy_des``, team reference ``vx_ref, vy_ref``, reference input ``Fx_ref, Fy_ref``, then per robot
R: ``R_Fx, R_Fy`` (applied), ``R_Fx_nom, R_Fy_nom`` (nominal F_k), ``R_Fx_max, R_Fy_max`` and
``R_on``. Units SI ([m], [rad], [m/s], [N]).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from da3c_opt.team.logs import TeamRun


def write_npz(run: TeamRun, path: str | Path) -> Path:
    """Every array of ``run`` into a compressed ``.npz`` (arm arrays when present)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "t": run.t,
        "pose": run.pose,
        "xdot": run.xdot,
        "xdot_des": run.xdot_des,
        "xdot_ref": run.xdot_ref,
        "xdot_team_ref": run.xdot_team_ref,
        "F_ref": run.F_ref,
        "F_nominal": run.F_nominal,
        "F_bar": run.F_bar,
        "F_applied": run.F_applied,
        "deficiency": run.deficiency,
        "F_max": run.F_max,
        "active": run.active,
        "sent": run.sent,
        "robots": np.array(run.robots),
    }
    if run.q is not None and run.tau is not None and run.tau_max is not None:
        arrays.update(q=run.q, tau=run.tau, tau_max=run.tau_max)
    np.savez_compressed(p, **arrays)  # type: ignore[arg-type]
    return p


def csv_columns(run: TeamRun) -> list[str]:
    """Column names of :func:`write_csv`."""
    cols = ["t", "x", "y", "theta", "vx", "vy", "wz", "vx_des", "vy_des", "vx_ref", "vy_ref"]
    cols += ["Fx_ref", "Fy_ref"]
    for r in run.robots:
        cols += [f"{r}_Fx", f"{r}_Fy", f"{r}_Fx_nom", f"{r}_Fy_nom", f"{r}_Fx_max", f"{r}_Fy_max"]
        cols += [f"{r}_on"]
    return cols


def write_csv(run: TeamRun, path: str | Path, every: int = 1) -> Path:
    """The main time series as CSV (every ``every``-th sample)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ref = run.xdot_team_ref
    parts = [run.t[:, None], run.pose, run.xdot, run.xdot_des[:, :2], ref[:, :2], run.F_ref[:, :2]]
    for k in range(len(run.robots)):
        parts += [
            run.F_applied[:, k],
            run.F_nominal[:, k],
            run.F_max[:, k],
            run.active[:, k : k + 1].astype(float),
        ]
    data = np.hstack(parts)[:: max(1, int(every))]
    np.savetxt(p, data, delimiter=",", header=",".join(csv_columns(run)), comments="", fmt="%.9g")
    return p
