"""Point sources as pixel-integrated PSF splats, and the star field drawn into a radiance image.

A point source at sub-pixel position (x, y) seen through a circular Gaussian PSF of width σ
deposits in pixel (i, j) (pixel centres at integers, OpenCV's convention, so pixel i spans
[i − ½, i + ½]) the fraction

    w_i = ½ [erf((i + ½ − x) / (√2 σ)) − erf((i − ½ − x) / (√2 σ))]

per axis, the product w_i w_j in 2-D (the Gaussian is separable). Pixel-integrating rather
than sampling keeps the flux exact at any σ. The intensity-weighted centroid is the position
within 1e-3 px for σ ≥ 0.55 px; for narrower PSFs it is pulled towards the pixel centre by
Σ_k (−1)^k sin(2πkx) exp(−2π²k²σ²)/(πk) (0.09 px at σ = 0.25): that bias is the detector's
(the image is the exact pixel integral), and star centroiding must live with it.

Radiance: a star of irradiance E [W m⁻² nm⁻¹] fills one pixel's solid angle Ω with mean
radiance E/Ω, and Ω = ifov² (the boresight pixel; small-angle, |x|,|y| ≪ 1 rad). Dividing by
the boresight ifov² everywhere is what makes the camera equation of DESIGN.md §4
(L (π/4)(pitch/N)² = L A_aperture ifov²) give back E A_aperture for every star; the
off-axis cos⁴ fall-off is the camera model's to apply to stars and coma alike.

Assumptions and limitations: circular Gaussian PSF (no Airy rings, no field-dependent
shape); the splat is truncated at ``radius_px`` and renormalised, so the flux of a star fully
inside the image is exact; flux falling outside the image is lost, as on a detector.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import erf

from renderer.stars import ProjectedStars, StarCatalogue, project_stars

if TYPE_CHECKING:
    from renderer.scene import Scene

__all__ = ["default_radius_px", "pixel_weights_1d", "render_stars", "splat_gaussian"]

_SQRT2 = math.sqrt(2.0)
_TRUNCATION_SIGMAS = 6.0  # the Gaussian tail beyond 6σ is 2e-9 of the flux
_CHUNK_STARS = 4096  # bounds the (stars × window²) scratch array


def default_radius_px(sigma_px: float) -> int:
    """Half-width of the splat window [px]: 6σ plus the pixel the centre sits in."""
    return int(math.ceil(_TRUNCATION_SIGMAS * sigma_px)) + 1


def pixel_weights_1d(
    centre_px: NDArray[np.float64], sigma_px: NDArray[np.float64], radius_px: int
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Pixel indices (M, 2r+1) around each centre and their Gaussian fractions (rows sum to 1)."""
    idx = np.rint(centre_px).astype(np.intp)[:, None] + np.arange(-radius_px, radius_px + 1)
    scale = 1.0 / (_SQRT2 * sigma_px[:, None])
    edges = (idx - centre_px[:, None]) * scale
    w = 0.5 * (erf(edges + 0.5 * scale) - erf(edges - 0.5 * scale))
    return idx, w / w.sum(axis=1, keepdims=True)


def splat_gaussian(
    image: NDArray[np.float64],
    x_px: ArrayLike,
    y_px: ArrayLike,
    flux: ArrayLike,
    sigma_px: ArrayLike,
    radius_px: int | None = None,
) -> None:
    """Add pixel-integrated Gaussian splats to ``image`` (float64, (h, w)) in place.

    Each splat sums to its ``flux`` (when it lies fully inside the image) and its
    intensity-weighted centroid is (x_px, y_px). ``sigma_px`` is a scalar or one per source.
    """
    if image.ndim != 2 or image.dtype != np.float64:
        raise ValueError(
            f"expected a 2-D float64 image to add splats into, got shape {image.shape} "
            f"dtype {image.dtype}"
        )
    x = np.atleast_1d(np.asarray(x_px, dtype=np.float64))
    y = np.atleast_1d(np.asarray(y_px, dtype=np.float64))
    f = np.broadcast_to(np.asarray(flux, dtype=np.float64), x.shape)
    s = np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), x.shape)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"expected x_px and y_px of one shape (M,), got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(f))):
        raise ValueError("expected finite positions and fluxes, got NaN or inf")
    if x.size and not np.all(s > 0):
        raise ValueError(f"expected sigma_px > 0, got minimum {float(np.min(s))}")
    if x.size == 0:
        return
    r = default_radius_px(float(np.max(s))) if radius_px is None else int(radius_px)
    h, w = image.shape
    for lo in range(0, x.size, _CHUNK_STARS):
        sl = slice(lo, lo + _CHUNK_STARS)
        ix, wx = pixel_weights_1d(x[sl], s[sl], r)
        iy, wy = pixel_weights_1d(y[sl], s[sl], r)
        values = f[sl, None, None] * wy[:, :, None] * wx[:, None, :]
        rows = np.broadcast_to(iy[:, :, None], values.shape)
        cols = np.broadcast_to(ix[:, None, :], values.shape)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        np.add.at(image, (rows[inside], cols[inside]), values[inside])


def render_stars(
    scene: Scene,
    image: NDArray[np.float64],
    occlusion_mask: NDArray[np.bool_] | None = None,
    catalogue: StarCatalogue | None = None,
) -> ProjectedStars:
    """Add the scene's stars to a radiance image [W m⁻² sr⁻¹ nm⁻¹] in place.

    A star whose centre pixel is True in ``occlusion_mask`` (e.g. behind the nucleus) is
    left out. Returns the stars drawn. With ``scene.effects.stars`` False nothing is drawn.
    """
    cam = scene.camera
    if image.shape != (cam.height_px, cam.width_px):
        raise ValueError(
            f"expected an image of the camera's shape ({cam.height_px}, {cam.width_px}), "
            f"got {image.shape}"
        )
    if occlusion_mask is not None and occlusion_mask.shape != image.shape:
        raise ValueError(
            f"expected an occlusion mask of the image's shape {image.shape}, "
            f"got {occlusion_mask.shape}"
        )
    if not scene.effects.is_on("stars"):
        return ProjectedStars.empty()
    sigma = scene.stars.psf_sigma_px
    radius = default_radius_px(sigma)
    stars = project_stars(scene, catalogue=catalogue, margin_px=radius + 0.5)
    if occlusion_mask is not None and len(stars):
        xi = np.rint(stars.x_px).astype(np.intp)
        yi = np.rint(stars.y_px).astype(np.intp)
        on_chip = (xi >= 0) & (xi < cam.width_px) & (yi >= 0) & (yi < cam.height_px)
        hidden = np.zeros(len(stars), dtype=bool)
        hidden[on_chip] = occlusion_mask[yi[on_chip], xi[on_chip]]
        stars = stars.subset(~hidden)
    radiance = stars.irradiance_W_m2_nm / (cam.ifov_rad * cam.ifov_rad)
    splat_gaussian(image, stars.x_px, stars.y_px, radiance, sigma, radius)
    return stars
