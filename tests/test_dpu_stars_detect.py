"""Tests of star detection and windowed centroiding on rendered, noisy star fields."""

import cv2
import numpy as np
import pytest
from _dpu_starfield import add_noise, render_psfs

from dpu_interfaces.sim.stars_detect import (
    component_stats,
    detect_stars,
    row_median,
    windowed_centroid,
    windowed_centroids,
)

SIGMA_PSF = 0.8
READ_E = 10.0


def flux_for_snr(snr: float) -> float:
    """Electrons giving the optimal-extraction SNR F / sqrt(F + 4πσ²·σ_read²)."""
    b = 4 * np.pi * SIGMA_PSF**2 * READ_E**2
    return 0.5 * (snr**2 + np.sqrt(snr**4 + 4 * snr**2 * b))


def centroid_rms_px(snr: float, seed: int, frames: int = 3) -> tuple[float, float]:
    """RMS radial centroid error and detection fraction on a grid of rendered stars."""
    rng = np.random.default_rng(seed)
    errs, found, total = [], 0, 0
    for _ in range(frames):
        g = np.arange(12, 500, 20, dtype=np.float64)
        x, y = np.meshgrid(g, g)
        x = x.ravel() + rng.uniform(-0.5, 0.5, x.size)
        y = y.ravel() + rng.uniform(-0.5, 0.5, y.size)
        e = render_psfs((512, 512), x, y, np.full(x.size, flux_for_snr(snr)), SIGMA_PSF)
        img = add_noise(e, rng, READ_E, bias_dn=100.0, gain_e_per_dn=1.0)
        det = detect_stars(img, SIGMA_PSF, k_sigma=4.0, gain_e_per_dn=1.0, max_stars=1000)
        d = np.hypot(det.x_px[:, None] - x[None], det.y_px[:, None] - y[None])
        j = np.argmin(d, axis=1)
        ok = d[np.arange(len(j)), j] < 2.0
        errs.append(d[np.arange(len(j)), j][ok])
        found += int(np.unique(j[ok]).size)
        total += x.size
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e**2))), found / total


def test_centroid_rms_snr50_against_rendered_truth() -> None:
    """Validation Test Description: stars rendered as pixel-integrated Gaussians (σ 0.8 px,
    erf integration, random sub-pixel phase) with shot + 10 e⁻ read noise at SNR 50 must be
    centroided to RMS radial error ≤ 0.05 px against the rendered positions, all detected.
    (Cramér–Rao for this case: √2·σ/SNR per axis = 0.023 px, 0.032 px radial.)"""
    rms, frac = centroid_rms_px(50.0, seed=1)
    assert rms <= 0.05
    assert frac == 1.0


def test_centroid_rms_snr10_against_rendered_truth() -> None:
    """Validation Test Description: as above at SNR 10: RMS radial error ≤ 0.2 px and at
    least 95 % detected (the Cramér–Rao radial bound is 0.16 px)."""
    rms, frac = centroid_rms_px(10.0, seed=2)
    assert rms <= 0.2
    assert frac >= 0.95


def test_hot_pixel_is_not_a_star() -> None:
    """Validation Test Description: a single bright pixel (a hot pixel) next to a rendered
    star must be rejected by its sharpness, the star kept to within 0.05 px."""
    e = render_psfs((64, 64), np.array([30.3]), np.array([20.7]), np.array([2e4]), SIGMA_PSF)
    e[45, 45] += 5e4
    img = add_noise(e, np.random.default_rng(0))
    det = detect_stars(img, SIGMA_PSF)
    assert len(det) == 1
    assert abs(det.x_px[0] - 30.3) < 0.05 and abs(det.y_px[0] - 20.7) < 0.05


def test_vectorised_windowed_centroids_equal_the_scalar_iteration() -> None:
    """Validation Test Description: the array version windowed_centroids must reproduce the
    scalar SExtractor-XWIN iteration windowed_centroid (the reference) within 1e-9 px for
    150 noisy stars seeded up to 1.5 px off, including stars whose window crosses the image
    edge."""
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.uniform(1, 127, 140), [0.4, 127.2, 60.0, 2.0, 125.8]])
    y = np.concatenate([rng.uniform(1, 127, 140), [64.0, 10.0, 0.3, 127.5, 1.1]])
    x, y = np.append(x, 64.2), np.append(y, 64.7)
    e = render_psfs((128, 128), x, y, rng.uniform(200, 2e4, x.size), SIGMA_PSF)
    sub = add_noise(e, rng, READ_E, bias_dn=100.0, gain_e_per_dn=1.0).astype(np.float64) - 100.0
    x0, y0 = x + rng.uniform(-1.5, 1.5, x.size), y + rng.uniform(-1.5, 1.5, y.size)
    xv, yv = windowed_centroids(sub, x0, y0, SIGMA_PSF, half_px=3)
    for i in range(x.size):
        xs, ys = windowed_centroid(sub, x0[i], y0[i], SIGMA_PSF, half_px=3)
        assert abs(xv[i] - xs) < 1e-9 and abs(yv[i] - ys) < 1e-9, i


def test_stars_on_a_coma_gradient_background() -> None:
    """Validation Test Description: a 256² grid of SNR-15 stars on a background that rises
    linearly from 1600 to 3000 e⁻ across the frame (the coma seen by a star tracker far off
    the nucleus: ±22 % of its level, ~15× its shot noise σ ≈ 48 e⁻) is detected as on a flat
    sky: the noise estimate is the shot + read noise of the local background within 15 %
    (not the gradient's spread), ≥ 95 % of the stars are found at 5σ, and the centroids are
    no worse than 0.15 px rms (the SNR-15 Cramér–Rao scale √2·σ_PSF/SNR = 0.075 px, ×2)."""
    rng = np.random.default_rng(8)
    g = np.arange(14, 244, 16, dtype=np.float64)
    x, y = (a.ravel() + rng.uniform(-0.5, 0.5, a.size) for a in np.meshgrid(g, g))
    ramp = np.linspace(1600.0, 3000.0, 256)[None, :] * np.ones((256, 1))
    # SNR 15 against the brighter end's background noise (flux_for_snr uses read noise only)
    b = 4 * np.pi * SIGMA_PSF**2 * (3000.0 + READ_E**2)
    flux = 0.5 * (15.0**2 + np.sqrt(15.0**4 + 4 * 15.0**2 * b))
    e = render_psfs((256, 256), x, y, np.full(x.size, flux), SIGMA_PSF) + ramp
    img = add_noise(e, rng, READ_E, bias_dn=100.0, gain_e_per_dn=1.0)
    det = detect_stars(img, SIGMA_PSF, k_sigma=5.0, gain_e_per_dn=1.0, max_stars=1000)
    expected_sigma = np.sqrt(np.mean(ramp) + READ_E**2)
    assert abs(det.noise_dn / expected_sigma - 1.0) < 0.15, (det.noise_dn, expected_sigma)
    d = np.hypot(det.x_px[:, None] - x[None], det.y_px[:, None] - y[None])
    j = np.argmin(d, axis=1)
    ok = d[np.arange(j.size), j] < 2.0
    assert np.unique(j[ok]).size >= 0.95 * x.size
    assert np.sqrt(np.mean(d[np.arange(j.size), j][ok] ** 2)) < 0.15


def test_no_false_stars_on_quantised_dark_sky_or_under_a_bright_coma() -> None:
    """Validation Test Description: a 1024² frame with no stars yields (almost) no
    detections at 5σ — the Gaussian false-alarm rate is 2.9e-7 per pixel, ~0.3 per frame,
    so ≤ 3 are allowed. Two regimes the DPU meets: (a) dark sky with 0.4 DN read noise,
    integer DN (the NAVCAM far from the nucleus: the MAD is 0 and σ must still include
    the quantisation, read ⊕ 1/√12 ≈ 0.49 DN); (b) a coma whose level rises from 50 to
    20 000 e⁻ across the frame with its shot noise (σ from 7 to 140 DN: one global σ is
    the dark end's, the bright end's noise must not pass as stars). The detector with one
    global σ floored at 1/√12 DN found 20 on (a) and hit its 200-detection cap on (b). The
    noise estimate is within 15 % of the true σ at the dark end (a)."""
    rng = np.random.default_rng(8)
    dark = np.rint(51.0 + rng.normal(0.0, 0.4, (1024, 1024))).astype(np.uint16)
    det = detect_stars(dark, SIGMA_PSF, k_sigma=5.0, gain_e_per_dn=1.0)
    assert len(det) <= 3, len(det)
    assert abs(det.noise_dn / np.hypot(0.4, 1 / np.sqrt(12.0)) - 1.0) < 0.15, det.noise_dn
    level = np.geomspace(50.0, 2e4, 1024)[None, :] * np.ones((1024, 1))
    coma = np.rint(100.0 + rng.poisson(level) + rng.normal(0.0, 3.0, level.shape))
    det = detect_stars(coma.astype(np.uint16), SIGMA_PSF, k_sigma=5.0, gain_e_per_dn=1.0)
    assert len(det) <= 3, len(det)


@pytest.mark.parametrize("n", [256, 255, 2, 1])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_row_median_is_numpys_bit_for_bit(n: int, dtype: type) -> None:
    """Validation Test Description: against np.median(axis=-1) (the reference), 0 ulp, on
    (32, 32, n) cells of continuous values, of integer DN with many ties, of both signs,
    odd and even n, float32 and float64, with and without keepdims."""
    rng = np.random.default_rng(n)
    for a in (
        rng.normal(0.0, 3.0, (32, 32, n)),
        rng.integers(90, 110, (32, 32, n)).astype(np.float64),
        rng.standard_cauchy((32, 32, n)),
    ):
        a = a.astype(dtype)
        want = np.median(a, axis=-1)
        got = row_median(a)
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(
            row_median(a, keepdims=True), np.median(a, axis=-1, keepdims=True)
        )


@pytest.mark.parametrize("fill", [0.001, 0.05, 0.5])
def test_component_stats_are_opencvs(fill: float) -> None:
    """Validation Test Description: on random 8-connected masks (sparse star-like to half
    full), the stats of labels 1..n−1 equal cv2.connectedComponentsWithStats' (the
    reference) exactly, with the same labels from cv2.connectedComponents."""
    rng = np.random.default_rng(int(fill * 1000))
    mask = (rng.random((300, 410)) < fill).astype(np.uint8)
    mask = cv2.dilate(mask, np.ones((2, 2), np.uint8)) if fill < 0.01 else mask
    n_ref, labels_ref, stats_ref, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    assert n == n_ref
    np.testing.assert_array_equal(labels, labels_ref)
    stats = component_stats(labels, n, np.flatnonzero(mask))
    np.testing.assert_array_equal(stats[1:], stats_ref[1:])
