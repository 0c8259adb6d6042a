"""``python -m benchmarks``: the one benchmark report (see :mod:`benchmarks.report`)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from report import main  # noqa: E402  (benchmarks/report.py, imported by plain name)

if __name__ == "__main__":
    raise SystemExit(main())
