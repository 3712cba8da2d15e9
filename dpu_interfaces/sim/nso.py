"""Non-stellar object (comet) detection and centre of brightness inside the ROI.

A DPU's thresholding: the background and noise are taken from the ROI's border pixels
(median, 1.4826·MAD) — the sky where the comet is small, the outer coma where it fills the
ROI — and pixels above ``background + k·σ`` are grouped into 8-connected components
(``cv2.connectedComponentsWithStats``). Each component's centre of brightness (CoB) is its
background-subtracted intensity-weighted mean position (first moments, ``cv2.moments``). The
brightest pixel (after a 3×3 median, which removes single hot pixels) is the second estimate.

Assumptions and limitations: the CoB of an asymmetric coma is biased towards its brighter
side — sunward for a coma with K1 > 0 — by an amount that grows with the part of the coma
above the threshold (for a 1/ρ coma ∝ (1 + k cos φ) cut at radius R: k·R/4); this is the
physical bias the navigation filter must live with, not corrected here. Components within
``exclude_radius_px`` of an identified star are not NSOs.

What the DPU sees (:func:`classify_view`): the nucleus is a brightness maximum inside the
field; the coma of a nucleus outside the field is a blob whose brightness rises towards the
field's edge. So each component also carries where its (3×3-median) peak is and whether it
touches the ROI's border, and the view is ``NUCLEUS`` when the brightest component (by
flux) peaks at least ``edge_margin_px`` inside the ROI, ``COMA_EDGE`` when it touches the
border and peaks within that margin of it (coma only, or the nucleus cut by the edge: its
CoB is then no nucleus line of sight), and ``NONE`` without a component. The criterion
needs no model of the nucleus's expected size or brightness, which change by orders of
magnitude over a fly-by; its limitation is that a nucleus whose peak sits within the margin
of the edge is reported as ``COMA_EDGE`` (a margin of 2 px at 128² is 0.08° of a 5° field).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.roi import Roi

__all__ = [
    "BrightestPixel",
    "NsoDetection",
    "TargetView",
    "border_background",
    "classify_view",
    "detect_nsos",
]

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, slots=True)
class NsoDetection:
    x_px: float  # [px] CoB, full-frame coordinates
    y_px: float  # [px]
    flux_dn: float  # [DN] background-subtracted sum over the component
    size_px: float  # [px] equivalent diameter 2·sqrt(area/π)
    snr: float
    peak_x_px: float = float("nan")  # [px] the component's brightest (3×3-median) pixel
    peak_y_px: float = float("nan")  # [px]
    touches_border: bool = False  # the component reaches the ROI's outermost pixels

    def at_edge(self, roi: Roi, margin_px: float) -> bool:
        """Whether this is a blob running off the ROI: it touches the border and its peak
        lies within ``margin_px`` of it (brightness rising towards the edge)."""
        if not self.touches_border:
            return False
        dx = min(self.peak_x_px - roi.x0, roi.x0 + roi.width - 1 - self.peak_x_px)
        dy = min(self.peak_y_px - roi.y0, roi.y0 + roi.height - 1 - self.peak_y_px)
        return min(dx, dy) < margin_px


class TargetView(enum.Enum):
    """What the NSO detection shows (see the module doc)."""

    NONE = "none"  # no component above the threshold
    NUCLEUS = "nucleus"  # the brightest component peaks inside the field
    COMA_EDGE = "coma_edge"  # coma only, or the target cut by the field's edge


@dataclass(frozen=True, slots=True)
class BrightestPixel:
    x_px: float  # [px] full-frame coordinates
    y_px: float  # [px]
    value_dn: float  # [DN] after the 3×3 median


def _border(img: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.concatenate([img[0], img[-1], img[1:-1, 0], img[1:-1, -1]])


def border_background(image: NDArray[np.generic]) -> tuple[float, float]:
    """Background (median) and noise σ (1.4826·MAD, at least the 1/√12 DN of integer
    rounding) of the image's border pixels: the DPU's threshold reference."""
    border = _border(np.asarray(image, dtype=np.float64))
    bg = float(np.median(border))
    return bg, max(_MAD_TO_SIGMA * float(np.median(np.abs(border - bg))), 1.0 / np.sqrt(12.0))


def detect_nsos(
    image: NDArray[np.generic],
    roi: Roi | None = None,
    k_sigma: float = 5.0,
    min_area_px: int = 2,
    gain_e_per_dn: float = 1.0,
    exclude_xy_px: NDArray[np.float64] | None = None,
    exclude_radius_px: float = 2.0,
    max_count: int = 8,
    peak_fraction: float = 0.0,
) -> tuple[list[NsoDetection], BrightestPixel]:
    """NSOs in the ROI (brightest first, at most ``max_count``) and the brightest pixel.

    ``peak_fraction`` > 0 raises the threshold to that fraction of the (median-filtered)
    peak above the background, as navigation DPUs do to centroid the nucleus rather than
    the whole coma: the CoB bias of an asymmetric coma scales with the radius the threshold
    lets in (k·R/4 above), and a peak-relative threshold keeps R near the nucleus.
    """
    full = np.asarray(image)
    roi = Roi(0, 0, full.shape[1], full.shape[0]) if roi is None else roi
    raw = roi.crop(full)
    if raw.shape[0] < 3 or raw.shape[1] < 3:
        raise ValueError(f"detect_nsos expected an ROI of at least 3 x 3 px, got {raw.shape}")
    bg, sigma = border_background(raw)
    # medianBlur takes 8/16-bit integers as they are (their median is exact in float32).
    med = cv2.medianBlur(raw if raw.dtype in (np.uint8, np.uint16) else raw.astype(np.float32), 3)
    iy, ix = np.unravel_index(int(np.argmax(med)), med.shape)
    brightest = BrightestPixel(float(ix + roi.x0), float(iy + roi.y0), float(med[iy, ix]))
    threshold = max(k_sigma * sigma, peak_fraction * (float(med[iy, ix]) - bg))
    # Label only the bounding box of the pixels above the threshold: components do not
    # cross it, so labels, stats and moments are those of the whole ROI. The box is found
    # with a threshold a hair lower (a superset, whatever the rounding of bg + threshold),
    # and the mask is then formed exactly as before inside it.
    loose = bg + threshold - 1e-9 * (abs(bg) + abs(threshold) + 1.0)
    bx, by, bw, bh = cv2.boundingRect((raw > loose).view(np.uint8))
    if bw == 0 or bh == 0:
        return [], brightest
    sub = np.asarray(raw[by : by + bh, bx : bx + bw], dtype=np.float64) - bg
    mask = (sub > threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    stats[:, 0] += bx
    stats[:, 1] += by
    found: list[NsoDetection] = []
    sub_med = np.asarray(med[by : by + bh, bx : bx + bw], dtype=np.float64)
    h_roi, w_roi = raw.shape
    for k in range(1, n):
        x0, y0, w, h, area = (int(v) for v in stats[k])
        if area < min_area_px:
            continue
        ya, xa = y0 - by, x0 - bx
        comp = np.where(labels[ya : ya + h, xa : xa + w] == k, sub[ya : ya + h, xa : xa + w], 0.0)
        m = cv2.moments(comp)
        if m["m00"] <= 0:
            continue
        x = roi.x0 + x0 + m["m10"] / m["m00"]
        y = roi.y0 + y0 + m["m01"] / m["m00"]
        if exclude_xy_px is not None and len(exclude_xy_px):
            if (
                np.min(np.hypot(exclude_xy_px[:, 0] - x, exclude_xy_px[:, 1] - y))
                < exclude_radius_px
            ):
                continue
        flux = float(m["m00"])
        snr = flux / float(np.sqrt(area * sigma * sigma + flux / gain_e_per_dn))
        own = labels[ya : ya + h, xa : xa + w] == k
        py, px = np.unravel_index(
            int(np.argmax(np.where(own, sub_med[ya : ya + h, xa : xa + w], -np.inf))), own.shape
        )
        touches = x0 == 0 or y0 == 0 or x0 + w == w_roi or y0 + h == h_roi
        found.append(
            NsoDetection(
                x, y, flux, 2.0 * float(np.sqrt(area / np.pi)), snr,
                float(roi.x0 + x0 + px), float(roi.y0 + y0 + py), bool(touches),
            )
        )
    found.sort(key=lambda d: -d.flux_dn)
    return found[:max_count], brightest


def classify_view(
    nsos: list[NsoDetection] | tuple[NsoDetection, ...], roi: Roi, edge_margin_px: float = 2.0
) -> TargetView:
    """Nucleus, coma only, or nothing, from the detections (brightest first) in ``roi``.

    >>> roi = Roi(0, 0, 128, 128)
    >>> inside = NsoDetection(64.0, 60.0, 5e4, 9.0, 80.0, 64.0, 61.0, False)
    >>> edge = NsoDetection(120.0, 60.0, 9e4, 40.0, 90.0, 127.0, 58.0, True)
    >>> classify_view([inside], roi).name, classify_view([edge, inside], roi).name
    ('NUCLEUS', 'COMA_EDGE')
    """
    if not nsos:
        return TargetView.NONE
    return TargetView.COMA_EDGE if nsos[0].at_edge(roi, edge_margin_px) else TargetView.NUCLEUS
