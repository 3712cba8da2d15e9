"""Validates harness.cli: `comet-hil render` end to end, and the scenario `comet-hil demo` flies.

Reference: the files written are read back with numpy, OpenCV and astropy.io.fits and
compared with the renderer's own output; a malformed scene exits 2 with the loader's
file:line: key message on stderr. The demo scenario is checked against issue 10's item 5 (a
NAVCAM, a wide-angle camera and a star tracker, each in its own stimulator with its own DPU
and link) through the scenario loader and the camera resolution the loop uses.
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

from harness.cli import DEMO_SCENARIO, main
from harness.orchestrator.cameras import base_tick_ns, resolve_cameras
from harness.scenario import load_scenario
from renderer.scene_yaml import load_scene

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


def test_demo_scenario_flies_a_navcam_a_wide_angle_camera_and_a_star_tracker() -> None:
    """Validation Test Description: the scenario `comet-hil demo` flies loads with
    harness.scenario.load_scenario and declares three cameras — a NAVCAM, a wide-angle camera
    whose field (from its resolved intrinsics, 2·atan(w/2f)) is at least 3× the NAVCAM's, and
    a star tracker looking more than 60° away from the NAVCAM's boresight (off the nucleus) —
    each with its DPU on a serial or CAN link (the loop opens one DPU session, hence one
    link, per camera), at 10, 10 and 4 Hz on a 50 ms loop tick (the gcd of the periods)."""
    sc = load_scenario(DEMO_SCENARIO)
    cams = {c.role: c for c in resolve_cameras(sc, load_scene(sc.resolve(sc.scene)).camera)}
    assert sorted(cams) == ["navcam", "star_tracker", "wide"] and len(sc.cameras) == 3
    assert all(c.dpu.link in ("serial", "can") for c in cams.values())

    def fov_deg(c) -> float:  # noqa: ANN001 - ResolvedCamera
        return float(np.degrees(2 * np.arctan(c.intrinsics.width_px / 2 / c.intrinsics.fx_px)))

    assert fov_deg(cams["wide"]) >= 3 * fov_deg(cams["navcam"])
    z_nav, z_st = cams["navcam"].dcm_CB[2], cams["star_tracker"].dcm_CB[2]
    assert np.degrees(np.arccos(np.clip(z_nav @ z_st, -1, 1))) > 60
    assert [cams[r].rate_hz for r in ("navcam", "wide", "star_tracker")] == [10.0, 10.0, 4.0]
    assert base_tick_ns([c.period_ns for c in cams.values()]) == 50_000_000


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
