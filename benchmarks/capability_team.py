"""Team capability, motion polytopes and deficiency backends vs their peers.

    python benchmarks/capability_team.py [--quick] [--json]

Rows (median wall-clock times of the same inputs for both sides; the machine is whatever runs
this, so print the load average next to them):

* team wrench polytope of ``problems/team/planar_trio.toml`` (and of five arms: two more
  copies at other grasps): ours (Minkowski sum reduced to a hull whenever the candidate sums
  exceed 4096) vs the brute-force sum of every vertex combination, then one qhull;
* team directional maximum: the exact HiGHS LP vs the facet ray test (polytope built each call)
  and vs CVXPY/CLARABEL;
* velocity polytope of the Panda (7 joints, 3-D): ours vs ``pycapacity.velocity_polytope``;
* deficiency of a saturated command on the iiwa (3-D and 6-D): exact vs CasADi/daqp, CasADi
  qrqp generated C and CVXPY/CLARABEL.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "benchmarks") not in sys.path:  # the scripts import each other by plain name
    sys.path.insert(0, str(ROOT / "benchmarks"))


def _median(fn: Callable[[], Any], repeat: int) -> float:
    """Median wall time [s] after one warm-up call (``capability.median_time``)."""
    from capability import median_time  # benchmarks/capability.py

    fn()
    return median_time(fn, repeat)


def run(quick: bool = False) -> dict[str, Any]:
    """Every row as a dict: metric, ours [s], peer name, peer [s]."""
    from scipy.spatial import ConvexHull

    from da3c_opt.capability.team import team_max_wrench_along, team_wrench_polytope
    from da3c_opt.capability.team_problem import load_team
    from da3c_opt.control.deficiency_compare import deficiency_cases
    from da3c_opt.control.deficiency_problem import deficiency
    from da3c_opt.geometry import velocity_polytope
    from da3c_opt.problems import load
    from da3c_opt.robots import load as load_robot

    rep = 3 if quick else 20
    rows = []
    members = load_team(ROOT / "problems" / "team" / "planar_trio.toml").build()
    imgs = [P.vertices @ G.T for P, G in members]

    def brute() -> Any:
        pts = np.array([sum(c) for c in itertools.product(*imgs)])
        return ConvexHull(pts)

    rows.append(
        {
            "metric": "team wrench polytope (3 planar arms)",
            "ours": _median(lambda: team_wrench_polytope(members), rep),
            "peer_name": "brute-force vertex sums + qhull",
            "peer": _median(brute, rep),
        }
    )
    # a larger team: the same three arms plus two more copies at other grasps
    from da3c_opt.control.object_model import grasp_wrench_map

    big = members + [
        (P, grasp_wrench_map(np.array(r), True))
        for (P, _), r in zip(members[:2], ([0.0, 0.3], [0.0, -0.3]), strict=True)
    ]
    big_imgs = [P.vertices @ G.T for P, G in big]
    rows.append(
        {
            "metric": "team wrench polytope (5 planar arms)",
            "ours": _median(lambda: team_wrench_polytope(big), max(1, rep // 4)),
            "peer_name": "brute-force vertex sums + qhull",
            "peer": _median(
                lambda: ConvexHull(np.array([sum(c) for c in itertools.product(*big_imgs)])),
                max(1, rep // 4),
            ),
        }
    )
    d = [1.0, 0.3, 0.1]
    exact = _median(lambda: team_max_wrench_along(members, d), rep)
    rows.append(
        {
            "metric": "team max wrench along d (exact LP)",
            "ours": exact,
            "peer_name": "facet ray test (polytope each call)",
            "peer": _median(lambda: team_max_wrench_along(members, d, "polytope"), rep),
        }
    )
    rows.append(
        {
            "metric": "team max wrench along d (exact LP)",
            "ours": exact,
            "peer_name": "cvxpy/CLARABEL",
            "peer": _median(lambda: team_max_wrench_along(members, d, "cvxpy"), rep),
        }
    )
    try:
        import pycapacity.robot as pyc

        panda = load_robot("panda")
        J = panda.task_jacobian(panda.q_home)
        dq = np.full(panda.n, 2.0)
        rows.append(
            {
                "metric": "velocity polytope, Panda 3-D",
                "ours": _median(lambda: velocity_polytope(J, dq), rep),
                "peer_name": "pycapacity.velocity_polytope",
                "peer": _median(lambda: pyc.velocity_polytope(J, dq, -dq), rep),
            }
        )
    except ImportError:
        rows.append({"metric": "velocity polytope", "ours": None, "peer_name": "no pycapacity"})
    for name in ("iiwa14_home", "iiwa14_wrench"):
        x = load(name).build()
        P, delta, commands = deficiency_cases(x.J, x.tau_max, x.bias, x.direction)
        F = commands[-1]  # outside: both projections solved
        ours = _median(lambda: deficiency(F, P, delta, 1.0), rep)  # noqa: B023
        for backend, solver in (
            ("casadi", "daqp"),
            ("casadi", "qrqp_codegen"),
            ("cvxpy", "CLARABEL"),
        ):
            rows.append(
                {
                    "metric": f"deficiency, {name} (m = {P.dim}), exact",
                    "ours": ours,
                    "peer_name": f"{backend}/{solver}",
                    "peer": _median(
                        lambda b=backend, s=solver: deficiency(F, P, delta, 1.0, b, s),  # noqa: B023
                        rep,
                    ),
                }
            )
    for r in rows:
        ours, peer = r.get("ours"), r.get("peer")
        r["ratio"] = peer / ours if ours and peer else None
    return {"rows": rows, "loadavg": Path("/proc/loadavg").read_text().split()[:3]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    res = run(a.quick)
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"load average {' '.join(res['loadavg'])}")
    for r in res["rows"]:
        ours = "-" if r.get("ours") is None else f"{r['ours'] * 1e6:.1f} µs"
        peer = "-" if r.get("peer") is None else f"{r['peer'] * 1e6:.1f} µs"
        ratio = "-" if r.get("ratio") is None else f"{r['ratio']:.2f}x"
        print(f"{r['metric']:<45s} ours {ours:>12s}  {r['peer_name']:<38s} {peer:>12s}  {ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
