"""Tests of NSO detection, centre of brightness and the brightest-pixel estimate."""

import numpy as np
from _dpu_starfield import add_noise, render_psfs

from dpu_interfaces.sim.nso import detect_nsos
from dpu_interfaces.sim.roi import Roi


def asymmetric_coma(shape, cx, cy, R, k, phi0, amp=1000.0, ss=8):
    """I = amp (1 + k cos(φ − φ0)) / ρ inside ρ ≤ R, averaged over ss×ss sub-pixels."""
    h, w = shape
    off = (np.arange(ss) + 0.5) / ss - 0.5
    y = (np.arange(h)[:, None] + off[None, :]).ravel()
    x = (np.arange(w)[:, None] + off[None, :]).ravel()
    X, Y = np.meshgrid(x - cx, y - cy)
    rho = np.maximum(np.hypot(X, Y), 1e-3)
    img = amp * (1 + k * np.cos(np.arctan2(Y, X) - phi0)) / rho * (rho <= R)
    return img.reshape(h, ss, w, ss).mean(axis=(1, 3))


def test_cob_sunward_bias_against_closed_form() -> None:
    """Validation Test Description: for a 1/ρ coma with a (1 + k cos φ) sunward asymmetry cut
    at radius R, the exact CoB offset is k·R/4 towards φ0 (∫∫ x I dA / ∫∫ I dA =
    (kπR²/2)/(2πR)). With k = 0.5, R = 40 px, φ0 = 30° the measured CoB must be
    (5 cos30°, 5 sin30°) px from the nucleus to within 0.1 px."""
    cx, cy, R, k, phi0 = 200.3, 150.6, 40.0, 0.5, np.radians(30.0)
    img = asymmetric_coma((300, 400), cx, cy, R, k, phi0)
    nsos, _ = detect_nsos(img, Roi(100, 50, 200, 200), k_sigma=5.0)
    expect = np.array([cx, cy]) + k * R / 4 * np.array([np.cos(phi0), np.sin(phi0)])
    assert abs(nsos[0].x_px - expect[0]) < 0.1 and abs(nsos[0].y_px - expect[1]) < 0.1
    # Size: the component is the whole disc, equivalent diameter 2R.
    assert abs(nsos[0].size_px - 2 * R) < 1.0


def test_cob_of_symmetric_blob_against_true_centre() -> None:
    """Validation Test Description: a noisy, symmetric, rendered blob (σ 3 px, 2·10⁵ e⁻) in an
    ROI must have its CoB within 0.05 px of the true centre, its SNR above 100 and be the
    first NSO; the brightest pixel lies within 1 px of the centre although a hot pixel twice
    as bright sits elsewhere in the ROI."""
    rng = np.random.default_rng(4)
    e = render_psfs((256, 256), np.array([120.4]), np.array([130.8]), np.array([2e5]), 3.0, 12)
    e += render_psfs((256, 256), np.array([60.0]), np.array([60.0]), np.array([3e3]), 0.8)
    e[150, 150] += 2 * e.max()
    img = add_noise(e, rng)
    nsos, bright = detect_nsos(img, Roi(40, 40, 160, 160), gain_e_per_dn=1.0)
    assert abs(nsos[0].x_px - 120.4) < 0.05 and abs(nsos[0].y_px - 130.8) < 0.05
    assert nsos[0].snr > 100
    assert abs(bright.x_px - 120.4) <= 1 and abs(bright.y_px - 130.8) <= 1
    # The star at (60, 60) is an NSO too unless excluded as an identified star.
    assert any(abs(n.x_px - 60) < 1 for n in nsos)
    nsos2, _ = detect_nsos(img, Roi(40, 40, 160, 160), exclude_xy_px=np.array([[60.0, 60.0]]))
    assert not any(abs(n.x_px - 60) < 1 for n in nsos2)
