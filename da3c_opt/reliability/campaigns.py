"""Tables of the safety campaigns: result directories of ``da3c reliability safety`` joined.

A campaign is one set of random teams (duration, delay and drop lists) run with one or more
adaptation laws, often in several result directories (blocks of seeds, or a directory grown
with a larger ``--scenarios``). :func:`join_campaigns` reads the directories (each one's spec
record ``sweep.json`` and table ``results.csv``) or per-team tables written by
:func:`teams_csv` (the joined teams of earlier campaigns), groups them by campaign and law,
joins the blocks seed by seed (an overlap must agree), and keeps the seeds every law of the campaign
finished, so the laws are compared on the same teams. :func:`block` counts the diverged and
violating runs and gives the error distribution of the others; :func:`campaign_tables` does
it overall, per delay, per drop, per (delay, drop), for arm teams and fixed-polygon teams;
:func:`markdown` prints the tables.

Error: per team, (mean |e_x| + mean |e_y|)/2 against the team's modified reference [m/s]
(:func:`da3c_opt.sweep.target_reliability.run_safety`), over the teams that neither diverged
nor violated. Percentiles: linear interpolation (``numpy.percentile``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt.errors import InvalidInputError

#: the per-team values kept from a results table (the target's metrics)
TEAM_FIELDS = (
    "delay",
    "drop",
    "arms",
    "diverged",
    "violating",
    "error",
    "max_force_ratio",
    "max_torque_ratio",
    "messages",
    "t_stop",
)
#: two blocks' rows of one seed agree when their values differ by at most this (relative)
AGREE_RTOL = 1e-9


@dataclass(frozen=True)
class Team:
    """One finished team of a campaign: its seed (``scenario``) and :data:`TEAM_FIELDS`."""

    scenario: int
    values: dict[str, float]

    def __getitem__(self, name: str) -> float:
        return self.values[name]


def teams_of_rows(rows: Iterable[Any]) -> tuple[list[Team], list[dict[str, Any]]]:
    """(finished teams, failed runs) of sweep rows (:class:`da3c_opt.sweep.store.Row`)."""
    teams, failed = [], []
    for r in rows:
        if r.status != "ok":
            failed.append({"scenario": int(r.param("scenario")), "error": r.cells.get("error")})
            continue
        vals = {}
        for name in TEAM_FIELDS:
            v = r.metric(name)
            vals[name] = math.nan if v is None else float(v)
        teams.append(Team(int(r.param("scenario")), vals))
    return teams, failed


def error_quantiles(values: Sequence[float], detail: bool = False) -> dict[str, float | None]:
    """{p50, p99, max} of ``values`` [m/s] (``None`` each when empty); with ``detail`` also
    p90 and the mean. Percentiles: linear interpolation (``numpy.percentile``)."""
    keys = ("p50", "p99", "max") + (("p90", "mean") if detail else ())
    if not values:
        return dict.fromkeys(keys)
    a = np.asarray(values, dtype=float)
    out: dict[str, float | None] = {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }
    if detail:
        out["p90"] = float(np.percentile(a, 90))
        out["mean"] = float(a.mean())
    return out


def completed(team: Team) -> bool:
    """The team neither diverged nor violated (its error enters the distribution)."""
    return team["diverged"] == 0 and team["violating"] == 0


def block(teams: Sequence[Team], detail: bool = False) -> dict[str, Any]:
    """Counts and the error distribution of ``teams``: ``scenarios``, ``diverged``,
    ``violating_runs``, ``completed``, ``error`` {p50, p99, max} [m/s] (with ``detail`` also
    p90 and mean, :func:`error_quantiles`) over the teams that neither diverged nor violated,
    and the largest force ratio. The one summary of a campaign: the in-process outcomes of
    :func:`da3c_opt.reliability.summarise_campaign` come here too."""
    done = [t for t in teams if completed(t)]
    ratios = [t["max_force_ratio"] for t in teams if math.isfinite(t["max_force_ratio"])]
    return {
        "scenarios": len(teams),
        "diverged": sum(t["diverged"] > 0 for t in teams),
        "violating_runs": sum(t["violating"] > 0 for t in teams),
        "completed": len(done),
        "error": error_quantiles([t["error"] for t in done], detail),
        "max_force_ratio": max(ratios) if ratios else None,
    }


def _key(v: float) -> str:
    return f"{v:g}"


def p99_ratios(by_delay: dict[str, dict[str, Any]]) -> dict[str, float | None]:
    """Each delay's error p99 over the zero-delay p99 (``None`` without both)."""
    zero = by_delay.get("0", {}).get("error", {}).get("p99")
    out: dict[str, float | None] = {}
    for d, b in by_delay.items():
        if d == "0":
            continue
        p = b["error"]["p99"]
        out[d] = p / zero if p is not None and zero else None
    return out


def campaign_tables(teams: Sequence[Team]) -> dict[str, Any]:
    """:func:`block` overall and per group: ``by_delay``, ``by_drop``, ``by_delay_drop``
    (keys ``"delay/drop"``), ``arms``, ``fixed``; ``p99_ratio`` (:func:`p99_ratios`) and the
    ``stopped`` teams (scenario, delay [s], drop, t_stop [s])."""
    out = block(teams)
    delays = sorted({t["delay"] for t in teams})
    drops = sorted({t["drop"] for t in teams})
    out["by_delay"] = {_key(d): block([t for t in teams if t["delay"] == d]) for d in delays}
    out["by_drop"] = {_key(p): block([t for t in teams if t["drop"] == p]) for p in drops}
    out["by_delay_drop"] = {
        f"{_key(d)}/{_key(p)}": block([t for t in teams if t["delay"] == d and t["drop"] == p])
        for d in delays
        for p in drops
    }
    out["arms"] = block([t for t in teams if t["arms"] > 0])
    out["fixed"] = block([t for t in teams if t["arms"] == 0])
    out["p99_ratio"] = p99_ratios(out["by_delay"])
    out["stopped"] = [
        {
            "scenario": t.scenario,
            "delay": t["delay"],
            "drop": t["drop"],
            "t_stop": t["t_stop"],
            "diverged": bool(t["diverged"] > 0),
        }
        for t in teams
        if t["diverged"] > 0 or t["violating"] > 0
    ]
    return out


# --------------------------------------------------------------------------- directories
@dataclass(frozen=True)
class ResultDir:
    """One result directory of ``da3c reliability safety``: its settings and teams."""

    path: Path
    duration: float
    delays: str
    drops: str
    law: str
    teams: tuple[Team, ...]
    failed: tuple[dict[str, Any], ...]

    @property
    def campaign(self) -> tuple[float, str, str]:
        return (self.duration, self.delays, self.drops)


def read_result_dir(path: str | Path) -> ResultDir:
    """Read ``path/sweep.json`` (it must be a ``reliability_safety`` sweep) and its table.

    Raises:
        InvalidInputError: on ``directory``: no record, another target, a damaged record.
    """
    from da3c_opt.sweep.outdir import RECORD, open_nofollow
    from da3c_opt.sweep.store import read_table

    p = Path(path)
    try:
        with open_nofollow(p / RECORD, "r") as f:
            spec = json.loads(f.read(1 << 22))["spec"]
        base = spec["base"]
        target = spec["target"]
        duration = float(base["duration"])
        delays, drops = str(base["delays"]), str(base["drops"])
        law = str(base["adaptation"])
        exchange = str(base.get("exchange", "paper"))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InvalidInputError(
            "directory", f"a result directory of 'da3c reliability safety' ({exc})", str(p)
        ) from None
    except Exception as exc:  # OutputError: missing or a link
        raise InvalidInputError(
            "directory", f"a result directory with a readable {RECORD} ({exc})", str(p)
        ) from None
    if target != "reliability_safety":
        raise InvalidInputError("directory", "a 'reliability safety' sweep", f"{p}: {target}")
    if exchange != "paper":
        law = f"{law}+{exchange}"
    teams, failed = teams_of_rows(read_table(p / "results.csv"))
    return ResultDir(p, duration, delays, drops, law, tuple(teams), tuple(failed))


def _agree(a: Team, b: Team) -> bool:
    for name in TEAM_FIELDS:
        x, y = a[name], b[name]
        if not (x == y or abs(x - y) <= AGREE_RTOL * max(abs(x), abs(y))):
            return False
    return True


def _join(dirs: Sequence[ResultDir]) -> dict[int, Team]:
    seen: dict[int, tuple[Team, Path]] = {}
    for d in dirs:
        for t in d.teams:
            old = seen.get(t.scenario)
            if old is not None and not _agree(old[0], t):
                raise InvalidInputError(
                    "directory",
                    f"blocks that agree on their common seeds; seed {t.scenario} differs "
                    f"between {old[1]} and",
                    str(d.path),
                )
            seen[t.scenario] = (t, d.path)
    return {s: t for s, (t, _) in seen.items()}


def read_sources(path: str | Path) -> list[ResultDir]:
    """A result directory (:func:`read_result_dir`), or a per-team table written by
    :func:`teams_csv` (a ``.csv`` file; one :class:`ResultDir` per campaign and law)."""
    p = Path(path)
    if p.suffix == ".csv" and not p.is_dir():
        return read_teams_csv(p)
    return [read_result_dir(p)]


def _grouped(paths: Sequence[str | Path]) -> list[tuple[tuple[float, str, str], Any]]:
    """[(campaign key, {law: (sources, {seed: Team})})], sorted by key."""
    if not paths:
        raise InvalidInputError("directory", "at least one result directory", list(paths))
    groups: dict[tuple[float, str, str], dict[str, list[ResultDir]]] = {}
    for d in (d for p in paths for d in read_sources(p)):
        groups.setdefault(d.campaign, {}).setdefault(d.law, []).append(d)
    return [
        (key, {law: (ds, _join(ds)) for law, ds in sorted(laws.items())})
        for key, laws in sorted(groups.items())
    ]


def _common(laws: dict[str, Any]) -> list[int]:
    return sorted(set.intersection(*(set(teams) for _, teams in laws.values())))


def join_campaigns(paths: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The campaigns of the result directories ``paths`` (module docstring), in order of
    duration: ``duration`` [s], ``delays``, ``drops`` (as given), ``laws``, ``seeds`` (the
    common ones, sorted), ``directories``, and per law its :func:`campaign_tables` over the
    common seeds plus ``extra_seeds`` (finished by this law only) and ``failed_runs``.

    Raises:
        InvalidInputError: no directory, an unreadable one, or blocks that disagree.
    """
    out = []
    for key, laws in _grouped(paths):
        common = _common(laws)
        entry: dict[str, Any] = {
            "duration": key[0],
            "delays": key[1],
            "drops": key[2],
            "laws": list(laws),
            "seeds": common,
            "directories": [str(d.path) for ds, _ in laws.values() for d in ds],
        }
        for law, (ds, teams) in laws.items():
            tab = campaign_tables([teams[s] for s in common])
            tab["extra_seeds"] = len(teams) - len(common)
            tab["failed_runs"] = [f for d in ds for f in d.failed]
            entry[law] = tab
        out.append(entry)
    return out


#: the leading columns of :func:`teams_csv`, then :data:`TEAM_FIELDS`
CSV_KEYS = ("duration", "delays", "drops", "seed", "law")


def teams_csv(paths: Sequence[str | Path]) -> str:
    """One line per (campaign, common seed, law) of the sources ``paths`` (directories or
    such tables): :data:`CSV_KEYS` and :data:`TEAM_FIELDS` (exact floats). It can be read
    back as a source (:func:`read_teams_csv`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*CSV_KEYS, *TEAM_FIELDS])
    for key, laws in _grouped(paths):
        for s in _common(laws):
            for law, (_, teams) in laws.items():
                vals = [repr(teams[s][n]) for n in TEAM_FIELDS]
                w.writerow([f"{key[0]:g}", key[1], key[2], s, law, *vals])
    return buf.getvalue()


def read_teams_csv(path: str | Path) -> list[ResultDir]:
    """The campaigns and laws of a table written by :func:`teams_csv`.

    Raises:
        InvalidInputError: on ``directory``: unreadable, other columns, or a bad value.
    """
    p = Path(path)
    out: dict[tuple[float, str, str, str], list[Team]] = {}
    try:
        with p.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != (*CSV_KEYS, *TEAM_FIELDS):
                raise ValueError(f"columns {', '.join((*CSV_KEYS, *TEAM_FIELDS))}")
            for line in reader:
                key = (float(line["duration"]), line["delays"], line["drops"], line["law"])
                vals = {n: float(line[n]) for n in TEAM_FIELDS}
                out.setdefault(key, []).append(Team(int(line["seed"]), vals))
    except (OSError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise InvalidInputError(
            "directory", f"a result directory or a per-team table ({exc})", str(p)
        ) from None
    return [ResultDir(p, k[0], k[1], k[2], k[3], tuple(t), ()) for k, t in out.items()]


# --------------------------------------------------------------------------- markdown
def _f(v: float | None, digits: int = 4) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _ranges(seeds: Sequence[int]) -> str:
    parts, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(f"{seeds[i]}" if i == j else f"{seeds[i]}–{seeds[j]}")
        i = j + 1
    return ", ".join(parts) if parts else "none"


def _ms(d: str) -> str:
    return f"{float(d) * 1000:g} ms"


def _rows(law: str, tab: dict[str, Any]) -> list[str]:
    groups = [("all", tab)]
    groups += [(f"delay {_ms(d)}", b) for d, b in tab["by_delay"].items()]
    groups += [(f"drop {p}", b) for p, b in tab["by_drop"].items()]
    groups += [
        (f"delay {_ms(k.split('/')[0])}, drop {k.split('/')[1]}", b)
        for k, b in tab["by_delay_drop"].items()
    ]
    groups += [("arms", tab["arms"]), ("fixed polygons", tab["fixed"])]
    lines = []
    for name, b in groups:
        e = b["error"]
        lines.append(
            f"| {law}, {name} | {b['scenarios']} | {b['diverged']} | {b['violating_runs']} | "
            f"{_f(e['p50'])} | {_f(e['p99'])} | {_f(e['max'])} | {_f(b['max_force_ratio'], 9)} |"
        )
    return lines


def markdown(campaigns: Sequence[dict[str, Any]]) -> str:
    """The tables of :func:`join_campaigns` as Markdown: per campaign, the counts and error
    quantiles per law and group, the p99 ratio to zero delay, and the stopped teams."""
    out: list[str] = []
    for c in campaigns:
        n = len(c["seeds"])
        out.append(
            f"**{n} teams × {c['duration']:g} s, delays {{{c['delays']}}} s, drops "
            f"{{{c['drops']}}}**, laws {', '.join(c['laws'])}, seeds {_ranges(c['seeds'])}."
        )
        out.append("")
        out.append(
            "| law, group | teams | diverged | violating runs | error p50 | p99 | max "
            "| max force ratio |"
        )
        out.append("|---|---|---|---|---|---|---|---|")
        for law in c["laws"]:
            out += _rows(law, c[law])
        out.append("")
        delays = list(c[c["laws"][0]]["by_delay"])
        out.append("| delay | " + " | ".join(f"{law} p99 | × 0 ms" for law in c["laws"]) + " |")
        out.append("|---|" + "---|---|" * len(c["laws"]))
        for d in delays:
            cells = []
            for law in c["laws"]:
                p99 = c[law]["by_delay"][d]["error"]["p99"]
                r = 1.0 if d == "0" else c[law]["p99_ratio"].get(d)
                cells += [_f(p99), "—" if r is None else f"{r:.1f}×"]
            out.append(f"| {_ms(d)} | " + " | ".join(cells) + " |")
        out.append("")
        for law in c["laws"]:
            st = c[law]["stopped"]
            listed = ", ".join(
                f"({s['scenario']}, {_ms(_key(s['delay']))}, {s['drop']:g}, {s['t_stop']:.3f} s)"
                for s in st
            )
            out.append(
                f"Stopped or violating `{law}` teams (seed, delay, drop, t_stop): "
                f"{listed if st else 'none'}."
            )
            out.append("")
    return "\n".join(out).rstrip() + "\n"


__all__ = [
    "CSV_KEYS",
    "TEAM_FIELDS",
    "ResultDir",
    "Team",
    "block",
    "campaign_tables",
    "join_campaigns",
    "markdown",
    "p99_ratios",
    "read_result_dir",
    "read_sources",
    "read_teams_csv",
    "teams_csv",
    "teams_of_rows",
]
