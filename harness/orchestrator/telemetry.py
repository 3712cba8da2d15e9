"""The run store's per-frame tables: written row by row, so a crash keeps every row before it.

``telemetry.csv`` holds what the loop computed from the scenario and the seed (truth,
measurements, estimates, errors, modes, impacts) — bit-identical between runs with the
same seed, since floats are written with ``repr`` (shortest round-trip form).
``timing.csv`` holds the wall-clock costs per stage, which differ between runs and are
kept apart so that the telemetry can be hashed. Each row is flushed as it is written; a
row is either in the file whole or not at all up to the last line.

Assumptions and limitations: the columns are fixed by the first row; CSV rather than
Parquet because a Parquet file is unreadable until its footer is written, which a killed
run never does (``to_parquet`` converts a finished run).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["RowWriter", "read_rows", "to_parquet"]


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):  # numpy floats too: repr(float(·)), never 'np.float64(…)'
        v = float(v)
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


class RowWriter:
    """Append rows (dicts with the same keys) to a CSV file, flushing each one."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh: TextIO = open(path, "w", newline="")  # noqa: SIM115 - held for the run
        self._columns: list[str] | None = None
        self.rows = 0

    def write(self, row: dict[str, Any]) -> None:
        if self._columns is None:
            self._columns = list(row)
            self._fh.write(",".join(self._columns) + "\n")
        elif list(row) != self._columns:
            missing = set(self._columns) ^ set(row)
            raise ValueError(
                f"{self.path}: row {self.rows + 1} has different columns: {sorted(missing)}"
            )
        self._fh.write(",".join(_cell(row[c]) for c in self._columns) + "\n")
        self._fh.flush()
        self.rows += 1

    def close(self) -> None:
        self._fh.close()


def read_rows(path: Path) -> dict[str, list[str]]:
    """Columns of a table as lists of strings; a truncated last line (a crash) is dropped."""
    with open(path, newline="") as fh:
        text = fh.read()
    lines = text.split("\n")
    if lines and lines[-1] != "":
        lines = lines[:-1]  # the line being written when the process died
    reader = csv.reader(line for line in lines if line)
    try:
        header = next(reader)
    except StopIteration:
        return {}
    cols: dict[str, list[str]] = {h: [] for h in header}
    for row in reader:
        if len(row) != len(header):
            break
        for h, v in zip(header, row, strict=True):
            cols[h].append(v)
    return cols


def to_parquet(csv_path: Path, parquet_path: Path) -> Path:
    """Convert a finished table to Parquet (pyarrow's CSV reader infers the types)."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    pq.write_table(pacsv.read_csv(csv_path), parquet_path)
    return parquet_path
