"""Validates renderer.phase: the Halley–Marcus table and Henyey–Greenstein.

References: the Halley–Marcus composite values quoted from Schleicher & Bair 2011 (AJ 141,
177) and the Lowell Observatory table (DESIGN.md §4), to their 3–4 printed digits; the
Henyey–Greenstein normalisation ∫P dΩ = 4π checked with scipy.integrate.quad.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from renderer.phase import halley_marcus, halley_marcus_table, henyey_greenstein, phase_function
from renderer.scene import PhaseFunctionSpec


@pytest.mark.parametrize(
    ("deg", "phi"),
    [
        (0, 1.000),
        (10, 0.687),
        (30, 0.414),
        (53, 0.338),
        (90, 0.538),
        (120, 1.439),
        (150, 9.80),
        (170, 170.6),
        (180, 1231.0),
    ],
)
def test_halley_marcus_against_published_values(deg: float, phi: float) -> None:
    """Validation Test Description: Φ at the published phase angles equals the published
    value to its last printed digit (relative 2e-3)."""
    assert float(halley_marcus(math.radians(deg))) == pytest.approx(phi, rel=2e-3)


def test_halley_marcus_minimum_near_53_degrees_and_interpolation_is_log_linear() -> None:
    """Validation Test Description: the table's minimum lies at 53° (±1°); halfway between
    two table points Φ is their geometric mean (log-linear interpolation), to 1e-12."""
    deg, phi = halley_marcus_table()
    assert abs(deg[np.argmin(phi)] - 53) <= 1
    mid = float(halley_marcus(math.radians(150.5)))
    assert mid == pytest.approx(math.sqrt(phi[150] * phi[151]), rel=1e-12)


def test_henyey_greenstein_normalisation_against_scipy_quad() -> None:
    """Validation Test Description: the un-normalised HG function integrates to 4π over the
    sphere (scipy quad, 1e-10 relative), our Φ_HG(0) = 1, and g = 0 is isotropic."""
    g = 0.6
    p = lambda th: (1 - g * g) / (1 + g * g - 2 * g * math.cos(th)) ** 1.5  # noqa: E731
    total = quad(lambda th: p(th) * 2 * math.pi * math.sin(th), 0, math.pi, epsabs=0, epsrel=1e-12)[
        0
    ]
    assert total == pytest.approx(4 * math.pi, rel=1e-10)
    assert float(henyey_greenstein(0.0, g)) == pytest.approx(1.0, rel=1e-15)
    alpha = math.radians(70.0)
    assert float(henyey_greenstein(alpha, g)) == pytest.approx(
        p(math.pi - alpha) / p(math.pi), rel=1e-14
    )
    np.testing.assert_allclose(henyey_greenstein(np.linspace(0, math.pi, 7), 0.0), 1.0, rtol=1e-15)


def test_phase_function_dispatch() -> None:
    """Validation Test Description: the scene's spec selects the function."""
    a = np.radians([20.0, 100.0])
    np.testing.assert_array_equal(phase_function(PhaseFunctionSpec(), a), halley_marcus(a))
    hg = PhaseFunctionSpec(kind="henyey-greenstein", g=-0.3)
    np.testing.assert_array_equal(phase_function(hg, a), henyey_greenstein(a, -0.3))
