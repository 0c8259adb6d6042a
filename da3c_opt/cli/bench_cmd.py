"""``da3c bench [--quick] [--json] [--markdown FILE] [--only SECTION]``: the one benchmark report.

The measurement code lives in the repository's ``benchmarks/`` directory (the per-topic scripts
and their aggregator ``benchmarks/report.py``), next to the package: benchmarks compare us with
peers (CVXPY solvers, pycapacity, interpreted CasADi) that a user of the library does not need,
so they are not shipped in the wheel. ``da3c bench`` therefore finds ``benchmarks/`` relative to
the package (an editable install or a source checkout), or at ``$DA3C_BENCHMARKS``; from an
install without the repository it says so in one line and exits 2.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from da3c_opt.errors import Da3cError, InvalidInputError

#: section names of benchmarks/report.py (kept here so that ``da3c --help`` needs no import)
SECTIONS = (
    "capability",
    "team",
    "manipulability",
    "tracking",
    "control",
    "sim",
    "engines",
    "pybullet",
)


def benchmarks_dir() -> Path:
    """The repository's ``benchmarks/`` directory (``$DA3C_BENCHMARKS`` overrides).

    Raises:
        Da3cError: no ``benchmarks/report.py`` there (installed without the repository).
    """
    env = os.environ.get("DA3C_BENCHMARKS")
    d = Path(env) if env else Path(__file__).resolve().parents[2] / "benchmarks"
    if not (d / "report.py").is_file():
        raise Da3cError(
            f"benchmarks not found at {d}: 'da3c bench' needs the source repository (clone it "
            "and 'pip install -e .', or set DA3C_BENCHMARKS to its benchmarks/ directory)"
        )
    return d


def load_report_module() -> ModuleType:
    """Import ``benchmarks/report.py`` by path (``benchmarks/`` is not an installed package)."""
    d = benchmarks_dir()
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))  # the per-topic scripts import each other by plain name
    spec = importlib.util.spec_from_file_location("da3c_benchmarks_report", d / "report.py")
    if spec is None or spec.loader is None:  # pragma: no cover
        raise Da3cError(f"cannot import {d / 'report.py'}")
    module = importlib.util.module_from_spec(spec)
    sys.modules["da3c_benchmarks_report"] = module
    spec.loader.exec_module(module)
    return module


def register(sub: Any) -> None:
    """Add ``da3c bench``."""
    p = sub.add_parser(
        "bench",
        help="every benchmark side by side with its peers, one table of ratios and targets",
        description="Run every benchmark of the project (capability, manipulability Jacobian, "
        "tracking step, controller step, numeric simulator and PyBullet real-time factors) "
        "side by side with the peers measured in the same run, and print one table: metric, "
        "ours, peer, ratio, target, met?, with the machine noted. Needs the source repository "
        "(benchmarks/).",
    )
    p.add_argument("--quick", action="store_true", help="short runs (smoke test / CI)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--markdown", metavar="FILE", default=None, help="also write the table as markdown here"
    )
    p.add_argument(
        "--only",
        action="append",
        choices=SECTIONS,
        default=None,
        help="run only this section (repeatable)",
    )
    p.set_defaults(func=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    """Run the report (``benchmarks/report.py``'s ``run_cli``)."""
    module = load_report_module()
    unknown = set(args.only or ()) - set(module.SECTIONS)
    if unknown:  # pragma: no cover - SECTIONS mirrors report.SECTIONS
        raise Da3cError(f"only: unknown sections {sorted(unknown)}")
    if args.markdown is not None and not Path(args.markdown).resolve().parent.is_dir():
        raise InvalidInputError("markdown", "a file in an existing directory", args.markdown)
    return int(module.run_cli(args))
