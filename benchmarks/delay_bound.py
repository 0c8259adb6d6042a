"""What a delay removes from the team's reference, estimated from the zero-delay run
(``docs/robust-adaptation.md``, "Delay: what the lag costs and what helps").

For each random team (:func:`da3c_opt.reliability.random_case`, zero delay, no loss) the run's
deficiencies ΔF_j(t) give, for a delay τ, the part of the robots' mean reference copy that is
still in flight at t, ((K − 1)/K) Σ_j ∫_{t−τ}^{t} B* ΔF_j ds (the teammates' terms,
K_fᵀ ≈ G_kᵀ, the contraction of A* over τ neglected), and what a zero-order hold of each
sender's last received term leaves of it, ((K − 1)/K) Σ_j ∫_{t−τ}^{t} B* (ΔF_j(s) −
ΔF_j(t − τ)) ds. Printed per team: the zero-delay error of the campaign metric, and the two
quantities in the same metric (time mean of (|·_x| + |·_y|)/2) [m/s].

    python benchmarks/delay_bound.py --seeds 59,76 --delay 0.1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np


def lag_terms(seed: int, delay: float, duration: float = 2.0) -> dict[str, float]:
    from da3c_opt.reliability import check_safety, random_case, simulate_perturbed

    case = random_case(seed, duration, delays=(0.0, 0.1), drops=(0.0, 0.5))
    sc = case.scenario
    ctrl = dataclasses.replace(sc.controller, adaptation="robust")
    bus = dataclasses.replace(sc.bus, delay=0.0, drop=0.0)
    case = dataclasses.replace(case, scenario=dataclasses.replace(sc, controller=ctrl, bus=bus))
    pr = simulate_perturbed(case, truncate=True, engine="auto")
    rep = check_safety(pr)
    run = pr.run
    dt = run.dt
    K = run.deficiency.shape[1]
    m_star = case.params["mass"] * case.params["nominal_fraction"]
    dF = run.deficiency[:, :, :2].sum(axis=1)  # (N, 2) Σ_j ΔF_j [N]
    n = int(round(delay / dt))
    c = np.vstack([np.zeros((1, 2)), np.cumsum(dF, axis=0) * dt])  # ∫_0^{t_i}
    N = dF.shape[0]
    lag = np.zeros((N, 2))
    zoh = np.zeros((N, 2))
    for i in range(N):
        i0 = max(0, i - n)
        lag[i] = c[i + 1] - c[i0 + 1]
        zoh[i] = lag[i] - (i - i0) * dt * dF[i0]
    scale = (K - 1) / K / m_star
    metric = lambda a: float(0.5 * np.abs(scale * a).mean(axis=0).sum())  # noqa: E731
    return {
        "seed": seed,
        "arms": bool(case.params["arms"]),
        "error_0": 0.5 * (rep.mean_abs_error[0] + rep.mean_abs_error[1]),
        "in_flight": metric(lag),
        "after_hold": metric(zoh),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", required=True)
    ap.add_argument("--delay", type=float, default=0.1)
    args = ap.parse_args(argv)
    for s in args.seeds.split(","):
        print(json.dumps(lag_terms(int(s), args.delay)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
