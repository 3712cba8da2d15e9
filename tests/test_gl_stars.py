"""Validates renderer.gl's star pass against a float64 numpy pixel-integrated Gaussian.

Reference: L_pix = E/Ω · ΔΦ_x ΔΦ_y with ΔΦ from scipy.special.erf in float64 (written
here, independent of the shader's erfc fit). Tolerances: pixel radiance to 1e-5 of the
star's peak pixel, centroid (first moment) within 0.01 px of the given position, total
flux to 1e-5; stars whose centre lies on the nucleus are hidden.
"""

from __future__ import annotations

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401
from scipy.special import erf

from renderer.gl.frame import GLRenderer
from renderer.gl.star_pass import StarSplats
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, Effects, Nucleus, Scene, StarField

pytestmark = pytest.mark.gl

CAM = NAVCAM.with_size(128, 128)
SIGMA = 0.8


def reference_splat(x0: float, y0: float, e: float, sigma: float) -> np.ndarray:
    def mass(c: float, n: int) -> np.ndarray:
        edges = (np.arange(n + 1) - 0.5 - c) / (sigma * np.sqrt(2.0))
        return 0.5 * np.diff(erf(edges))

    return e / CAM.ifov_rad**2 * np.outer(mass(y0, CAM.height_px), mass(x0, CAM.width_px))


def stars_scene(nucleus_on: bool = False) -> Scene:
    return Scene(
        pose=CameraPose.looking_at((50.0, 0.0, 0.0)),
        camera=CAM,
        comet=Comet(nucleus=Nucleus(radius_km=1.0), coma=Coma()),
        stars=StarField(psf_sigma_px=SIGMA),
        effects=Effects(coma=False, nucleus=nucleus_on, stars=True),
    )


STARS = StarSplats.of(
    [10.3, 40.77, 100.5, 90.0, 20.01],
    [20.6, 80.1, 15.25, 99.9, 110.49],
    [1e-13, 2e-13, 5e-14, 3e-14, 8e-14],
)


def test_splats_against_float64_erf(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the GL image of five isolated stars equals the sum of
    float64 pixel-integrated Gaussians (scipy erf) to 1e-5 of the brightest pixel, and the
    image's total flux ΣL·Ω equals ΣE to 1e-5."""
    got = gl_renderer.render(stars_scene(), stars=STARS).radiance.astype(np.float64)
    ref = sum(
        reference_splat(x, y, e, SIGMA)
        for x, y, e in zip(STARS.x_px, STARS.y_px, STARS.irradiance_W_m2_nm, strict=True)
    )
    assert np.max(np.abs(got - ref)) <= 1e-5 * ref.max()
    total = got.sum() * CAM.ifov_rad**2
    assert abs(total / STARS.irradiance_W_m2_nm.sum() - 1.0) <= 1e-5


def test_centroids_within_a_hundredth_of_a_pixel(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the intensity-weighted centroid of each star's
    footprint (±5 px window) is within 0.01 px of the position it was given."""
    img = gl_renderer.render(stars_scene(), stars=STARS).radiance.astype(np.float64)
    for x0, y0 in zip(STARS.x_px, STARS.y_px, strict=True):
        xi, yi = int(round(x0)), int(round(y0))
        win = img[yi - 5 : yi + 6, xi - 5 : xi + 6]
        yy, xx = np.mgrid[yi - 5 : yi + 6, xi - 5 : xi + 6]
        cx, cy = (win * xx).sum() / win.sum(), (win * yy).sum() / win.sum()
        assert abs(cx - x0) < 0.01 and abs(cy - y0) < 0.01


def test_stars_behind_the_nucleus_are_hidden(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: a star placed on the nucleus's disc adds nothing
    (image identical to the star-free one), while a star off the disc still adds its
    full flux (1e-5)."""
    scene = stars_scene(nucleus_on=True)
    bare = gl_renderer.render(scene).radiance.astype(np.float64)
    mask = gl_renderer.render(scene).nucleus_mask
    assert mask[64, 64]
    behind = StarSplats.of([63.7], [64.2], [1e-13])
    np.testing.assert_array_equal(gl_renderer.render(scene, stars=behind).radiance, bare)
    free = StarSplats.of([10.3], [20.6], [1e-13])
    added = gl_renderer.render(scene, stars=free).radiance.astype(np.float64) - bare
    assert abs(added.sum() * CAM.ifov_rad**2 / 1e-13 - 1.0) <= 1e-5
