"""Validates the trajectory CSV reader's handling of encodings.

Reference: the file's own bytes — a UTF-8 byte-order mark (as spreadsheets write) is
accepted and the values read equal those of the same file without it exactly; a Latin-1
byte is an error naming the file, the line and the byte offset (it was a bare
UnicodeDecodeError without the file name).
"""

from __future__ import annotations

import codecs
from pathlib import Path

import numpy as np
import pytest

from harness.trajectory_csv import TrajectoryFileError, read_trajectory_csv

TEXT = (
    "t_s,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s\n"
    "0.0,-1000.0,1000.0,0.0,70.0,0.0,0.0\n"
    "1.0,-930.0,1000.0,0.0,70.0,0.0,0.0\n"
)


def test_bom_accepted(tmp_path: Path) -> None:
    """Validation Test Description: a CSV starting with a UTF-8 BOM reads to the same
    table as without it (bit for bit)."""
    plain, bom = tmp_path / "a.csv", tmp_path / "b.csv"
    plain.write_text(TEXT)
    bom.write_bytes(codecs.BOM_UTF8 + TEXT.encode())
    a, b = read_trajectory_csv(plain), read_trajectory_csv(bom)
    assert np.array_equal(a.r_BN_N_km, b.r_BN_N_km) and np.array_equal(a.t_s, b.t_s)


def test_latin1_byte_names_file_line_and_offset(tmp_path: Path) -> None:
    """Validation Test Description: a comment with a Latin-1 'é' on line 3 is refused with
    the file, line 3 and the byte's offset."""
    p = tmp_path / "l.csv"
    lines = TEXT.splitlines(keepends=True)
    data = "".join(lines[:2]).encode() + b"# r\xe9f\n" + lines[2].encode()
    p.write_bytes(data)
    with pytest.raises(TrajectoryFileError) as err:
        read_trajectory_csv(p)
    offset = data.index(b"\xe9")
    assert str(err.value).startswith(f"{p}:3: byte 0xe9 at offset {offset} is not UTF-8")
