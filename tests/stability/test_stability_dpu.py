"""Stability suite — the simulated DPU's image processing on degenerate frames: an all-zero
frame, a frame with one hot pixel, a saturated nucleus (a plateau at the ADC maximum) and an
empty ROI (flat sky). References: closed forms (the plateau's centroid is its geometric
centre; a flat frame has no NSO; the 3×3 median removes a single hot pixel).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpu_interfaces.sim.nso import detect_nsos
from dpu_interfaces.sim.roi import Roi
from dpu_interfaces.sim.stars_detect import detect_stars

SHAPE = (64, 64)
ADC_MAX = 4095


@pytest.mark.parametrize("level", [0, 50])
def test_flat_frames_give_no_nso_and_finite_brightest(level: int) -> None:
    """Validation Test Description: an all-zero frame and a flat 50 DN frame (an empty ROI
    of sky) give no NSO, no star, and a finite brightest pixel equal to the level exactly."""
    img = np.full(SHAPE, level, dtype=np.uint16)
    nsos, brightest = detect_nsos(img, Roi(8, 8, 40, 40), gain_e_per_dn=25.0)
    assert nsos == []
    assert brightest.value_dn == level and math.isfinite(brightest.x_px)
    assert len(detect_stars(img, 0.8, 5.0, 25.0)) == 0


def test_single_hot_pixel_is_not_an_nso_nor_the_brightest() -> None:
    """Validation Test Description: one pixel at the ADC maximum on a flat 50 DN frame: the
    NSO search needs ≥ 2 connected pixels so finds none, and the brightest pixel after the
    3×3 median is the background (50 DN exactly)."""
    img = np.full(SHAPE, 50, dtype=np.uint16)
    img[20, 30] = ADC_MAX
    nsos, brightest = detect_nsos(img, gain_e_per_dn=25.0)
    assert nsos == []
    assert brightest.value_dn == 50.0


def test_saturated_nucleus_centroid_is_the_plateau_centre() -> None:
    """Validation Test Description: a saturated 7 × 9 px plateau at the ADC maximum centred at
    (33, 21) on a 50 DN sky: one NSO, its CoB at the plateau's centre to 1e-9 px, flux =
    area × (max − sky) exactly, finite SNR."""
    img = np.full(SHAPE, 50, dtype=np.uint16)
    img[17:26, 30:37] = ADC_MAX
    nsos, _ = detect_nsos(img, gain_e_per_dn=25.0)
    assert len(nsos) == 1
    n = nsos[0]
    assert abs(n.x_px - 33.0) < 1e-9 and abs(n.y_px - 21.0) < 1e-9
    assert n.flux_dn == pytest.approx(63 * (ADC_MAX - 50), rel=1e-12)
    assert math.isfinite(n.snr)
