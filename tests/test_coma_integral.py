"""Validates renderer.coma_integral: the closed-form column integrals I0, I1, I2.

Reference: scipy.integrate.quad of the EDCM integrand, split at the closest approach and
at ±b·10ᵏ (tests/reference_quadrature.py). The closed form must agree to 1e-9 relative on
the total C·(I0 + K1 I1 + K2 I2) over ≥ 1000 hypothesis-generated geometries, including
grazing, far and b → 0 segments, and return only finite numbers.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_quadrature import quad_split

from renderer.coma_integral import atan_over_z, column_integrals
from renderer.scene import min_angular_factor

REL_TOL = 1e-9


def _integrand(b: float, gamma: float, delta: float, K1: float, K2: float):
    def f(x: float) -> float:
        r = math.hypot(x, b)
        c = (b * gamma + x * delta) / r
        return (1.0 + K1 * c + K2 * c * c) / (r * r)

    return f


@st.composite
def segments(draw: st.DrawFn) -> tuple[float, ...]:
    b = 10.0 ** draw(st.floats(-4, 5))
    x_a = draw(st.floats(-1, 1)) * 10.0 ** draw(st.floats(-3, 5))
    if draw(st.booleans()):
        x_b = math.inf
    else:
        x_b = x_a + 10.0 ** draw(st.floats(-3, 5.3))
    if x_a < 0 < x_b and b < 1e-2:
        b = 1e-2  # a segment through the centre needs b > 0 (the nucleus cuts it)
    gamma = draw(st.floats(-1, 1))
    delta = draw(st.floats(-1, 1)) * math.sqrt(1 - gamma * gamma)  # q̂ ⟂ d: γ² + δ² ≤ 1
    K1 = draw(st.floats(-1, 1))
    K2 = draw(st.floats(0, 1))
    if min_angular_factor(K1, K2) < 0:
        K2 = 0.0
        K1 = max(-1.0, min(1.0, K1))
    return b, x_a, x_b, gamma, delta, K1, K2


@settings(max_examples=1200)
@given(segments())
def test_column_integrals_against_scipy_quad(seg: tuple[float, ...]) -> None:
    """Validation Test Description: the closed form C·(I0 + K1 I1 + K2 I2) of one segment
    equals scipy.integrate.quad of the density along it to 1e-9 relative, for 1200
    hypothesis-drawn geometries (b from 0.1 m to 10⁵ km, segments from 1 m to 2·10⁵ km,
    open-ended segments, any Sun direction, K1 ∈ [−1, 1], K2 ∈ [0, 1])."""
    b, x_a, x_b, gamma, delta, K1, K2 = seg
    i0, i1, i2 = column_integrals(b, x_a, x_b, gamma, delta)
    got = float(i0 + K1 * i1 + K2 * i2)
    ref = quad_split(_integrand(b, gamma, delta, K1, K2), x_a, x_b, b)
    assert math.isfinite(got)
    assert abs(got - ref) <= REL_TOL * abs(ref)


def test_each_moment_against_scipy_quad_on_a_grazing_far_ray() -> None:
    """Validation Test Description: I0, I1 and I2 separately against quad for a ray from
    10⁵ km passing 1 m from the centre of a nucleus-free coma, segment ending 10 km short
    of the closest approach (the b → 0 regime where the textbook antiderivatives divide
    1e-16-level differences by b³ = 1e-9 km³). Tolerance 1e-9 relative."""
    b, x_a, x_b, gamma, delta = 1e-3, -1e5, -10.0, 0.6, -0.5
    i0, i1, i2 = column_integrals(b, x_a, x_b, gamma, delta)

    def moment(k: int):
        def f(x: float) -> float:
            r = math.hypot(x, b)
            return ((b * gamma + x * delta) / r) ** k / (r * r)

        return f

    for k, got in enumerate((i0, i1, i2)):
        ref = quad_split(moment(k), x_a, x_b, b)
        assert abs(float(got) - ref) <= REL_TOL * abs(ref), k


def test_b_exactly_zero_gives_the_limit() -> None:
    """Validation Test Description: b = 0 (a ray through the centre, nucleus removed, so
    the segment stays on one side) gives the analytic limits I0 = 1/x_a − 1/x_b,
    I1 = δ·(1/x_a − 1/x_b)·sign, I2 = δ²(1/x_a − 1/x_b), to 1e-14 relative."""
    x_a, x_b, delta = 2.0, 1e4, 0.3
    i0, i1, i2 = column_integrals(0.0, x_a, x_b, 0.0, delta)
    expected = 1 / x_a - 1 / x_b
    np.testing.assert_allclose(
        [i0, i1, i2], [expected, delta * expected, delta**2 * expected], rtol=1e-14
    )


def test_empty_and_reversed_segments_are_zero() -> None:
    """Validation Test Description: a segment with x_b ≤ x_a contributes exactly zero and
    raises no floating-point warning."""
    with np.errstate(all="raise"):
        out = column_integrals([1.0, 1.0], [5.0, 5.0], [5.0, 1.0], [0.2, 0.2], [0.1, 0.1])
    for arr in out:
        np.testing.assert_array_equal(arr, 0.0)


def test_atan_over_z_is_continuous_at_the_series_switch() -> None:
    """Validation Test Description: atan(z)/z from the series and from numpy agree to
    1e-15 around the switch point z = 1e-4."""
    z = np.array([0.99e-4, 1.01e-4])
    np.testing.assert_allclose(atan_over_z(z), np.arctan(z) / z, rtol=1e-15)
    assert atan_over_z(0.0) == 1.0
