"""Validates renderer.coma_model: density, default bins, Afρ anchor, single-bin equivalent.

References: the EDCM density formula of DESIGN.md §4 evaluated by hand; A'Hearn et al.'s
Afρ = 8πΦΣp σ C for a 1/r² coma (the aperture law itself is tested on rendered images in
test_coma.py); the seed paper's single-bin equivalence C_eq r_eq² α = Σ C_i r_i² α_i.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from renderer.coma_model import (
    afrho_cm,
    bin_weights,
    default_bins,
    default_coma,
    density,
    single_bin_equivalent,
)
from renderer.scene import Coma, DustBin


def test_density_against_the_formula() -> None:
    """Validation Test Description: ρ at three points equals C/|p|²(1 + K1cosθ + K2cos²θ)
    computed by hand, to 1e-15 relative, activity scaling linear."""
    b = DustBin(radius_um=10.0, C_km_inv=3.0, K1=0.4, K2=0.3)
    s = np.array([0.0, 1.0, 0.0])
    pts = np.array([[0.0, 10.0, 0.0], [10.0, 0.0, 0.0], [0.0, -5.0, 5.0]])
    cos_t = np.array([1.0, 0.0, -1 / math.sqrt(2)])
    r2 = np.array([100.0, 100.0, 50.0])
    expected = 3.0 / r2 * (1 + 0.4 * cos_t + 0.3 * cos_t**2)
    np.testing.assert_allclose(density(b, pts, s), expected, rtol=1e-15)
    np.testing.assert_allclose(density(b, pts, s, activity=1.5), 1.5 * expected, rtol=1e-15)


def test_default_bins_hit_their_afrho_and_size_distribution() -> None:
    """Validation Test Description: the default bins reproduce the requested A(0)fρ to 1e-12;
    number per decade falls as a^-2.5 (dn/da ∝ a^-3.5); activity scales Afρ linearly."""
    bins = default_bins(2500.0)
    coma = Coma(bins=bins)
    assert afrho_cm(coma) == pytest.approx(2500.0, rel=1e-12)
    c = np.array([b.C_km_inv for b in bins])
    a = np.array([b.radius_um for b in bins])
    np.testing.assert_allclose(c[1:] / c[:-1], (a[1:] / a[:-1]) ** -2.5, rtol=1e-12)
    assert afrho_cm(default_coma(1000.0, activity=1.5)) == pytest.approx(1500.0, rel=1e-12)


def test_bin_weights_sum_the_bins() -> None:
    """Validation Test Description: W0, W1, W2 equal Σ pσC(1, K1, K2) by hand."""
    bins = (
        DustBin(radius_um=1.0, C_km_inv=2.0, K1=0.5, K2=0.1),
        DustBin(radius_um=3.0, C_km_inv=1.0, K1=-0.2, K2=0.0),
    )
    coma = Coma(bins=bins, activity=2.0)
    w = [2.0 * b.albedo * b.cross_section_km2 * b.C_km_inv for b in bins]
    np.testing.assert_allclose(
        bin_weights(coma), (sum(w), w[0] * 0.5 - w[1] * 0.2, w[0] * 0.1), rtol=1e-15
    )


def test_single_bin_equivalent_preserves_the_cross_section_sum() -> None:
    """Validation Test Description: Σ C r² α is preserved to 1e-12; K's are the medians."""
    bins = default_bins(1000.0)
    eq = single_bin_equivalent(bins)
    assert eq.C_km_inv * eq.radius_um**2 * eq.albedo == pytest.approx(
        sum(b.C_km_inv * b.radius_um**2 * b.albedo for b in bins), rel=1e-12
    )
    assert (eq.K1, eq.K2) == (0.5, 0.2)


def test_negative_density_and_negative_afrho_are_refused() -> None:
    """Validation Test Description: K1, K2 that make the density negative somewhere and a
    negative Afρ raise errors that say so."""
    with pytest.raises(ValidationError, match="must be ≥ 0 for all θ"):
        DustBin(radius_um=1.0, C_km_inv=1.0, K1=1.5, K2=0.0)
    with pytest.raises(ValueError, match="Afρ must be ≥ 0 cm"):
        default_bins(-1.0)
    with pytest.raises(ValueError, match="at least one bin"):
        single_bin_equivalent(())
