"""Star detection and sub-pixel centroiding, as a star tracker's DPU does it.

Detection: robust background and noise (median, 1.4826·MAD), a k-σ threshold and OpenCV's
8-connected components (``cv2.connectedComponentsWithStats``). Centroid: the first moments of
the background-subtracted component (``cv2.moments``) seed an iteratively Gaussian-weighted
centroid — SExtractor's windowed position XWIN (Bertin & Arnouts 1996; SExtractor manual
§"Windowed positional parameters"): ``x ← x + 2 Σ w I (xᵢ − x) / Σ w I`` with a Gaussian
window of the PSF's width. Its fixed point is the centre of any symmetric PSF, and the
window suppresses the noise of the far pixels that biases plain thresholded moments.

Assumptions and limitations: a uniform background over the frame (the coma's gradient is
handled by the NSO stage, and stars on top of bright coma are not expected to be tracked);
PSF roughly Gaussian with known σ; components touching the frame edge are dropped; single
hot pixels are rejected by their sharpness (peak / flux), a PSF narrower than ~0.5 px would
be rejected too.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["StarDetections", "background_and_noise", "detect_stars", "windowed_centroid"]

_MAD_TO_SIGMA = 1.4826  # σ of a normal distribution per median absolute deviation
_MAX_SHARPNESS = 0.6  # peak/flux above this is a hot pixel, not a PSF of σ ≳ 0.5 px


@dataclass(frozen=True, slots=True)
class StarDetections:
    """Detected point sources, brightest first. Positions in OpenCV pixel coordinates
    (pixel centres at integers) [px]; flux and peak background-subtracted [DN]."""

    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    flux_dn: NDArray[np.float64]
    peak_dn: NDArray[np.float64]
    snr: NDArray[np.float64]
    background_dn: float
    noise_dn: float

    def __len__(self) -> int:
        return int(self.x_px.size)


def background_and_noise(image: NDArray[np.floating] | NDArray[np.integer]) -> tuple[float, float]:
    """Robust background level and per-pixel noise σ of a mostly-empty frame [DN].

    Median and 1.4826·MAD, on a 1-in-4 subsample for speed; a zero MAD (quantised, noise
    well below 1 DN) falls back to the quantisation noise 1/√12 DN.
    """
    sample = np.asarray(image[::4, ::4], dtype=np.float64)
    med = float(np.median(sample))
    mad = float(np.median(np.abs(sample - med)))
    sigma = max(_MAD_TO_SIGMA * mad, 1.0 / np.sqrt(12.0))
    return med, sigma


def windowed_centroid(
    image: NDArray[np.float64],
    x0: float,
    y0: float,
    sigma_w_px: float,
    half_px: int = 4,
    iterations: int = 12,
) -> tuple[float, float]:
    """Iterative Gaussian-windowed centroid (SExtractor XWIN) of a background-subtracted image.

    Starts at (x0, y0) and stops when a step is below 1e-4 px or after ``iterations``.
    """
    h, w = image.shape
    x, y = float(x0), float(y0)
    inv2s2 = 1.0 / (2.0 * sigma_w_px * sigma_w_px)
    for _ in range(iterations):
        ix, iy = round(x), round(y)
        xa, xb = max(ix - half_px, 0), min(ix + half_px + 1, w)
        ya, yb = max(iy - half_px, 0), min(iy + half_px + 1, h)
        cut = image[ya:yb, xa:xb]
        gx = np.arange(xa, xb, dtype=np.float64) - x
        gy = np.arange(ya, yb, dtype=np.float64) - y
        wgt = np.exp(-(gy[:, None] ** 2 + gx[None, :] ** 2) * inv2s2) * cut
        s = float(wgt.sum())
        if s <= 0.0:
            break
        dx = 2.0 * float((wgt * gx[None, :]).sum()) / s
        dy = 2.0 * float((wgt * gy[:, None]).sum()) / s
        # A step larger than the window means the seed was off the PSF; damp it.
        dx, dy = float(np.clip(dx, -1.0, 1.0)), float(np.clip(dy, -1.0, 1.0))
        x, y = x + dx, y + dy
        if dx * dx + dy * dy < 1e-8:
            break
    return x, y


def detect_stars(
    image: NDArray[np.floating] | NDArray[np.integer],
    psf_sigma_px: float = 0.8,
    k_sigma: float = 5.0,
    gain_e_per_dn: float = 1.0,
    max_area_px: int = 200,
    max_stars: int = 200,
) -> StarDetections:
    """Detect and centroid point sources in a frame (see the module docstring).

    ``gain_e_per_dn`` enters only the shot-noise term of the reported SNR.
    """
    img = np.asarray(image, dtype=np.float64)
    bg, sigma = background_and_noise(img)
    sub = img - bg
    mask = (sub > k_sigma * sigma).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = img.shape
    half = max(3, int(np.ceil(3.0 * psf_sigma_px)))
    rows: list[tuple[float, float, float, float, float]] = []
    for k in range(1, n):
        x0, y0, ww, hh, area = (int(v) for v in stats[k])
        if area > max_area_px or x0 == 0 or y0 == 0 or x0 + ww >= w or y0 + hh >= h:
            continue
        comp = np.where(labels[y0 : y0 + hh, x0 : x0 + ww] == k, sub[y0 : y0 + hh, x0 : x0 + ww], 0)
        m = cv2.moments(comp.astype(np.float64))
        if m["m00"] <= 0:
            continue
        xc, yc = x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"]
        xc, yc = windowed_centroid(sub, xc, yc, psf_sigma_px, half_px=half)
        ix, iy = round(xc), round(yc)
        if ix - half < 0 or iy - half < 0 or ix + half >= w or iy + half >= h:
            continue
        box = sub[iy - half : iy + half + 1, ix - half : ix + half + 1]
        flux = float(box.sum())
        peak = float(box.max())
        if flux <= 0 or peak / flux > _MAX_SHARPNESS:
            continue
        noise = np.sqrt(box.size * sigma * sigma + flux / gain_e_per_dn)
        rows.append((xc, yc, flux, peak, flux / noise))
    rows.sort(key=lambda r: -r[2])
    arr = np.array(rows[:max_stars], dtype=np.float64).reshape(-1, 5)
    return StarDetections(
        x_px=arr[:, 0].copy(),
        y_px=arr[:, 1].copy(),
        flux_dn=arr[:, 2].copy(),
        peak_dn=arr[:, 3].copy(),
        snr=arr[:, 4].copy(),
        background_dn=bg,
        noise_dn=sigma,
    )
