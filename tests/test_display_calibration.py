"""Tests of the display calibration: fit from show-and-measure, file round trip, bad files."""

import json

import numpy as np
import pytest

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.display.calibration import (
    DisplayCalibration,
    fit_calibration,
    load_calibration,
    save_calibration,
)
from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink
from renderer.scene import CameraIntrinsics


def test_fit_with_simulated_camera_against_display_response(tmp_path) -> None:
    """Validation Test Description: the show-known-levels procedure, run through the virtual
    sink and the simulated (noisy) camera — mean of a 64 × 64 frame, dark-subtracted,
    divided by responsivity × exposure — must recover the panel's γ = 2.2 response
    L_black + (L_max − L_black)(d/255)^γ within 1 % at every drive level ≥ 16 and survive a
    save/load round trip unchanged."""
    model = DisplayModel(width_px=64, height_px=64, max_radiance=1e-3, black_radiance=1e-7)
    cam_i = CameraIntrinsics(width_px=64, height_px=64)
    cam_m = CameraModel(intrinsics=cam_i, hot_pixel_fraction=0.0)
    camera = SimulatedCamera(cam_m, seed=1)
    sink = VirtualDisplaySink(model, cam_i)
    t_s = 0.5 * cam_m.full_well_e / (model.max_radiance * cam_m.electrons_per_radiance_s)
    dark = camera.expose(np.zeros((64, 64)), t_s).image_dn.mean()

    def measure(d: int) -> float:
        frame = camera.expose(sink.show(np.full((64, 64), d, dtype=np.uint16)), t_s)
        e = (frame.image_dn.mean() - dark) * cam_m.gain_e_per_dn
        return e / (cam_m.electrons_per_radiance_s * t_s)

    cal = fit_calibration(measure, 8)
    truth = model.emitted_radiance(np.arange(256))
    sel = np.arange(16, 256)
    np.testing.assert_allclose(np.asarray(cal.radiance)[sel], truth[sel], rtol=0.01)
    path = tmp_path / "display_cal.json"
    save_calibration(cal, path)
    assert load_calibration(path) == cal


def test_inverse_is_exact_at_levels_against_table() -> None:
    """Validation Test Description: drive_for at each measured radiance must return its drive
    level to 1e-12 and interpolate linearly halfway between two levels."""
    cal = DisplayCalibration(8, (0, 100, 255), (0.0, 1.0, 3.0))
    np.testing.assert_allclose(cal.drive_for(np.array([0.0, 1.0, 3.0])), [0, 100, 255], atol=1e-12)
    assert cal.drive_for(np.array([2.0]))[0] == pytest.approx(177.5)


def test_non_monotonic_calibration_file_is_a_clear_error(tmp_path) -> None:
    """Validation Test Description: a calibration file whose radiance decreases must be
    refused by load_calibration with a DisplayError naming the file and the two offending
    levels; a file of another format or missing a key is refused too."""
    path = tmp_path / "bad.json"
    doc = {
        "format": "comet-hil display calibration",
        "version": 1,
        "bit_depth": 8,
        "drive_levels": [0, 10, 20, 30],
        "radiance_W_m2_sr_nm": [0.0, 0.5, 0.4, 0.9],
    }
    path.write_text(json.dumps(doc))
    with pytest.raises(
        DisplayError, match=r"bad.json: .*monotonic.*0\.5 at drive 10 .* 0\.4 at drive 20"
    ):
        load_calibration(path)
    path.write_text(json.dumps({**doc, "format": "something else"}))
    with pytest.raises(DisplayError, match="expected format"):
        load_calibration(path)
    del doc["drive_levels"]
    path.write_text(json.dumps(doc))
    with pytest.raises(DisplayError, match="missing key 'drive_levels'"):
        load_calibration(path)
