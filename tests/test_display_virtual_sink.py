"""Tests of the virtual display sink (display grid → simulated camera grid)."""

import cv2
import numpy as np
import pytest

from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink
from renderer.scene import CameraIntrinsics


def test_matched_grid_passes_quantised_frame_bit_exact() -> None:
    """Validation Test Description: with display and camera grids equal (same size and
    ifov), the radiance handed to the camera must be exactly the panel's emitted radiance
    of the drive frame (no resampling)."""
    cam = CameraIntrinsics(width_px=64, height_px=64, pixel_pitch_um=13.0)
    model = DisplayModel(width_px=64, height_px=64, collimator_focal_mm=152.5 * 6.3 / 13.0)
    drive = np.random.default_rng(0).integers(0, 256, (64, 64), dtype=np.uint16)
    np.testing.assert_array_equal(
        VirtualDisplaySink(model, cam).show(drive), model.emitted_radiance(drive)
    )


def test_finer_display_maps_spot_to_field_angle_position() -> None:
    """Validation Test Description: on a display with 2 pixels per camera pixel, a lit
    display spot at field angle θ must appear in the camera at c + tan θ·f_px (pinhole)
    within 0.05 px (centroid by cv2.moments), and a uniform frame must stay uniform."""
    cam = CameraIntrinsics(width_px=64, height_px=64)
    model = DisplayModel(
        width_px=128,
        height_px=128,
        collimator_focal_mm=2 * 6.3e-3 / cam.ifov_rad,  # [mm] half a camera pixel per display px
    )
    sink = VirtualDisplaySink(model, cam)
    drive = np.zeros((128, 128), dtype=np.uint16)
    drive[80:84, 30:34] = 255
    img = sink.show(drive) - model.black_radiance
    m = cv2.moments(img)
    ax, ay = model.field_angles_rad(np.array([31.5]), np.array([81.5]))
    cx, cy = cam.principal_point_px
    assert abs(m["m10"] / m["m00"] - (cx + np.tan(ax[0]) * cam.fx_px)) < 0.05
    assert abs(m["m01"] / m["m00"] - (cy + np.tan(ay[0]) * cam.fx_px)) < 0.05
    flat = sink.show(np.full((128, 128), 100, dtype=np.uint16))
    np.testing.assert_allclose(flat, model.emitted_radiance(np.array([100]))[0], rtol=1e-6)


def test_out_of_range_drive_is_a_clear_error() -> None:
    """Validation Test Description: a drive frame above the panel's maximum level (256 on an
    8-bit panel) or of a float dtype must raise DisplayError naming the allowed range."""
    cam = CameraIntrinsics(width_px=64, height_px=64, pixel_pitch_um=13.0)
    model = DisplayModel(width_px=64, height_px=64, collimator_focal_mm=152.5 * 6.3 / 13.0)
    sink = VirtualDisplaySink(model, cam)
    with pytest.raises(DisplayError, match=r"integers in 0\.\.255"):
        sink.show(np.full((64, 64), 256, dtype=np.uint16))
    with pytest.raises(DisplayError, match="dtype float64"):
        sink.show(np.zeros((64, 64)))
