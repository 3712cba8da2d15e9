"""Tests of renderer.psf: pixel-integrated Gaussian splats and the star field in radiance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.stats import norm

from renderer.psf import default_radius_px, render_stars, splat_gaussian
from renderer.scene import CameraIntrinsics, CameraPose, Effects, Scene, StarField
from renderer.stars import hipparcos

SIZE = 48
_positions = st.floats(min_value=12.0, max_value=SIZE - 13.0, allow_nan=False)
_sigmas = st.sampled_from([0.25, 0.5, 0.8, 1.3, 1.9])


def _centroid(img: np.ndarray) -> tuple[float, float]:
    ys, xs = np.indices(img.shape)
    total = img.sum()
    return float((img * xs).sum() / total), float((img * ys).sum() / total)


@settings(max_examples=60, deadline=None)
@given(x=_positions, y=_positions, sigma=_sigmas, flux=st.floats(1e-20, 1e20))
def test_splat_flux_and_centroid(x: float, y: float, sigma: float, flux: float) -> None:
    """Validation Test Description: a splat fully inside the image sums to its flux within
    1e-9 relative for σ from 0.25 to 1.9 px, and for σ ≥ 0.55 px its intensity-weighted
    centroid equals the sub-pixel position within 1e-3 px (the issue's budgets; below
    0.55 px the pixel-phase bias of test_centroid_bias_against_fourier_series takes over)."""
    img = np.zeros((SIZE, SIZE))
    splat_gaussian(img, x, y, flux, sigma)
    assert img.sum() == pytest.approx(flux, rel=1e-9)
    if sigma >= 0.55:
        cx, cy = _centroid(img)
        assert abs(cx - x) < 1e-3 and abs(cy - y) < 1e-3


@pytest.mark.parametrize("sigma", [0.2, 0.3, 0.45, 0.6, 0.8])
@pytest.mark.parametrize("x", [20.0, 20.1, 20.25, 20.4, 20.5, 20.75, 20.93])
def test_centroid_bias_against_fourier_series(sigma: float, x: float) -> None:
    """Validation Test Description: the centroid of a pixel-integrated Gaussian is biased
    towards the pixel centre by ∫ (round(t) − t) g(t − x) dt; with the sawtooth's Fourier
    series this is Σ_k (−1)^k sin(2πkx) exp(−2π²k²σ²) / (πk) (closed form, 60 terms). The
    splat's centroid matches it within 1e-9 px: the splat is the exact pixel integral, and
    the bias (≤ 1e-3 px for σ ≥ 0.55 px, 0.09 px at σ = 0.25) belongs to the detector."""
    img = np.zeros((SIZE, SIZE))
    splat_gaussian(img, x, 24.0, 1.0, sigma)
    k = np.arange(1, 61)
    terms = (-1.0) ** k * np.sin(2 * np.pi * k * x) * np.exp(-2 * (np.pi * k * sigma) ** 2)
    bias = float(np.sum(terms / (np.pi * k)))
    cx, _ = _centroid(img)
    assert cx - x == pytest.approx(bias, abs=1e-9)


_CASES = [(20.3, 21.7, 0.8), (20.5, 20.5, 0.4), (19.9, 23.0, 1.5)]


@pytest.mark.parametrize(("x", "y", "sigma"), _CASES)
@pytest.mark.parametrize(("di", "dj"), [(0, 0), (1, 0), (-1, 2), (3, -3)])
def test_pixel_value_against_scipy_dblquad(
    x: float, y: float, sigma: float, di: int, dj: int
) -> None:
    """Validation Test Description: one pixel's value equals the 2-D Gaussian density
    integrated over the pixel square [i ± ½] × [j ± ½] by scipy.integrate.dblquad, within
    1e-8 relative (or 1e-14 of the flux where the value is tiny)."""
    img = np.zeros((SIZE, SIZE))
    splat_gaussian(img, x, y, 1.0, sigma)
    i, j = round(x) + di, round(y) + dj

    def density(yy: float, xx: float) -> float:
        r2 = (xx - x) ** 2 + (yy - y) ** 2
        return math.exp(-r2 / (2 * sigma * sigma)) / (2 * math.pi * sigma * sigma)

    ref, _ = integrate.dblquad(
        density, i - 0.5, i + 0.5, j - 0.5, j + 0.5, epsabs=1e-16, epsrel=1e-11
    )
    assert img[j, i] == pytest.approx(ref, rel=1e-8, abs=1e-14)


def test_splat_at_corner_loses_outside_flux() -> None:
    """Validation Test Description: a star centred on the corner pixel (0, 0) keeps only
    the part of the Gaussian over the image, Φ(½/σ)² of its flux by scipy.stats.norm
    (1e-9 relative): flux outside the detector is lost, nothing wraps around."""
    img = np.zeros((SIZE, SIZE))
    sigma = 0.9
    splat_gaussian(img, 0.0, 0.0, 1.0, sigma)
    assert img.sum() == pytest.approx(norm.cdf(0.5 / sigma) ** 2, rel=1e-9)
    assert img[-1, :].sum() == 0.0 and img[:, -1].sum() == 0.0


def test_overlapping_splats_add() -> None:
    """Validation Test Description: splats of several sources at one position add linearly
    (np.add.at accumulates duplicates): three unit stars give three times one star, and a
    vectorised call equals one call per star (1e-15)."""
    one = np.zeros((SIZE, SIZE))
    splat_gaussian(one, 20.2, 24.9, 1.0, 0.8)
    three = np.zeros((SIZE, SIZE))
    splat_gaussian(three, [20.2, 20.2, 20.2], [24.9, 24.9, 24.9], [1.0, 1.0, 1.0], 0.8)
    np.testing.assert_allclose(three, 3 * one, rtol=1e-15, atol=0)
    xs, ys, fs = [5.5, 30.1, 31.0], [40.2, 12.7, 13.3], [2.0, 0.5, 7.0]
    loop = np.zeros((SIZE, SIZE))
    for xx, yy, ff in zip(xs, ys, fs, strict=True):
        splat_gaussian(loop, xx, yy, ff, 1.1)
    vec = np.zeros((SIZE, SIZE))
    splat_gaussian(vec, xs, ys, fs, 1.1)
    np.testing.assert_allclose(vec, loop, rtol=1e-15, atol=1e-18)


def test_default_radius_holds_the_flux() -> None:
    """Validation Test Description: the default window (6σ + 1 px) leaves out less than
    1e-8 of the Gaussian (2 Φ(−6) ≈ 2e-9 per axis, scipy.stats.norm)."""
    for sigma in (0.2, 0.8, 3.0):
        r = default_radius_px(sigma)
        assert 2 * norm.sf((r - 0.5) / sigma) < 1e-8


@pytest.mark.parametrize(
    ("image", "x", "sigma", "message"),
    [
        (np.zeros((4, 4), dtype=np.float32), 1.0, 1.0, "2-D float64 image"),
        (np.zeros((4, 4, 3)), 1.0, 1.0, "got shape \\(4, 4, 3\\)"),
        (np.zeros((4, 4)), float("nan"), 1.0, "finite positions"),
        (np.zeros((4, 4)), 1.0, 0.0, "sigma_px > 0, got minimum 0.0"),
    ],
)
def test_splat_bad_input_messages(image: np.ndarray, x: float, sigma: float, message: str) -> None:
    """Validation Test Description: a float32 or 3-D image, a NaN position and σ = 0 are
    refused with a message saying what was expected and what came."""
    with pytest.raises(ValueError, match=message):
        splat_gaussian(image, x, 1.0, 1.0, sigma)


# --------------------------------------------------------------------------- render_stars


def _scene(**effects: bool) -> Scene:
    camera = CameraIntrinsics().with_size(256, 256)
    pose = CameraPose.looking_at((-1e5 * 0.08, -1e5 * 0.99, 1e5 * 0.02))  # towards Orion
    field = StarField(mag_limit=8.0)
    return Scene(pose=pose, camera=camera, stars=field, effects=Effects(**effects))


def test_rendered_radiance_integrates_to_star_irradiance() -> None:
    """Validation Test Description: the radiance image times the pixel solid angle ifov²
    sums to Σ E_k f_k, E_k the irradiance of each star drawn and f_k the fraction of its
    Gaussian over the detector by scipy.stats.norm (Φ differences per axis), within 1e-8
    relative: the splats conserve W m⁻² nm⁻¹, stars straddling the edge included."""
    scene = _scene()
    img = np.zeros((256, 256))
    drawn = render_stars(scene, img)
    assert len(drawn) >= 5
    s = scene.stars.psf_sigma_px

    def fraction(c: np.ndarray) -> np.ndarray:
        return norm.cdf((255.5 - c) / s) - norm.cdf((-0.5 - c) / s)

    expected = float(np.sum(drawn.irradiance_W_m2_nm * fraction(drawn.x_px) * fraction(drawn.y_px)))
    assert img.sum() * scene.camera.ifov_rad**2 == pytest.approx(expected, rel=1e-8)


def test_occluded_stars_are_dropped() -> None:
    """Validation Test Description: masking the pixel under one star removes exactly that
    star from the result and its light from the image (the rest is unchanged to 1e-12)."""
    scene = _scene()
    full = np.zeros((256, 256))
    drawn = render_stars(scene, full)
    k = int(np.argmin(drawn.vmag))  # the brightest
    mask = np.zeros((256, 256), dtype=bool)
    mask[round(drawn.y_px[k]), round(drawn.x_px[k])] = True
    masked = np.zeros((256, 256))
    kept = render_stars(scene, masked, occlusion_mask=mask)
    assert set(drawn.hip_id) - set(kept.hip_id) == {drawn.hip_id[k]}
    alone = np.zeros((256, 256))
    flux = drawn.irradiance_W_m2_nm[k] / scene.camera.ifov_rad**2
    splat_gaussian(alone, drawn.x_px[k], drawn.y_px[k], flux, scene.stars.psf_sigma_px)
    np.testing.assert_allclose(masked, full - alone, rtol=0, atol=1e-12 * full.max())


def test_stars_switched_off_draws_nothing() -> None:
    """Validation Test Description: with Effects(stars=False) the image is untouched and no
    star is returned."""
    img = np.zeros((256, 256))
    assert len(render_stars(_scene(stars=False), img)) == 0
    assert not img.any()


def test_render_stars_checks_shapes() -> None:
    """Validation Test Description: an image or mask not of the camera's shape is refused,
    the message naming both shapes."""
    scene = _scene()
    with pytest.raises(ValueError, match=r"camera's shape \(256, 256\), got \(10, 20\)"):
        render_stars(scene, np.zeros((10, 20)))
    with pytest.raises(ValueError, match=r"image's shape \(256, 256\), got \(3, 3\)"):
        render_stars(scene, np.zeros((256, 256)), occlusion_mask=np.zeros((3, 3), dtype=bool))


def test_render_uses_default_catalogue() -> None:
    """Validation Test Description: render_stars with and without an explicit catalogue
    (the process-wide Hipparcos load) draws identical images (bit for bit)."""
    a, b = np.zeros((256, 256)), np.zeros((256, 256))
    render_stars(_scene(), a)
    render_stars(_scene(), b, catalogue=hipparcos())
    np.testing.assert_array_equal(a, b)
