"""The benchmark report machinery (``benchmarks/report.py`` behind ``da3c bench``), on fake
sections: ratios, targets, failing sections, JSON/markdown output, the CLI wiring. No timing is
asserted (benchmarks are scripts; this only checks how their numbers are reported)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from da3c_opt.cli import bench_cmd, main


@pytest.fixture
def report(monkeypatch: pytest.MonkeyPatch) -> Any:
    module = bench_cmd.load_report_module()

    def fake_ok(quick: bool) -> tuple[dict[str, Any], list[Any]]:
        R = module.Row
        rows = [
            R(
                "fake",
                "solve",
                "s",
                2e-6,
                "peer",
                1e-3,
                module._ratio(1e-3, 2e-6),
                ">= 300x",
                module._at_least(module._ratio(1e-3, 2e-6), 300.0),
            ),
            R("fake", "step", "s", 150e-6, target="< 100 us", met=False),
            R("fake", "rate", "queries/s", 2e6, target=">= 1e+06", met=True),
            R("fake", "rtf", "x real time", math.nan),
        ]
        return {"quick": quick, "value": math.inf}, rows

    def fake_fail(quick: bool) -> tuple[dict[str, Any], list[Any]]:
        raise RuntimeError("peer not installed")

    monkeypatch.setattr(module, "SECTIONS", {"fake": fake_ok, "broken": fake_fail})
    return module


def test_rows_ratios_and_targets(report: Any) -> None:
    rep = report.run_report(quick=True)
    fake = [r for r in rep.rows if r.section == "fake"]
    assert fake[0].ratio == pytest.approx(500.0) and fake[0].met is True
    assert [r.metric for r in rep.missed] == ["step"]
    # the failing section is a row with its error; the other section still ran
    assert "broken" in rep.errors and "peer not installed" in rep.errors["broken"]
    assert any(r.section == "broken" and "peer not installed" in r.note for r in rep.rows)
    assert set(rep.section_seconds) == {"fake", "broken"}
    assert "load_average_start" in rep.machine and rep.machine["cores"] >= 1


def test_text_and_markdown(report: Any, tmp_path: Path) -> None:
    rep = report.run_report(quick=True, only=["fake"])
    text = report.format_text(rep)
    assert "500.0x" in text and "2.0 us" in text and "NO" in text and "machine:" in text
    assert "2 met, 1 missed" in text
    page = tmp_path / "perf.md"
    page.write_text(f"# Perf\n\nintro\n\n{report.MARK_BEGIN}\nold\n{report.MARK_END}\n\ntail\n")
    report.write_markdown(rep, page)
    out = page.read_text()
    assert out.startswith("# Perf\n\nintro") and out.rstrip().endswith("tail")
    assert "old" not in out and "| fake | solve | 2.0 us |" in out
    fresh = report.write_markdown(rep, tmp_path / "new.md").read_text()
    assert report.MARK_BEGIN in fresh and report.MARK_END in fresh


def test_json_is_strict(report: Any) -> None:
    d = report.run_report(quick=True).to_dict()
    text = json.dumps(d, allow_nan=False)  # NaN / inf became null
    back = json.loads(text)
    assert back["sections"]["fake"]["value"] is None
    assert [r["metric"] for r in back["rows"]][:2] == ["solve", "step"]


def test_unknown_section(report: Any) -> None:
    with pytest.raises(KeyError):
        report.run_report(only=["nope"])


def test_cli_json(report: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    md = tmp_path / "p.md"
    # load_report_module re-imports the file: patch the module the CLI will use
    fresh = report

    def load() -> Any:
        return fresh

    import da3c_opt.cli.bench_cmd as bc

    orig = bc.load_report_module
    bc.load_report_module = load  # type: ignore[assignment]
    try:
        assert main(["bench", "--quick", "--json", "--markdown", str(md)]) == 0
    finally:
        bc.load_report_module = orig  # type: ignore[assignment]
    out = json.loads(capsys.readouterr().out)  # stdout is exactly one JSON object
    assert out["quick"] is True and md.exists()


def test_cli_sections_mirror_report() -> None:
    """``da3c bench --only`` choices are the report's sections (kept in sync by hand)."""
    module = bench_cmd.load_report_module()
    assert tuple(module.SECTIONS) == bench_cmd.SECTIONS
