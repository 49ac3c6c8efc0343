"""The results table of a sweep: one CSV row per run, appended as each run finishes.

``results.csv`` is the sweep's journal: the header is written when the table
is created, and every finished run is one line, written and flushed at once,
so an interrupted sweep loses at most the runs that were in flight.
:meth:`ResultsTable.open` on an existing table (``--resume``) checks the
header, drops a torn last line, and reports the run_ids already done.

Cells: numbers as Python's shortest round-trip repr (so a float read back is
the float written), booleans as ``True``/``False``, lists as JSON, missing
values empty. ``results.parquet`` is converted from the CSV at the end when
asked (pandas + pyarrow).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

from afcontrol.errors import ConfigError
from afcontrol.sweep.worker import AGGREGATES, RUN_FIELDS

#: Leading columns of every table.
ID_COLUMNS = ("run_id", "member")
#: Columns that always hold text (never parsed as numbers).
TEXT_COLUMNS = ("run_id", "status", "flags", "error", "controller", "robot", "worker")


def table_columns(param_columns, n_joints: int) -> list[str]:
    """Column names: ids, the varied parameters, run fields, then each metric (aggregate, per joint 1..n)."""
    cols = list(ID_COLUMNS) + [c for c in param_columns if c not in ID_COLUMNS] + list(RUN_FIELDS)
    for name in AGGREGATES:
        cols.append(name)
        cols.extend(f"{name}_{j + 1}" for j in range(n_joints))
    return cols


def row_cells(row: dict, params: dict, index: int, columns) -> dict:
    """Flatten a worker row (per-joint lists under ``<metric>[]``) and a member's parameters into columns."""
    out = dict(params)
    out.update({k: v for k, v in row.items() if not k.endswith("[]")})
    out["member"] = index
    for key, values in row.items():
        if key.endswith("[]") and values is not None:
            name = key[:-2]
            for j, v in enumerate(values):
                out[f"{name}_{j + 1}"] = v
    return {c: out.get(c) for c in columns}


def format_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def parse_cell(text: str):
    """Inverse of :func:`format_cell`: "" is None; numbers, True/False and JSON lists/tables are parsed; other text stays."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    if text[0] in "[{":
        try:
            return json.loads(text)
        except ValueError:
            return text
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


class ResultsTable:
    """Append-only CSV results table.

    Args:
        path: ``results.csv``.
        columns: Column names (see :func:`table_columns`).
    """

    def __init__(self, path, columns):
        self.path = Path(path)
        self.columns = list(columns)
        self._fh = None

    def existing(self) -> list[dict]:
        """Rows already in the table (complete lines only), as {column: text}; checks the header.

        A last line without its newline (the process was killed while
        writing it) is removed from the file.

        Raises:
            ConfigError: The table was written with other columns.
        """
        if not self.path.is_file():
            return []
        raw = self.path.read_bytes()
        if not raw:
            return []
        complete = raw[:raw.rfind(b"\n") + 1]
        if not complete:  # killed while writing the header
            with open(self.path, "r+b") as fh:
                fh.truncate(0)
            return []
        reader = csv.reader(io.StringIO(complete.decode("utf-8", errors="replace"), newline=""))
        header = next(reader, None)
        if header != self.columns:
            raise ConfigError(f"{self.path}: its columns differ from this sweep's (it was written by another sweep "
                              f"or version); use another --out")
        if len(complete) != len(raw):
            with open(self.path, "r+b") as fh:
                fh.truncate(len(complete))
        return [dict(zip(header, r)) for r in reader if r]

    def open(self) -> "ResultsTable":
        """Open for appending; writes the header if the table is new or empty."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.is_file() or self.path.stat().st_size == 0
        self._fh = open(self.path, "a", encoding="utf-8", newline="")
        if new:
            self._write_line(self.columns)
        return self

    def append(self, cells: dict) -> None:
        """Write one row (a dict over :attr:`columns`) and flush it to disk."""
        self._write_line([format_cell(cells.get(c)) for c in self.columns])

    def _write_line(self, values) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False


def read_rows(path) -> list[dict]:
    """All complete rows of a results CSV, cells parsed (:func:`parse_cell`; text columns stay text)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text, newline=""))
    return [{k: (v if k in TEXT_COLUMNS else parse_cell(v)) for k, v in r.items()} for r in reader]


def write_parquet(csv_path, parquet_path) -> Path:
    """Convert the CSV table to Parquet (pandas + pyarrow), atomically."""
    import pandas as pd

    df = pd.read_csv(csv_path, dtype={"run_id": str, "error": str, "worker": str}, keep_default_na=True)
    tmp = Path(str(parquet_path) + ".part")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, parquet_path)
    return Path(parquet_path)
