"""Validates the one dust-density model (renderer.dust_density) that the renderer's coma and
gnc's impact model share.

Reference: the EDCM density law written out by hand, ρ = C/|p|² (1 + K1 cosθ + K2 cos²θ)
(DESIGN.md §4), and the two packages' use of it on the same bins.
"""

from __future__ import annotations

import numpy as np

from gnc.dust import coma_density_km3, grain_bins
from renderer.coma_model import default_coma, density
from renderer.dust_density import BinLaw, edcm_density_km3


def test_density_against_the_edcm_law_written_out() -> None:
    """Validation Test Description: at 200 random points 10–10⁵ km from the nucleus the
    shared function equals C/|p|²(1 + K1 cosθ + K2 cos²θ) evaluated directly, to 1e-15
    relative (float64 rounding), and is zero inside R_nucleus and beyond R_max."""
    rng = np.random.default_rng(3)
    p = rng.normal(size=(200, 3))
    p *= (10 ** rng.uniform(1, 5, 200) / np.linalg.norm(p, axis=1))[:, None]
    s = np.array([0.6, 0.8, 0.0])
    law = BinLaw(np.array([3.0, 7e4]), np.array([0.5, -0.3]), np.array([0.2, 0.1]))
    r = np.linalg.norm(p, axis=1)
    cos_t = p @ s / r
    want = law.C_km_inv / (r * r)[:, None] * (
        1 + law.K1 * cos_t[:, None] + law.K2 * cos_t[:, None] ** 2
    )
    np.testing.assert_allclose(edcm_density_km3(law, p, s), want, rtol=1e-15)
    cut = edcm_density_km3(law, p, s, R_nucleus_km=100.0, R_max_km=1e4)
    assert np.all(cut[r < 100.0] == 0) and np.all(cut[r > 1e4] == 0)
    inside = (r >= 100.0) & (r <= 1e4)
    np.testing.assert_array_equal(cut[inside], edcm_density_km3(law, p, s)[inside])


def test_renderer_coma_and_gnc_impact_bins_see_the_same_density() -> None:
    """Validation Test Description: the default coma at activity 2.5: the renderer's
    per-bin density and gnc's impact-model density of the same bins (gnc.dust.grain_bins)
    are bit-identical at points outside the nucleus (one model, one arithmetic)."""
    coma = default_coma(activity=2.5)
    p = np.array([[1000.0, 20.0, -5.0], [-3.0e4, 1.0e3, 2.0e2], [15.0, 0.0, 0.0]])
    s = np.array([1.0, 0.0, 0.0])
    gnc_rho = coma_density_km3(grain_bins(coma), p, s)
    for i, b in enumerate(coma.bins):
        np.testing.assert_array_equal(density(b, p, s, coma.activity), gnc_rho[:, i])
