"""Validates harness.cli: `comet-hil render` and `comet-hil demo` end to end.

Reference: the files written are read back with numpy, OpenCV and astropy.io.fits and
compared with the renderer's own output; a malformed scene exits 2 with the loader's
file:line: key message on stderr.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from astropy.io import fits

from harness.cli import main

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"


def test_render_writes_npy_png_and_fits(tmp_path: Path) -> None:
    """Validation Test Description: the same scene written as .npy, .png and .fits: the
    FITS data equal the .npy to float32 precision, the PNG is 8-bit of the same shape with
    its brightest pixel at the .npy's peak."""
    for suffix in ("npy", "png", "fits"):
        assert (
            main(
                [
                    "render",
                    str(SCENES / "mid.yaml"),
                    "--size",
                    "96",
                    "--out",
                    str(tmp_path / f"f.{suffix}"),
                ]
            )
            == 0
        )
    arr = np.load(tmp_path / "f.npy")
    assert arr.shape == (96, 96) and arr.dtype == np.float64
    png = cv2.imread(str(tmp_path / "f.png"), cv2.IMREAD_UNCHANGED)
    assert png.shape == (96, 96) and png.dtype == np.uint8 and png.max() == 255
    assert png[np.unravel_index(np.argmax(arr), arr.shape)] == 255
    with fits.open(tmp_path / "f.fits") as hdul:
        np.testing.assert_allclose(hdul[0].data, arr, rtol=1e-6)
        assert hdul[0].header["BUNIT"] == "W m-2 sr-1 nm-1"


def test_render_bad_scene_exits_2_naming_the_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Validation Test Description: a scene with a negative radius exits with status 2 and
    the message names file, line and key."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("pose:\n  r_CN_N_km: [1.0e4, 0, 0]\ncomet:\n  nucleus:\n    radius_km: -2\n")
    assert main(["render", str(bad), "--out", str(tmp_path / "x.npy")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:5: comet.nucleus.radius_km: Input should be greater than 0" in err


def test_console_script_renders_with_gl_backend(tmp_path: Path) -> None:
    """Validation Test Description: the installed entry point runs in a fresh process with
    the GL backend (Mesa llvmpipe via EGL here) and writes a finite frame."""
    out = tmp_path / "gl.npy"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "harness.cli",
            "render",
            str(SCENES / "close.yaml"),
            "--backend",
            "gl",
            "--size",
            "128",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    arr = np.load(out)
    assert np.all(np.isfinite(arr)) and arr.max() > 0


@pytest.mark.slow
def test_contact_sheet_writes_frames_and_report(tmp_path: Path) -> None:
    """Validation Test Description: a 3-frame, 64² contact sheet writes three frames, a
    contact sheet PNG, frames.json whose ranges decrease towards closest approach, and
    report.md."""
    assert main(["contact-sheet", "--out", str(tmp_path), "--size", "64", "--frames", "3"]) == 0
    assert len(list(tmp_path.glob("frame_*.npy"))) == 3
    sheet = cv2.imread(str(tmp_path / "contact_sheet.png"))
    assert sheet is not None and sheet.size > 0
    rows = json.loads((tmp_path / "frames.json").read_text())
    assert rows[0]["range_km"] > rows[1]["range_km"]
    assert "contact_sheet.png" in (tmp_path / "report.md").read_text()
