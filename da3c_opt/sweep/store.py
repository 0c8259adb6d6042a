"""The results table of a sweep (CSV), appended row by row, and resumability.

Columns: ``run_id, index, seed, status, error, elapsed_s``, then ``param.NAME`` for every swept
parameter and ``metric.NAME`` for every kept metric, in spec order. One row per finished run, in
the order runs finish; :func:`read_table` returns them sorted by index.

Durability: every row is written with one ``write`` and flushed at once, so a sweep killed at
any moment loses no finished run. A kill in the middle of a write can leave a partial last line
(no trailing newline); opening the table again cuts it off, and that run is simply done again.
Error messages are kept on one line, so each row is exactly one line of the file.

Resuming: :meth:`ResultsTable.done` gives the run_ids already in the table (the last row of an
id wins, so a failed run retried with ``retry_failed`` is superseded by its new row). A table
whose header does not match the spec (another sweep, other parameters or metrics) is refused.

Values are written exactly: floats as ``repr`` (round-trip), booleans as ``true``/``false``.
A file lock (POSIX ``flock``) refuses a second sweep writing to the same table at once.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from da3c_opt.errors import Da3cError, ScenarioError
from da3c_opt.sweep.execute import RunRecord
from da3c_opt.sweep.outdir import open_nofollow, prepare_out_dir

BASE_COLUMNS = ("run_id", "index", "seed", "status", "error", "elapsed_s")
PARAM_PREFIX = "param."
METRIC_PREFIX = "metric."


def columns(parameters: Sequence[str], metrics: Sequence[str]) -> list[str]:
    """The header of a table with these parameters and metrics."""
    return (
        list(BASE_COLUMNS)
        + [PARAM_PREFIX + p for p in parameters]
        + [METRIC_PREFIX + m for m in metrics]
    )


def format_value(value: Any) -> str:
    """A cell: exact float repr, ``true``/``false``, integers and strings as they are."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


@dataclass(frozen=True)
class Row:
    """A row read back from a table (cells as strings, see :func:`read_table`)."""

    cells: dict[str, str]

    @property
    def run_id(self) -> str:
        return self.cells["run_id"]

    @property
    def index(self) -> int:
        return int(self.cells["index"])

    @property
    def status(self) -> str:
        return self.cells["status"]

    def metric(self, name: str) -> float | None:
        text = self.cells.get(METRIC_PREFIX + name, "")
        return float(text) if text != "" else None

    def param(self, name: str) -> str:
        return self.cells[PARAM_PREFIX + name]


def record_cells(record: RunRecord, header: Sequence[str]) -> list[str]:
    """The cells of ``record`` in the order of ``header``."""
    cells = {
        "run_id": record.run_id,
        "index": str(record.index),
        "seed": str(record.seed),
        "status": record.status,
        "error": record.error,
        "elapsed_s": repr(float(record.elapsed_s)),
    }
    for k, v in record.params.items():
        cells[PARAM_PREFIX + k] = format_value(v)
    for k, v in record.metrics.items():
        cells[METRIC_PREFIX + k] = format_value(float(v))
    return [cells.get(h, "") for h in header]


def _read_rows(path: Path, header: Sequence[str] | None = None) -> Iterator[Row]:
    with open_nofollow(path, "r") as f:
        reader = csv.reader(f)
        file_header = next(reader, None)
        if file_header is None:
            return
        if header is not None and list(file_header) != list(header):
            raise ScenarioError(
                "out",
                f"a results table of this sweep: {path} has columns {file_header}, this spec "
                f"writes {list(header)} (use another --out, or delete the file)",
                str(path),
            )
        for cells in reader:
            if len(cells) != len(file_header):  # a damaged line (never written by us)
                continue
            yield Row(dict(zip(file_header, cells, strict=True)))


def read_table(path: str | Path) -> list[Row]:
    """Rows of a table, the last row of each run_id only, sorted by index."""
    rows: dict[str, Row] = {}
    for row in _read_rows(Path(path)):
        rows[row.run_id] = row
    return sorted(rows.values(), key=lambda r: r.index)


class ResultsTable:
    """An append-only CSV table of run records (see the module docstring).

    Use as a context manager: ``with ResultsTable(path, header) as table: table.append(rec)``.
    """

    def __init__(self, path: str | Path, header: Sequence[str]) -> None:
        self.path = Path(path)
        self.header = list(header)
        self._file: Any = None
        self._lock: Any = None
        self._rows: dict[str, Row] = {}

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> ResultsTable:
        """Lock and open the table (files opened without following symbolic links).

        Raises:
            OutputError: the table or its lock is a symbolic link or cannot be written.
            ScenarioError: the table's header is another sweep's. Da3cError: it is locked.
        """
        prepare_out_dir(self.path.parent)
        self._acquire_lock()
        try:
            self._file = open_nofollow(self.path, "a")
            if self._size() > 0:
                self._repair_tail()
            if self._size() > 0:
                for row in _read_rows(self.path, self.header):
                    self._rows[row.run_id] = row
            else:
                self._write(self.header)
        except BaseException:
            self.close()
            raise
        return self

    def _size(self) -> int:
        assert self._file is not None
        return os.fstat(self._file.fileno()).st_size

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._lock is not None:
            try:
                import fcntl

                fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            except ImportError:  # pragma: no cover - not POSIX
                pass
            self._lock.close()
            self._lock = None

    def __enter__(self) -> ResultsTable:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _acquire_lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        lock = open_nofollow(self.path.parent / (self.path.name + ".lock"), "a")
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            raise Da3cError(
                f"another sweep is writing to {self.path} right now (lock {lock.name})"
            ) from None
        self._lock = lock

    def _repair_tail(self) -> None:
        """Cut a partial last line left by a kill in the middle of a write."""
        with open_nofollow(self.path, "rb+") as f:
            data = f.read()
            if data.endswith(b"\n"):
                return
            cut = data.rfind(b"\n") + 1
            f.truncate(cut)

    def _write(self, cells: Sequence[str]) -> None:
        assert self._file is not None, "table not open"
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        self._file.write(buf.getvalue())  # one write per row
        self._file.flush()

    # ------------------------------------------------------------------ rows
    def append(self, record: RunRecord) -> None:
        """Write one record and flush it to the file."""
        cells = record_cells(record, self.header)
        self._write(cells)
        self._rows[record.run_id] = Row(dict(zip(self.header, cells, strict=True)))

    def done(self, include_failed: bool = True) -> set[str]:
        """run_ids already in the table (only the successful ones with include_failed=False)."""
        return {rid for rid, row in self._rows.items() if include_failed or row.status == "ok"}

    def rows(self) -> list[Row]:
        """Current rows (last per run_id), sorted by index."""
        return sorted(self._rows.values(), key=lambda r: r.index)

    def rows_of(self, run_ids: Mapping[str, Any] | set[str]) -> list[Row]:
        """Current rows whose run_id is in ``run_ids``, sorted by index."""
        return [r for r in self.rows() if r.run_id in run_ids]


__all__ = [
    "BASE_COLUMNS",
    "METRIC_PREFIX",
    "PARAM_PREFIX",
    "ResultsTable",
    "Row",
    "columns",
    "format_value",
    "read_table",
    "record_cells",
]
