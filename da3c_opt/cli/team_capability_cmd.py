"""``da3c team-capability TEAM.toml [--backend B] [--solver S] [--json] [--plot FILE.png]``.

The team's object-wrench polytope W = ⊕_k G_k P_k (vertices, facets, volume), the largest
object wrench along the file's direction with each robot's share, and the team's largest
centred box (:mod:`da3c_opt.capability.team`; file format in
:mod:`da3c_opt.capability.team_problem`).
"""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    """Add ``da3c team-capability``."""
    p = sub.add_parser(
        "team-capability",
        help="object wrenches a team can apply together: polytope, directional maximum, box",
        description="The exact team wrench polytope (Minkowski sum of the robots' grasp-mapped "
        "force polytopes), the largest object wrench along the file's direction with each "
        "robot's share, and the largest centred box.",
    )
    p.add_argument("team", metavar="TEAM.toml", help="a team problem file")
    p.add_argument("--backend", default="exact", help="exact, polytope, cvxpy, closed_form")
    p.add_argument("--solver", default=None, help="solver within the backend (cvxpy)")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="write the figure here")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_team_capability)


def run_team_capability(args: argparse.Namespace) -> int:
    """Solve and print (or emit JSON for) one team problem."""
    from da3c_opt.capability.team import (
        team_max_box,
        team_max_wrench_along,
        team_wrench_polytope,
    )
    from da3c_opt.capability.team_problem import load_team
    from da3c_opt.cli.capability_cmd import _emit_json, _fmt_vec, _quiet_stdout
    from da3c_opt.errors import InfeasibleError

    with _quiet_stdout(True):
        prob = load_team(args.team)
        members = prob.build()
        T = team_wrench_polytope(members)
        res = team_max_wrench_along(members, prob.direction, args.backend, args.solver)
        try:
            box: Any = team_max_box(members)
        except InfeasibleError:
            box = None
        labels = [st.robot or st.urdf or "?" for st, _ in prob.members]
        if args.plot is not None:
            import matplotlib.pyplot as plt

            from da3c_opt.plots.team_polytope import plot_team_polytope

            fig, _ = plot_team_polytope(
                members,
                prob.direction,
                planar=prob.planar,
                names=labels,
                title=prob.name,
                path=args.plot,
            )
            plt.close(fig)
    out = {
        "problem": prob.name,
        "source": prob.source,
        "planar": prob.planar,
        "robots": labels,
        "direction": list(prob.direction),
        "polytope": {
            "n_vertices": int(T.vertices.shape[0]),
            "n_facets": int(T.A.shape[0]),
            "rank": T.polytope.rank,
            "volume": T.volume,
            "vertices": T.vertices,
        },
        "result": res.to_dict(),
        "box": None if box is None else {"half_widths": box.half_widths, "scale": box.scale},
        "plot": args.plot,
    }
    if args.json:
        _emit_json(out)
        return 0
    unit = "N, N, N·m" if prob.planar else "N ×3, N·m ×3"
    lines = [
        f"team           {prob.name}   ({prob.source})",
        f"robots         {', '.join(labels)}",
        f"wrench set     {T.vertices.shape[0]} vertices, {T.A.shape[0]} facets, "
        f"volume {T.volume:.6g}",
        f"direction      {_fmt_vec(prob.direction)}",
        f"team maximum   {res.magnitude:.6g} along the direction ({res.backend})",
        f"wrench         {_fmt_vec(res.wrench)} [{unit}]",
    ]
    for name, s in zip(labels, res.shares, strict=True):
        lines.append(f"  share {name:<10s}{_fmt_vec(s)}")
    if box is not None:
        lines.append(f"largest box    ±{_fmt_vec(box.half_widths)}")
    if args.plot:
        lines.append(f"figure         {args.plot}")
    print("\n".join(lines))
    return 0
