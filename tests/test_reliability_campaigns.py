"""Growing a safety campaign, and joining result directories into the campaign tables
(``da3c reliability safety`` with a larger ``--scenarios``; ``da3c reliability summary``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from da3c_opt.cli import main
from da3c_opt.errors import ScenarioError
from da3c_opt.reliability.campaigns import join_campaigns, markdown
from da3c_opt.sweep import read_table, spec_from_dict
from da3c_opt.sweep.outdir import check_spec_record, write_spec_record

DUR = "0.05"
LISTS = ["--delays", "0,0.1", "--drops", "0,0.5"]


def _safety(out: Path, n: int, law: str = "robust", seed0: int = 0) -> dict:
    argv = ["reliability", "safety", "--scenarios", str(n), "--duration", DUR, *LISTS]
    argv += ["--adaptation", law, "--seed0", str(seed0), "--engine", "python"]
    argv += ["--json", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    return argv


def _metrics(path: Path) -> dict[str, dict[str, str]]:
    """scenario -> the row's metric cells and run id (exact strings)."""
    out = {}
    for r in read_table(path / "results.csv"):
        cells = {k: v for k, v in r.cells.items() if k.startswith("metric.")}
        out[r.param("scenario")] = {**cells, "run_id": r.run_id, "elapsed": r.cells["elapsed_s"]}
    return out


def test_growing_a_campaign_equals_a_fresh_one(tmp_path, capsys):
    """4 teams, then the same command with 6: the first 4 rows are kept (not run again, their
    recorded run times unchanged), and all 6 equal a fresh 6-team campaign cell for cell."""
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    _safety(grown, 4)
    first = _metrics(grown)
    _safety(grown, 6)
    out_grown = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    _safety(fresh, 6)
    out_fresh = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    g, f = _metrics(grown), _metrics(fresh)
    assert sorted(g, key=int) == [str(i) for i in range(6)]
    for s, cells in first.items():
        assert g[s] == cells  # kept as they were, elapsed time included: not run again
    for s in f:
        assert {k: v for k, v in g[s].items() if k != "elapsed"} == {
            k: v for k, v in f[s].items() if k != "elapsed"
        }
    for key in ("scenarios", "diverged", "violating_runs", "error", "by_delay"):
        assert out_grown[key] == out_fresh[key]


def test_other_changes_are_still_refused(tmp_path, capsys):
    out = tmp_path / "c"
    _safety(out, 3)
    capsys.readouterr()
    for change in (["--scenarios", "2"], ["--seed0", "1"], ["--duration", "0.2"]):
        argv = ["reliability", "safety", "--scenarios", "3", "--duration", DUR, *LISTS]
        argv += ["--adaptation", "robust", "--engine", "python", "--no-progress"]
        argv += ["--out", str(out), *change]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "changed: " in err[0], change


def _spec(scenarios, engines):
    return spec_from_dict(
        {
            "name": "g",
            "target": "reliability_safety",
            "seed": 0,
            "samples": 1,
            "base": {"duration": 0.1},
            "parameters": {"scenario": {"grid": scenarios}, "engine": {"grid": engines}},
        },
        name="g",
    )


def test_only_the_outermost_grid_parameter_grows(tmp_path):
    """Appending to the outermost grid parameter keeps every old run's index; appending to an
    inner one would move them, so it is refused (as would reordering the old values)."""
    from da3c_opt.sweep.spec import expand

    write_spec_record(tmp_path, _spec([0, 1], ["python"]))
    table = tmp_path / "results.csv"
    check_spec_record(tmp_path, _spec([0, 1, 2], ["python"]), table)
    old = {r.run_id for r in expand(_spec([0, 1], ["python"]))}
    assert old <= {r.run_id for r in expand(_spec([0, 1, 2], ["python"]))}
    with pytest.raises(ScenarioError, match="changed: parameters.scenario"):
        check_spec_record(tmp_path, _spec([1, 0, 2], ["python"]), table)
    with pytest.raises(ScenarioError, match="changed: parameters.engine"):
        check_spec_record(tmp_path, _spec([0, 1], ["python", "auto"]), table)
    assert not old <= {r.run_id for r in expand(_spec([0, 1], ["python", "auto"]))}


def _errors(path: Path, seeds: set[int]) -> list[float]:
    out = []
    for r in read_table(path / "results.csv"):
        s = int(r.param("scenario"))
        if s in seeds and r.metric("diverged") == 0 and r.metric("violating") == 0:
            out.append(float(r.cells["metric.error"]))
    return out


def test_summary_joins_blocks_on_the_common_seeds(tmp_path, capsys):
    """Two robust blocks (seeds 0-1 and 1-3, overlapping at 1) and a paper block of seeds 0-2:
    the summary counts seeds 0-2 for both laws, with the quantiles of the tables' errors."""
    a, b, p = tmp_path / "a", tmp_path / "b", tmp_path / "p"
    _safety(a, 2)
    _safety(b, 3, seed0=1)
    _safety(p, 3, law="paper")
    capsys.readouterr()
    teams = tmp_path / "teams.csv"
    argv = ["reliability", "summary", str(a), str(b), str(p), "--json", "--teams", str(teams)]
    assert main(argv) == 0
    (c,) = json.loads(capsys.readouterr().out)["campaigns"]
    assert c["seeds"] == [0, 1, 2] and c["laws"] == ["paper", "robust"]
    assert c["robust"]["extra_seeds"] == 1 and c["paper"]["extra_seeds"] == 0
    for law, dirs in (("robust", (a, b)), ("paper", (p,))):
        errs = sorted({e for d in dirs for e in _errors(d, {0, 1, 2})})
        tab = c[law]
        assert tab["scenarios"] == 3
        assert tab["error"]["p99"] == pytest.approx(np.percentile(errs, 99), rel=1e-12)
        assert tab["error"]["max"] == max(errs)
        assert sum(x["scenarios"] for x in tab["by_delay_drop"].values()) == 3
    with teams.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and {r["law"] for r in rows} == {"robust", "paper"}
    # the per-team table is a source too: read back, it gives the same tables
    (again,) = join_campaigns([teams])
    for law in ("robust", "paper"):
        for key in ("scenarios", "error", "by_delay_drop", "arms", "fixed", "stopped"):
            assert again[law][key] == c[law][key]
    (mixed,) = join_campaigns([teams, a])  # agrees with the directory it came from
    assert mixed["seeds"] == [0, 1, 2]
    assert main(["reliability", "summary", str(a), str(b), str(p)]) == 0
    text = capsys.readouterr().out
    assert text == markdown(join_campaigns([a, b, p]))
    assert "| robust, all | 3 |" in text and "| paper, all | 3 |" in text


def test_summary_refuses_disagreeing_blocks_and_bad_directories(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    _safety(a, 2)
    _safety(b, 2, seed0=1)
    capsys.readouterr()
    table = b / "results.csv"
    lines = table.read_text().splitlines()
    header = lines[0].split(",")
    col, sc = header.index("metric.error"), header.index("param.scenario")
    i = next(k for k in range(1, len(lines)) if lines[k].split(",")[sc] == "1")
    cells = lines[i].split(",")
    cells[col] = repr(float(cells[col]) * 1.01 + 1e-6)  # seed 1 differs from block a's
    lines[i] = ",".join(cells)
    table.write_text("\n".join(lines) + "\n")
    assert main(["reliability", "summary", str(a), str(b)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "directory" in err[0] and "seed 1" in err[0]
    assert main(["reliability", "summary", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "directory" in err[0]
