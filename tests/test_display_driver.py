"""Tests of radiance → drive: calibration inverse, banding of faint coma, dithering."""

import numpy as np
import pytest

from harness.display.calibration import DisplayCalibration
from harness.display.driver import DisplayDriver
from harness.display.model import DisplayError, DisplayModel

N = 128


def _setup(dither: str, seed: int = 0) -> tuple[DisplayModel, DisplayDriver]:
    model = DisplayModel(width_px=N, height_px=N, bit_depth=8, dither=dither, black_radiance=0.0)
    levels = np.arange(256)
    cal = DisplayCalibration(
        8, tuple(levels), tuple(model.emitted_radiance(levels) + 1e-12 * levels)
    )
    return model, DisplayDriver(model, cal, seed=seed)


def _faint_coma(cx: float, cy: float) -> np.ndarray:
    """Sunward-asymmetric 1/ρ coma, (1 + 0.5 cos φ), peaking near drive level 10 of an 8-bit
    γ 2.2 panel (radiance ≤ 4.2e-4 of the 1.0 full drive)."""
    yy, xx = np.mgrid[0:N, 0:N]
    rho = np.hypot(xx - cx, yy - cy)
    phi = np.arctan2(yy - cy, xx - cx)
    return (
        2.8e-4 * np.minimum(1.0, 2.0 / np.maximum(rho, 1e-9)) * (rho < 40) * (1 + 0.5 * np.cos(phi))
    )


def _cob(img: np.ndarray) -> np.ndarray:
    yy, xx = np.mgrid[0:N, 0:N]
    return np.array([(img * xx).sum(), (img * yy).sum()]) / img.sum()


def test_faint_coma_bands_and_dithering_removes_cob_bias() -> None:
    """Validation Test Description: a faint, sunward-asymmetric 1/ρ coma shown on an 8-bit
    γ 2.2 display without dithering falls on ≤ 12 distinct drive levels (banding), and its
    emitted CoB is biased by > 0.3 px from the CoB of the true radiance (rounding erases the
    faint anti-sunward tail). With temporal dithering (mean of 32 frames) and with spatial
    dithering (one frame, whose residual is the dither's noise, not a bias) the error must
    fall below a fifth of that and below 0.15 px. Reference: the CoB of the unquantised
    radiance image."""
    cx, cy = 63.37, 64.81
    scene = _faint_coma(cx, cy)
    truth = _cob(scene)
    model, plain = _setup("none")
    drive = plain.drive_levels(scene)
    assert np.unique(drive).size <= 12
    bias_plain = np.hypot(*(_cob(model.emitted_radiance(drive)) - truth))
    assert bias_plain > 0.3
    model_t, temporal = _setup("temporal", seed=1)
    mean_t = np.mean(
        [model_t.emitted_radiance(temporal.drive_levels(scene)) for _ in range(32)], axis=0
    )
    bias_t = np.hypot(*(_cob(mean_t) - truth))
    model_s, spatial = _setup("spatial", seed=2)
    bias_s = np.hypot(*(_cob(model_s.emitted_radiance(spatial.drive_levels(scene))) - truth))
    for b in (bias_t, bias_s):
        assert b < bias_plain / 5 and b < 0.15


def test_dither_is_seeded_and_unbiased_in_the_mean() -> None:
    """Validation Test Description: temporal dither with the same seed must give identical
    frames; over 400 frames the mean emitted radiance of a level halfway between two drive
    steps must equal the calibration's linear interpolation within 1 % (non-subtractive
    dither theory: E[Q(x + u)] interpolates the steps)."""
    model, a = _setup("temporal", seed=7)
    _, b = _setup("temporal", seed=7)
    target = np.full(
        (N, N),
        0.5 * (model.emitted_radiance(np.array([3]))[0] + model.emitted_radiance(np.array([4]))[0]),
    )
    np.testing.assert_array_equal(a.drive_levels(target), b.drive_levels(target))
    mean = np.mean([model.emitted_radiance(a.drive_levels(target)).mean() for _ in range(400)])
    assert mean == pytest.approx(target[0, 0], rel=0.01)


def test_wrong_frame_is_a_clear_error() -> None:
    """Validation Test Description: a radiance frame of the wrong shape, or an integer one,
    must raise DisplayError naming the expected shape and what came."""
    _, drv = _setup("none")
    with pytest.raises(DisplayError, match=r"shape \(128, 128\); got shape \(64, 128\)"):
        drv.drive_levels(np.zeros((64, 128)))
    with pytest.raises(DisplayError, match="dtype int64"):
        drv.drive_levels(np.zeros((N, N), dtype=np.int64))


def test_temporal_dither_level_probabilities_against_schuchman() -> None:
    """Validation Test Description: non-subtractive ±½-step dither before rounding
    (Schuchman 1964) shows a fractional drive d as ⌊d⌋ or ⌊d⌋ + 1, the upper one with
    probability d − ⌊d⌋. For d in {0, 0.3, 100.5, 254.8, 255} over 128² pixels the shown
    levels must be only those two (never outside 0..255) and the upper fraction within 4
    binomial σ of d − ⌊d⌋."""
    model, drv = _setup("temporal", seed=3)
    cal = drv.calibration
    for d in (0.0, 0.3, 100.5, 254.8, 255.0):
        target = np.full((N, N), np.interp(d, cal.drive_levels, cal.radiance))
        shown = drv.drive_levels(target).astype(np.int64)
        lo = int(np.floor(d))
        assert set(np.unique(shown)) <= {lo, min(lo + 1, 255)}
        p = d - lo
        sd = np.sqrt(max(p * (1 - p), 1e-12) / shown.size)
        assert abs(np.mean(shown == lo + 1) - p) <= 4 * sd + 1e-9, d


def test_levels_equal_the_single_pass_formula() -> None:
    """Validation Test Description: the driver maps a frame in two halves of rows on two
    threads and draws the next frame's dither ahead; over 3 frames of a random radiance
    (some of it outside the calibrated range) its levels must equal, bit for bit, the
    single-pass formula ⌊interp(L·gain) + u⌋ with u the float32 uniforms of a generator of
    the same seed (temporal), or clip(rint(interp(L·gain))) (no dither), and its clipped
    fraction the share of targets outside the calibration."""
    model, drv = _setup("temporal", seed=5)
    _, plain = _setup("none")
    cal = drv.calibration
    ref_rng = np.random.default_rng(5)
    rng = np.random.default_rng(9)
    for gain in (1.0, 0.7, 2.5):
        scene = rng.uniform(-0.1, 1.1, (N, N)) ** 3
        drv.scene_gain = plain.scene_gain = gain
        d = np.interp(scene * gain, cal.radiance, np.asarray(cal.drive_levels, dtype=np.float64))
        u = ref_rng.random((N, N), dtype=np.float32)
        np.testing.assert_array_equal(drv.drive_levels(scene), np.floor(d + u).astype(np.uint16))
        np.testing.assert_array_equal(
            plain.drive_levels(scene), np.clip(np.rint(d), 0, 255).astype(np.uint16)
        )
        outside = np.mean((scene * gain < cal.radiance[0]) | (scene * gain > cal.radiance[-1]))
        assert drv.clipped_fraction == outside and outside > 0
