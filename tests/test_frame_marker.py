"""The frame marker (harness.display.frame_marker): stamped on the drive levels, shown by the
display model, exposed by the simulated camera, read back to the frame id — or to nothing."""

from __future__ import annotations

import numpy as np
import pytest

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.display.calibration import nominal_calibration
from harness.display.driver import DisplayDriver
from harness.display.frame_marker import (
    CODE_CELLS,
    MarkerLayout,
    code_bits,
    crc16,
    read_marker,
    stamp,
    unwrap_frame_id,
)
from harness.display.model import DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink
from renderer.scene import CameraIntrinsics

_EXPOSURE_S = 2e-5  # [s] puts the bright cells at ~1000 DN over the bias (not saturated)


def _scene(n: int, rng: np.random.Generator) -> np.ndarray:
    """A faint sky with a bright, smooth 'comet' in the middle [W m⁻² sr⁻¹ nm⁻¹]."""
    y, x = np.mgrid[0:n, 0:n]
    comet = 0.8 * np.exp(-((x - n / 2) ** 2 + (y - n / 2) ** 2) / (2 * (n / 10) ** 2))
    return comet + 1e-3 * rng.random((n, n))


def _bench(n: int, gamma: float, psf_px: float, seed: int):
    """Display (10-bit, temporal dither, the given gamma) → virtual sink → noisy camera."""
    disp = DisplayModel(width_px=n, height_px=n, gamma=gamma, bit_depth=10, dither="temporal")
    cam = CameraIntrinsics(width_px=n, height_px=n)
    driver = DisplayDriver(disp, nominal_calibration(disp), seed=seed)
    sink = VirtualDisplaySink(disp, cam)
    camera = SimulatedCamera(CameraModel(intrinsics=cam, psf_sigma_px=psf_px), seed=seed)
    return disp, driver, sink, camera


@pytest.mark.parametrize(
    ("n", "gamma", "psf_px"), [(256, 2.2, 0.8), (256, 1.8, 1.2), (512, 2.6, 0.8), (1024, 2.2, 1.0)]
)
def test_frame_id_round_trip_through_display_and_camera(
    n: int, gamma: float, psf_px: float
) -> None:
    """Validation Test Description: frame ids (0, 1, 0x5A5A, 65 535 and 70 000, which wraps to
    4464) stamped on a dithered 10-bit drive frame of the given gamma, shown by the virtual
    display and exposed by the simulated camera with its PSF (σ 0.8–1.2 px), shot, read and
    dark noise and hot pixels, must read back to exactly the id mod 2¹⁶ with the patch
    found where it was put to a pixel (a cell's inner pixels all read alike, so the reader
    locates the patch to ±1 px); the references must stand > 8 σ apart."""
    rng = np.random.default_rng(n)
    disp, driver, sink, camera = _bench(n, gamma, psf_px, seed=n)
    layout = MarkerLayout.for_image(n, n)
    for fid in (0, 1, 0x5A5A, 65_535, 70_000):
        drive = stamp(driver.drive_levels(_scene(n, rng)), fid, layout, disp.max_drive // 2)
        image = camera.expose(sink.show(drive).astype(np.float32), _EXPOSURE_S).image_dn
        got = read_marker(image, layout)
        assert got is not None, fid
        assert got.frame_id16 == fid % 65_536
        assert max(abs(o) for o in got.offset_px) <= 1
        assert got.contrast_sigma > 8


def test_marker_found_when_the_camera_sees_it_shifted() -> None:
    """Validation Test Description: the camera image shifted by (1, −1) px against the
    display (a collimator misalignment) still reads the right id, with the shift found to
    a pixel."""
    n = 512
    disp, driver, sink, camera = _bench(n, 2.2, 0.8, seed=3)
    layout = MarkerLayout.for_image(n, n)
    drive = stamp(driver.drive_levels(_scene(n, np.random.default_rng(3))), 777, layout, 600)
    image = camera.expose(sink.show(drive).astype(np.float32), _EXPOSURE_S).image_dn
    got = read_marker(np.roll(image, (1, -1), axis=(0, 1)), layout)
    assert got is not None and got.frame_id16 == 777
    assert abs(got.offset_px[0] - 1) <= 1 and abs(got.offset_px[1] + 1) <= 1


def test_no_reading_on_a_blank_noisy_or_corrupted_patch() -> None:
    """Validation Test Description: nothing may be read (None, never a wrong id) from a
    camera frame of the same bench with no marker (blank display), from 300 frames of pure
    Gaussian noise, from 300 patches of random bright/dark cells with correct references
    (only the CRC-16 stands between them and a false reading: 2⁻¹⁶ each), or from a
    marker with any single data cell flipped (CRC-16 detects every 1-bit error)."""
    n = 256
    disp, driver, sink, camera = _bench(n, 2.2, 0.8, seed=5)
    layout = MarkerLayout.for_image(n, n)
    blank = camera.expose(
        sink.show(driver.drive_levels(_scene(n, np.random.default_rng(5)))).astype(np.float32),
        _EXPOSURE_S,
    ).image_dn
    assert read_marker(blank, layout) is None
    rng = np.random.default_rng(6)
    for _ in range(300):
        assert read_marker(rng.normal(100.0, 10.0, (n, n)), layout) is None
    c = layout.cell_px
    row, col = layout.origin_px
    for _ in range(300):
        cells = rng.random((CODE_CELLS, CODE_CELLS)) < 0.5
        cells[0, 0] = cells[-1, -1] = True
        cells[0, -1] = cells[-1, 0] = False
        img = np.zeros((n, n))
        code = np.kron(cells, np.ones((c, c))) * 1000.0
        img[row + c : row + 7 * c, col + c : col + 7 * c] = code
        got = read_marker(img, layout)
        assert got is None or bool(np.array_equal(code_bits(got.frame_id16), _data(cells)))
    good = stamp(np.zeros((n, n), np.uint16), 4321, layout, 500).astype(float)
    for r in range(CODE_CELLS):
        for k in range(CODE_CELLS):
            if (r, k) in ((0, 0), (0, 5), (5, 0), (5, 5)):
                continue
            bad = good.copy()
            y, x = row + (r + 1) * c, col + (k + 1) * c
            bad[y : y + c, x : x + c] = 500.0 - bad[y : y + c, x : x + c]
            assert read_marker(bad, layout, search_px=0) is None, (r, k)


def _data(cells: np.ndarray) -> np.ndarray:
    refs = {(0, 0), (0, 5), (5, 0), (5, 5)}
    return np.array([cells[r, k] for r in range(6) for k in range(6) if (r, k) not in refs])


def test_layout_geometry_and_checks() -> None:
    """Validation Test Description: the default layout's cell is 1/128 of the side (≥ 4 px),
    the patch sits flush in the chosen corner, its DPU window is the patch, the CRC is
    CRC-16/CCITT-FALSE (check value 0x29B1 for "123456789", the catalogued value), ids
    unwrap to the nearest frame, and a patch that does not fit is refused."""
    lay = MarkerLayout.for_image(1024, 1024)
    assert lay.cell_px == 8 and lay.side_px == 64
    assert lay.origin_px == (960, 960) and lay.window == (960, 960, 64, 64)
    assert MarkerLayout.for_image(256, 256).cell_px == 4
    assert MarkerLayout.for_image(64, 64, "top_left").origin_px == (0, 0)
    assert crc16(b"123456789") == 0x29B1
    assert unwrap_frame_id(70_000 % 65_536, 70_002) == 70_000
    with pytest.raises(ValueError, match="does not fit"):
        MarkerLayout(20, 20, cell_px=3)
    with pytest.raises(ValueError, match="layout is for a 64 x 64"):
        stamp(np.zeros((32, 32), np.uint16), 0, MarkerLayout.for_image(64, 64), 1)
