"""Validates harness.orchestrator.telemetry: the run store's row-by-row CSV tables.

Reference: Python's own float round trip (repr → float is exact) and the crash contract (a
truncated last line is dropped, every complete row kept).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.orchestrator.telemetry import RowWriter, read_rows


def test_numpy_and_python_numbers_round_trip_exactly(tmp_path: Path) -> None:
    """Validation Test Description: numpy float64/float32/int64 and Python floats, bools and
    NaN are written as plain numbers (regression: numpy 2's repr wrote 'np.float64(0.0)'),
    and read back bit-exactly with float()."""
    w = RowWriter(tmp_path / "t.csv")
    values = {
        "a": np.float64(0.1),
        "b": 1 / 3,
        "c": np.int64(7),
        "d": True,
        "e": float("nan"),
        "f": np.float32(0.25),
    }
    w.write(values)
    w.close()
    cols = read_rows(tmp_path / "t.csv")
    assert cols["a"] == ["0.1"] and float(cols["b"][0]) == 1 / 3
    assert cols["c"] == ["7"] and cols["d"] == ["1"] and cols["e"] == ["nan"]
    assert float(cols["f"][0]) == 0.25
    assert "np." not in (tmp_path / "t.csv").read_text()


def test_truncated_last_line_is_dropped_and_column_changes_refused(tmp_path: Path) -> None:
    """Validation Test Description: a table whose last line was cut mid-write (a killed run)
    reads back with its complete rows only; a row with different columns is refused with a
    message naming the file and row."""
    p = tmp_path / "t.csv"
    w = RowWriter(p)
    for k in range(3):
        w.write({"frame_id": k, "x": 0.5 * k})
    with pytest.raises(ValueError, match=r"t.csv: row 4 has different columns"):
        w.write({"frame_id": 3})
    w.close()
    p.write_text(p.read_text() + "3,1.")  # the line being written when the process died
    assert read_rows(p)["frame_id"] == ["0", "1", "2"]
