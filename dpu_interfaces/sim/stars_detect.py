"""Star detection and sub-pixel centroiding, as a star tracker's DPU does it.

Detection: a robust background map and noise (below), a k-σ threshold and OpenCV's
8-connected components (``cv2.connectedComponents``; their stats from the mask's pixels,
:func:`component_stats`). Centroid: the first moments of the background-subtracted
component (``cv2.moments``) seed an iteratively Gaussian-weighted centroid — SExtractor's
windowed position XWIN (Bertin & Arnouts 1996; SExtractor manual §"Windowed positional
parameters"): ``x ← x + 2 Σ w I (xᵢ − x) / Σ w I`` with a Gaussian window of the PSF's
width. Its fixed point is the centre of any symmetric PSF, and the
window suppresses the noise of the far pixels that biases plain thresholded moments.

Background: SExtractor's mesh (Bertin & Arnouts 1996, §3.1): the median of each cell of
about 32 × 32 px (on a 1-in-2 subsample), interpolated bilinearly over the frame
(``cv2.resize``) and subtracted; the noise σ is 1.4826·MAD of what is left (1 pixel in
16), per cell and interpolated the same way (SExtractor's RMS map), so the k-σ threshold
follows the local noise: under a NAVCAM's bright coma the shot noise is many times the dark
sky's, and one global σ let ~5000 components per 1024² frame near closest approach through
to the centroiding (40 ms of the DPU's 50). A coma seen by a star tracker pointing far from
the nucleus varies smoothly across its field by many times its shot noise (1100 ± 370 DN
against σ 25 DN at CA − 30 s, 120° off the nucleus); one global median and MAD took that
gradient for noise (σ 180 DN), set the threshold 7× too high and left 4 of the ~40 stars
above it, too few for lost-in-space.
The map costs ~5 ms at 1024² (detection 7 → 12 ms).

Assumptions and limitations: a background that is smooth over a cell (structure smaller
than ~32 px, the nucleus and the inner coma near it, is handled by the NSO stage, and stars
on top of it are not expected to be tracked);
PSF roughly Gaussian with known σ; components touching the frame edge are dropped; single
hot pixels are rejected by their sharpness (peak / flux), a PSF narrower than ~0.5 px would
be rejected too.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "StarDetections",
    "background_and_noise",
    "background_map",
    "component_stats",
    "detect_stars",
    "row_median",
    "windowed_centroid",
    "windowed_centroids",
]

_MAD_TO_SIGMA = 1.4826  # σ of a normal distribution per median absolute deviation
_MAX_SHARPNESS = 0.6  # peak/flux above this is a hot pixel, not a PSF of σ ≳ 0.5 px
_BACKGROUND_CELL_PX = 32  # mesh cell of the background map [px]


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


def row_median(a: NDArray[np.floating], keepdims: bool = False) -> NDArray[np.floating]:
    """``np.median(a, axis=-1)`` of a finite float array, bit for bit, in one partition.

    numpy's median partitions each row about both middle elements (two selections) and
    takes their mean in ``a``'s dtype, ``(lo + hi) / 2``; here one selection about the upper
    middle, the lower middle is the largest element before it. 3× faster on the
    background mesh's (32, 32, 256) cells. NaNs are not handled (np.median returns NaN)."""
    n = a.shape[-1]
    k = n // 2
    part = np.partition(a, k, axis=-1)
    med = part[..., k]
    if n % 2 == 0:
        med = (part[..., :k].max(axis=-1) + med) / a.dtype.type(2)
    return med[..., None] if keepdims else med


def component_stats(labels: NDArray[np.int32], n: int, idx: NDArray[np.intp]) -> NDArray[np.int64]:
    """cv2.connectedComponentsWithStats' stats (left, top, width, height, area) of labels
    1..n−1 from their pixels' flat indices ``idx`` (the mask's, row-major).

    OpenCV's stats visit every pixel of the frame (8 ms at 1024², the labelling alone is
    under 1 ms); a star mask holds ~0.1 % of them. Row 0 (the background) is left zero:
    detect_stars drops label 0."""
    w = labels.shape[1]
    lab = labels.reshape(-1)[idx]
    py, px = np.divmod(idx, w)
    stats = np.zeros((n, 5), np.int64)
    big = np.iinfo(np.int64).max
    left, top = np.full(n, big), np.full(n, big)
    right, bottom = np.full(n, -1), np.full(n, -1)
    np.minimum.at(left, lab, px)
    np.minimum.at(top, lab, py)
    np.maximum.at(right, lab, px)
    np.maximum.at(bottom, lab, py)
    area = np.bincount(lab, minlength=n)
    has = area > 0
    has[0] = False
    stats[has, 0], stats[has, 1] = left[has], top[has]
    stats[has, 2], stats[has, 3] = right[has] - left[has] + 1, bottom[has] - top[has] + 1
    stats[has, 4] = area[has]
    return stats


def _cells(a: NDArray[np.float32], ny: int, nx: int) -> NDArray[np.float32]:
    """``a`` cut into ny × nx cells, each cell's pixels contiguous on the last axis (one
    copy, so the medians over cells run on rows rather than strided 4-D axes)."""
    cy, cx = a.shape[0] // ny, a.shape[1] // nx
    cut = a[: ny * cy, : nx * cx].reshape(ny, cy, nx, cx).transpose(0, 2, 1, 3)
    return np.ascontiguousarray(cut).reshape(ny, nx, cy * cx)


def background_map(
    image: NDArray[np.floating] | NDArray[np.integer], cell_px: int = _BACKGROUND_CELL_PX
) -> tuple[NDArray[np.float32] | None, NDArray[np.float32] | None, float, float]:
    """The frame's background map and noise map (both None when the frame is a single cell:
    uniform), its median level and median per-pixel noise σ [DN] (see the module doc).

    A zero MAD (quantised, noise well below 1 DN) falls back to 1/√12 DN, per cell too."""
    h, w = image.shape
    ny, nx = max(1, round(h / cell_px)), max(1, round(w / cell_px))
    if ny * nx == 1:
        bg, sigma = background_and_noise(image)
        return None, None, bg, sigma
    floor = 1.0 / np.sqrt(12.0)
    sample = np.asarray(image[::2, ::2], dtype=np.float32)
    mesh = row_median(_cells(sample, ny, nx)).astype(np.float32)
    # Bilinear between cell centres (cv2.resize aligns pixel centres), flat beyond them.
    full = cv2.resize(mesh, (w, h), interpolation=cv2.INTER_LINEAR)
    # The noise per cell (SExtractor's RMS map) from the 1-in-4 subsample: under a bright
    # coma the shot noise is many times the dark sky's, and one global σ let it through as
    # thousands of 5σ "stars" per frame. A cell's MAD from its ~256 samples scatters by ~7 %;
    # SExtractor's 3 × 3 median filter of the cells keeps a low draw from lowering the
    # threshold there (one cell at −20 % turns 5σ into 4σ: 100× the false alarms).
    # The estimate is the r.m.s. inside ±3.5 σ_MAD (at least ±3.5 DN): with read noise below
    # 1 DN the integer frame's MAD is 0, and the 1/√12 DN fallback (0.29) sat under the true
    # σ (read ⊕ quantisation ≈ 0.5 DN), so a "5σ" threshold of 1.4 DN let ~10⁻⁴ of the dark
    # sky through — thousands of false stars per frame. The clipped r.m.s. counts the
    # quantisation and loses < 1 % to the clip.
    rc = _cells(sample - full[::2, ::2], ny, nx)
    rc -= row_median(rc, keepdims=True)
    dev = np.abs(rc)
    inside = dev < 3.5 * np.maximum(_MAD_TO_SIGMA * row_median(dev, keepdims=True), 1.0)
    n_in = np.maximum(inside.sum(axis=-1), 1)
    rms = np.sqrt(np.einsum("ijk,ijk->ij", np.where(inside, rc, 0.0), rc) / n_in)
    sigma_cells = np.maximum(rms, floor).astype(np.float32)
    if min(ny, nx) >= 3:
        sigma_cells = cv2.medianBlur(sigma_cells, 3)
    sigma_map = cv2.resize(sigma_cells, (w, h), interpolation=cv2.INTER_LINEAR)
    return full, sigma_map, float(np.median(mesh)), float(np.median(sigma_cells))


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


def windowed_centroids(
    image: NDArray[np.float64],
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    sigma_w_px: float,
    half_px: int = 4,
    iterations: int = 12,
    background: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`windowed_centroid` of ``image − background`` for many seeds at once (the same
    iteration, step damping and stopping rule per source), vectorised over the sources: a
    frame under a coma has
    hundreds to thousands of components, and a Python loop over them cost ~0.2 ms each.
    The Gaussian window is separable, exp(−(gx² + gy²)/2σ²) = e_x·e_y, so each step is two
    small contractions; pixels of a window off the image get a zero weight, as in the scalar
    version's clipped window. Agrees with the scalar version to rounding (~1e-12 px)."""
    h, w = image.shape
    x = np.array(x0, dtype=np.float64, copy=True).reshape(-1)
    y = np.array(y0, dtype=np.float64, copy=True).reshape(-1)
    inv2s2 = 1.0 / (2.0 * sigma_w_px * sigma_w_px)
    off = np.arange(-half_px, half_px + 1)
    grid = off[:, None] * w + off[None, :]
    flat = np.ascontiguousarray(image).reshape(-1)
    active = np.arange(x.size)
    for _ in range(iterations):
        if active.size == 0:
            break
        xa, ya = x[active], y[active]
        cols = np.rint(xa).astype(np.int64)[:, None] + off[None, :]
        rows = np.rint(ya).astype(np.int64)[:, None] + off[None, :]
        gx = cols - xa[:, None]
        gy = rows - ya[:, None]
        ex = np.where((cols >= 0) & (cols < w), np.exp(-(gx * gx) * inv2s2), 0.0)
        ey = np.where((rows >= 0) & (rows < h), np.exp(-(gy * gy) * inv2s2), 0.0)
        # Flat indices: a window column that wraps onto the next row, or a pixel off the
        # image (clipped), reads some finite pixel whose weight e_x·e_y is zero.
        centre = rows[:, half_px] * w + cols[:, half_px]
        cut = np.take(flat, np.clip(centre[:, None, None] + grid[None], 0, flat.size - 1))
        cut = cut - background
        col = np.einsum("ny,nyx->nx", ey, cut)  # Σ_y e_y I, per column
        row = np.einsum("nyx,nx->ny", cut, ex)  # Σ_x e_x I, per row
        s = np.einsum("nx,nx->n", ex, col)
        go = s > 0.0
        safe = np.where(go, s, 1.0)
        dx = np.clip(2.0 * np.einsum("nx,nx->n", ex * gx, col) / safe, -1.0, 1.0)
        dy = np.clip(2.0 * np.einsum("ny,ny->n", ey * gy, row) / safe, -1.0, 1.0)
        x[active] = np.where(go, xa + dx, xa)
        y[active] = np.where(go, ya + dy, ya)
        active = active[go & (dx * dx + dy * dy >= 1e-8)]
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

    ``gain_e_per_dn`` enters only the shot-noise term of the reported SNR. The components'
    moments and the windowed centroids are computed for all components at once (array
    code, no per-component loop).
    """
    raw = np.asarray(image)
    bg_map, sigma_map, bg, sigma = background_map(raw)
    thr = k_sigma * sigma
    if bg_map is not None:
        # float32 holds every ≤ 24-bit DN exactly; the subtraction rounds to < 1e-3 DN
        flat = np.subtract(raw, bg_map, dtype=np.float32).reshape(-1)  # background-subtracted
        offset = 0.0
        mask = flat.reshape(raw.shape) > k_sigma * sigma_map
    elif raw.dtype.kind == "f":
        flat = (raw.astype(np.float64) - bg).reshape(-1)  # background-subtracted
        offset = 0.0
        mask = flat.reshape(raw.shape) > thr
    else:
        # Integers: no float copy of the frame. A pixel's float64(value) − bg is exact, so
        # the threshold test is made on the candidates of a hair-lower integer comparison
        # exactly as on a subtracted frame; every later read subtracts bg as it goes.
        flat = np.ascontiguousarray(raw).reshape(-1)
        offset = bg
        mask = raw > bg + thr - 1e-9 * (abs(bg) + abs(thr) + 1.0)
        cand = np.flatnonzero(mask)
        mask.reshape(-1)[cand[~(flat[cand] - bg > thr)]] = False
    # labels alone, the stats from the mask's pixels (component_stats: the same numbers)
    n, labels = cv2.connectedComponents(mask.view(np.uint8), connectivity=8)
    idx = np.flatnonzero(mask)
    stats = component_stats(labels, n, idx)
    h, w = raw.shape
    half = max(3, int(np.ceil(3.0 * psf_sigma_px)))
    x0, y0, ww, hh, area = (stats[:, i].astype(np.int64) for i in range(5))
    keep = (area <= max_area_px) & (x0 > 0) & (y0 > 0) & (x0 + ww < w) & (y0 + hh < h)
    keep[0] = False  # label 0 is the background
    # First moments of every component's background-subtracted pixels (cv2.moments of the
    # component, for all components in three bincounts).
    lab = labels.reshape(-1)[idx]
    val = flat[idx] - offset
    py, px = np.divmod(idx, w)
    m00 = np.bincount(lab, val, minlength=n)
    m10 = np.bincount(lab, val * px, minlength=n)
    m01 = np.bincount(lab, val * py, minlength=n)
    keep &= m00 > 0
    ks = np.flatnonzero(keep)
    xc, yc = windowed_centroids(
        flat.reshape(h, w), m10[ks] / m00[ks], m01[ks] / m00[ks], psf_sigma_px, half, 12, offset
    )
    ix, iy = np.rint(xc).astype(np.int64), np.rint(yc).astype(np.int64)
    inside = (ix - half >= 0) & (iy - half >= 0) & (ix + half < w) & (iy + half < h)
    xc, yc, ix, iy = xc[inside], yc[inside], ix[inside], iy[inside]
    off = np.arange(-half, half + 1)
    box = flat[(iy[:, None] + off)[:, :, None] * w + (ix[:, None] + off)[:, None, :]] - offset
    flux = box.sum(axis=(1, 2))
    peak = box.max(axis=(1, 2), initial=-np.inf)
    star = (flux > 0) & (peak <= _MAX_SHARPNESS * flux)
    xc, yc, flux, peak = xc[star], yc[star], flux[star], peak[star]
    local = sigma if sigma_map is None else sigma_map[iy[star], ix[star]].astype(np.float64)
    snr = flux / np.sqrt(box.shape[1] * box.shape[2] * local * local + flux / gain_e_per_dn)
    order = np.argsort(-flux, kind="stable")[:max_stars]
    return StarDetections(
        x_px=xc[order],
        y_px=yc[order],
        flux_dn=flux[order],
        peak_dn=peak[order],
        snr=snr[order],
        background_dn=bg,
        noise_dn=sigma,
    )
