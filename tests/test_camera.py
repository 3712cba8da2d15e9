"""Tests of the simulated camera: radiometry, distortion, smear, sensor limits, seeding, errors."""

import dataclasses

import cv2
import numpy as np
import pytest
from scipy import constants, special, stats

from dpu_interfaces.sim.camera import (
    CameraInputError,
    CameraModel,
    SimulatedCamera,
    poisson_quantile,
    shot_and_read_noise_e,
)
from dpu_interfaces.sim.roi import Roi, RoiError
from renderer.scene import CameraIntrinsics

SMALL = CameraIntrinsics(width_px=256, height_px=256, pixel_pitch_um=13.0 * 4)
QUIET = CameraModel(
    intrinsics=SMALL,
    psf_sigma_px=0.0,
    read_noise_e=0.0,
    dark_current_e_s=0.0,
    hot_pixel_fraction=0.0,
    full_well_e=1e12,
    gain_e_per_dn=1.0,
    bias_dn=0.0,
)
QUIET = dataclasses.replace(QUIET, intrinsics=dataclasses.replace(SMALL, adc_bits=32))


def blob(shape, x, y, sigma, peak=1.0):
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    return (peak * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))).astype(np.float64)


def centroid(img):
    m = cv2.moments(img.astype(np.float64))
    return m["m10"] / m["m00"], m["m01"] / m["m00"], m


def test_electrons_against_radiometric_formula() -> None:
    """Validation Test Description: a uniform radiance L must give a mean of
    L·Δλ·(π/4)(p/N)²·τ·QE·t·λ/(hc) electrons (DESIGN.md §4, h and c from scipy.constants)
    within 0.3 %, and a variance equal to the mean (Poisson shot noise) within 2 %."""
    L, t = 2e-3, 0.05
    cam = SimulatedCamera(QUIET, seed=1)
    frame = cam.expose(np.full((256, 256), L), t)
    m = QUIET
    p_m = SMALL.pixel_pitch_um * 1e-6
    expect = L * m.band_nm * np.pi / 4 * (p_m / SMALL.f_number) ** 2 * m.transmission * m.qe * t
    expect *= m.wavelength_nm * 1e-9 / (constants.h * constants.c)
    e = frame.image_dn.astype(np.float64)
    assert expect > 1000
    assert abs(e.mean() / expect - 1) < 3e-3
    assert abs(e.var() / e.mean() - 1) < 0.02


def test_distortion_against_cv2_project_points() -> None:
    """Validation Test Description: an ideal (pinhole) point image of a direction near the
    corner, through a camera with Brown–Conrady distortion, must land where
    cv2.projectPoints with the same coefficients puts that direction, within 0.05 px."""
    intr = dataclasses.replace(SMALL, distortion=(40.0, -500.0, 2e-3, -1e-3, 0.0), adc_bits=32)
    model = dataclasses.replace(QUIET, intrinsics=intr)
    v_C = np.array([0.035, -0.03, 1.0])
    ideal = intr.K @ (v_C / v_C[2])
    proj, _ = cv2.projectPoints(
        v_C.reshape(1, 1, 3), np.zeros(3), np.zeros(3), intr.K, np.asarray(intr.distortion)
    )
    proj = proj.ravel()
    assert np.hypot(*(proj - ideal[:2])) > 3.0  # the distortion is a visible effect here
    frame = SimulatedCamera(model, seed=2).expose(
        blob((256, 256), ideal[0], ideal[1], 1.2, 1.0), 1.0
    )
    x, y, _ = centroid(frame.image_dn)
    assert np.hypot(x - proj[0], y - proj[1]) < 0.05


def test_motion_smear_against_uniform_line_closed_form() -> None:
    """Validation Test Description: rotating at ω about +y_C during the exposure, a Gaussian
    spot (σ 1.5 px) becomes a line along x of length ℓ = |ω|·t·f_px: its second central
    moment along x must be σ² + ℓ²/12 within 3 %, along y σ² within 3 %, and its centroid
    (mid-exposure position) unmoved within 0.02 px."""
    t, sigma = 0.1, 1.5
    omega = np.array([0.0, 12.0, 0.0]) / SMALL.fx_px / t  # 12 px of smear
    frame = SimulatedCamera(QUIET, seed=3).expose(
        blob((256, 256), 100.3, 140.6, sigma, 1.0), t, omega_CN_C_rad_s=omega
    )
    x, y, m = centroid(frame.image_dn)
    assert abs(x - 100.3) < 0.02 and abs(y - 140.6) < 0.02
    ell = np.linalg.norm(omega) * t * SMALL.fx_px
    assert abs(m["mu20"] / m["m00"] / (sigma**2 + ell**2 / 12) - 1) < 0.03
    assert abs(m["mu02"] / m["m00"] / sigma**2 - 1) < 0.03


def test_full_well_adc_and_hot_pixels() -> None:
    """Validation Test Description: a radiance far above saturation must read the full well
    (1e5 e⁻ / 25 e⁻/DN + 50 DN bias = 4050 DN, below the 12-bit 4095) on every pixel (± 2 DN
    of read noise) and count them saturated; a dark frame must show the seeded hot pixels
    (fraction 1e-3 ± 20 %) as the only pixels above bias + 10σ_read, identically for the
    same seed."""
    model = CameraModel(intrinsics=SMALL, hot_pixel_fraction=1e-3)
    cam = SimulatedCamera(model, seed=4)
    sat = cam.expose(np.full((256, 256), 10.0), 1.0)
    assert np.all(np.abs(sat.image_dn.astype(int) - 4050) <= 2) and sat.saturated_px == 256 * 256
    dark = cam.expose(np.zeros((256, 256)), 0.1)
    hot = cam.hot_pixel_mask
    assert abs(hot.mean() / 1e-3 - 1) < 0.2
    np.testing.assert_array_equal(dark.image_dn > 50 + 10 * 10 / 25 + 4, hot)
    again = SimulatedCamera(model, seed=4)
    again.expose(np.full((256, 256), 10.0), 1.0)
    np.testing.assert_array_equal(again.expose(np.zeros((256, 256)), 0.1).image_dn, dark.image_dn)
    other = SimulatedCamera(model, seed=5).expose(np.zeros((256, 256)), 0.1).image_dn
    assert not np.array_equal(other, dark.image_dn)


def test_roi_readout_shape_and_content() -> None:
    """Validation Test Description: an ROI readout must have the ROI's shape and see the
    scene at the ROI's place: a spot at (150.2, 60.7) read through ROI (128, 32, 64, 64) has
    its centroid at (22.2, 28.7) within 0.02 px."""
    roi = Roi(128, 32, 64, 64)
    frame = SimulatedCamera(QUIET, seed=6).expose(
        blob((256, 256), 150.2, 60.7, 1.5, 1.0), 1.0, roi=roi
    )
    assert frame.image_dn.shape == (64, 64) and frame.roi == roi
    x, y, _ = centroid(frame.image_dn)
    assert abs(x - 22.2) < 0.02 and abs(y - 28.7) < 0.02


@pytest.mark.parametrize(
    ("radiance", "match"),
    [
        (np.zeros((256, 255)), "shape"),
        (np.zeros((256, 256), dtype=np.uint16), "dtype uint16"),
        (np.full((256, 256), -1.0), "non-negative"),
        (np.full((256, 256), np.nan), "non-finite"),
    ],
)
def test_bad_radiance_is_a_clear_error(radiance, match) -> None:
    """Validation Test Description: a radiance frame of the wrong shape or dtype, negative or
    non-finite, must raise CameraInputError saying what was expected and what came."""
    with pytest.raises(CameraInputError, match=match):
        SimulatedCamera(QUIET).expose(radiance, 0.1)


def test_bad_exposure_and_roi_are_clear_errors() -> None:
    """Validation Test Description: a zero exposure raises CameraInputError; an ROI outside
    the 256 × 256 sensor raises RoiError quoting the sensor size."""
    cam = SimulatedCamera(QUIET)
    with pytest.raises(CameraInputError, match="positive exposure"):
        cam.expose(np.zeros((256, 256)), 0.0)
    with pytest.raises(RoiError, match="256 x 256 px sensor"):
        cam.expose(np.zeros((256, 256)), 0.1, roi=Roi(200, 200, 64, 64))


def _dn_pmf_exact(lam: float, read_e: float, gain: float, k: np.ndarray) -> np.ndarray:
    """P(DN = k) of round((Poisson(λ) + N(0, σ_r²)) / g), bias-free, by summing the Poisson
    pmf (scipy.stats.poisson) over its support."""
    n = np.arange(max(0, int(lam - 15 * np.sqrt(lam) - 20)), int(lam + 15 * np.sqrt(lam) + 30))
    w = stats.poisson.pmf(n, lam)
    lo, hi = (k - 0.5) * gain, (k + 0.5) * gain
    if read_e == 0:
        return np.array([w[(n >= a) & (n < b)].sum() for a, b in zip(lo, hi, strict=True)])
    cdf = lambda x: special.ndtr((x[:, None] - n[None, :]) / read_e) @ w  # noqa: E731
    return cdf(hi) - cdf(lo)


def _dn_pmf_normal(lam: float, read_e: float, gain: float, k: np.ndarray) -> np.ndarray:
    """P(DN = k) of the camera's skew-corrected normal: X(z) increases with z above its
    vertex z* = −3s³/λ (≤ −3√λ, a normal tail of < 1e-20 at λ ≥ 10), so P(X < x) = Φ(z(x));
    z(x) is found by bisection on the camera's own ``shot_and_read_noise_e``."""
    z_vertex = -3.0 * (lam + read_e**2) ** 1.5 / lam

    def z_of(x: np.ndarray) -> np.ndarray:
        a, b = np.full(x.shape, max(-40.0, z_vertex)), np.full(x.shape, 40.0)
        for _ in range(80):
            mid = 0.5 * (a + b)
            below = shot_and_read_noise_e(np.full(x.shape, lam), read_e, mid) < x
            a, b = np.where(below, mid, a), np.where(below, b, mid)
        return 0.5 * (a + b)

    return special.ndtr(z_of((k + 0.5) * gain)) - special.ndtr(z_of((k - 0.5) * gain))


@pytest.mark.parametrize(
    ("read_e", "gain", "lams", "bound"),
    [
        (10.0, 25.0, (10.0, 30.0, 100.0, 300.0, 1e3, 1e4, 9e4), 1e-4),
        (0.0, 1.0, (10.0, 100.0, 1e3), 3e-3),
    ],
)
def test_normal_shot_noise_against_exact_poisson(read_e, gain, lams, bound) -> None:
    """Validation Test Description: for means λ ≥ 10 e⁻ the camera draws shot + read noise
    from a skew-corrected normal; the distribution of the resulting DN must be within the
    stated total-variation distance of the exact Poisson(λ) + N(0, σ_r²) one (scipy.stats
    Poisson pmf, summed; both quantised by the gain): 1e-4 for the default sensor (σ_r
    10 e⁻, 25 e⁻/DN), 3e-3 for a noiseless 1 e⁻/DN sensor."""
    for lam in lams:
        s = np.sqrt(lam + read_e**2)
        k = np.arange(np.floor((lam - 12 * s) / gain) - 2, np.ceil((lam + 12 * s) / gain) + 3)
        p, q = _dn_pmf_exact(lam, read_e, gain, k), _dn_pmf_normal(lam, read_e, gain, k)
        assert abs(p.sum() - 1) < 1e-9 and abs(q.sum() - 1) < 1e-9
        assert 0.5 * np.abs(p - q).sum() < bound, (lam, 0.5 * np.abs(p - q).sum())


def test_normal_shot_noise_frame_against_exact_poisson_frame() -> None:
    """Validation Test Description: a uniform frame of 40 e⁻ a pixel read out by the default
    sensor with the normal path (threshold 10 e⁻) and with exact Poisson draws everywhere
    (threshold ∞) must give DN histograms that a χ² two-sample test
    (scipy.stats.chi2_contingency) does not tell apart (p > 0.01), and the same mean DN
    within 3 standard errors."""
    intr = dataclasses.replace(SMALL, adc_bits=12)
    base = CameraModel(intrinsics=intr, hot_pixel_fraction=0.0, dark_current_e_s=0.0)
    exact_model = dataclasses.replace(base, normal_shot_noise_min_e=np.inf)
    L = 40.0 / base.electrons_per_radiance_s  # 40 e⁻ in 1 s
    a = SimulatedCamera(base, seed=11).expose(np.full((256, 256), L), 1.0).image_dn.ravel()
    b = SimulatedCamera(exact_model, seed=12).expose(np.full((256, 256), L), 1.0).image_dn
    b = b.ravel()
    lo, hi = int(min(a.min(), b.min())), int(max(a.max(), b.max()))
    table = np.stack([np.bincount(x - lo, minlength=hi - lo + 1) for x in (a, b)])
    table = table[:, table.min(axis=0) >= 5]
    assert table.shape[1] >= 3
    assert stats.chi2_contingency(table).pvalue > 0.01
    se = np.sqrt(a.var() / a.size + b.var() / b.size)
    assert abs(a.mean() - b.mean()) < 3 * se


def test_prefetched_noise_gives_the_same_frames_as_drawing_in_line() -> None:
    """Validation Test Description: a camera that draws its next frame's normal deviates on
    a background thread must read out exactly the same DN frames as one drawing them in
    line (same seed) over five full-frame exposures, and a pickled copy taken in between
    must continue the same stream. With an ROI readout in the sequence (the prefetched
    full-frame deviates are then spent) two prefetching cameras of the same seed must still
    agree bit for bit."""
    import pickle

    model = CameraModel(intrinsics=dataclasses.replace(SMALL, adc_bits=12))
    per_L = model.electrons_per_radiance_s * 0.01
    scene = (blob((256, 256), 100.3, 140.6, 2.0, 3e4) + 30.0) / per_L  # 30 … 3·10⁴ e⁻
    a = SimulatedCamera(model, seed=21, prefetch_noise=True)
    b = SimulatedCamera(model, seed=21, prefetch_noise=False)
    for _ in range(5):
        fa, fb = a.expose(scene, 0.01), b.expose(scene, 0.01)
        np.testing.assert_array_equal(fa.image_dn, fb.image_dn)
    assert fa.saturated_px == fb.saturated_px
    c = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(c.expose(scene, 0.01).image_dn, b.expose(scene, 0.01).image_dn)
    rois = [None, Roi(64, 32, 96, 80), None, None]
    p, q = (SimulatedCamera(model, seed=22) for _ in range(2))
    for roi in rois:
        np.testing.assert_array_equal(
            p.expose(scene, 0.01, roi=roi).image_dn, q.expose(scene, 0.01, roi=roi).image_dn
        )


def test_poisson_quantile_against_scipy_ppf() -> None:
    """Validation Test Description: the camera's Poisson draws by inversion equal
    scipy.stats.poisson.ppf(u, λ) (the smallest k with F(k) ≥ u) for means 0 … 10⁵ e⁻ on
    both sides of the summation/inversion switch at 16, at 4000 seeded uniforms each
    (ties F(k) = u have probability zero), and 10⁵ draws at λ = 2.7 pass a χ² goodness-of-
    fit test against the Poisson pmf (p > 0.01)."""
    rng = np.random.default_rng(3)
    for lam in (0.0, 0.05, 1.0, 2.7, 9.99, 15.9, 16.0, 40.0, 3e3, 9.9e4):
        u = rng.random(4000)
        got = poisson_quantile(np.full(u.size, lam), u)
        want = np.maximum(stats.poisson.ppf(u, lam), 0.0)
        np.testing.assert_array_equal(got, want, err_msg=f"λ = {lam}")
    got = poisson_quantile(np.full(100_000, 2.7), rng.random(100_000)).astype(int)
    observed = np.bincount(got, minlength=10)[:10]
    expected = stats.poisson.pmf(np.arange(10), 2.7) * got.size
    observed = np.append(observed, got.size - observed.sum())
    expected = np.append(expected, got.size - expected.sum())
    assert stats.chisquare(observed, expected).pvalue > 0.01


def test_noise_is_common_random_numbers_across_scenes() -> None:
    """Validation Test Description: two same-seed cameras shown scenes that differ only in
    one star (dark sky at 1 e⁻ a pixel, read through the exact Poisson path, and a bright
    region through the normal path) read out identical DN wherever the float32 radiance
    they are shown is the same, in that frame and in the next (another exposure time, as an
    auto-shutter would command): a pixel's noise depends on its own mean and deviates
    only, so a change in one part of the scene leaves every other pixel's noise alone."""
    model = CameraModel(intrinsics=dataclasses.replace(SMALL, adc_bits=12), psf_sigma_px=0.0)
    per_s = model.electrons_per_radiance_s
    sky = np.full((256, 256), 10.0 / per_s)  # 1 e⁻ in 0.1 s
    sky[150:200, 20:90] = 5e3 / per_s  # 500 e⁻: the normal path
    other = sky + blob((256, 256), 60.4, 80.7, 0.7, 3e4 / per_s)  # a star, only in `other`
    outside = other.astype(np.float32) == sky.astype(np.float32)  # as the camera sees them
    assert 20 < np.count_nonzero(~outside) < 2000
    a, b = SimulatedCamera(model, seed=9), SimulatedCamera(model, seed=9)
    for exposure_s in (0.1, 0.13):
        fa, fb = a.expose(sky, exposure_s), b.expose(other, exposure_s)
        np.testing.assert_array_equal(fa.image_dn[outside], fb.image_dn[outside])
        assert np.any(fa.image_dn[~outside] != fb.image_dn[~outside])
