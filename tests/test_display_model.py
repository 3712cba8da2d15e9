"""Tests of the display model's geometry and response."""

import numpy as np
import pytest

from harness.display.model import DisplayError, DisplayModel
from renderer.scene import NAVCAM


def test_response_against_gamma_formula_and_lut() -> None:
    """Validation Test Description: emitted radiance must equal L_b + (L_max − L_b)(d/d_max)^γ
    to 1e-15 relative for a 10-bit panel, and equal the LUT entries where a LUT is given."""
    m = DisplayModel(bit_depth=10, gamma=2.4, max_radiance=2.0, black_radiance=1e-4)
    d = np.arange(1024)
    np.testing.assert_allclose(
        m.emitted_radiance(d), 1e-4 + (2.0 - 1e-4) * (d / 1023) ** 2.4, rtol=1e-15
    )
    lut = tuple(np.linspace(0, 1, 256) ** 3)
    m8 = DisplayModel(lut=lut, max_radiance=1.0, black_radiance=0.0)
    np.testing.assert_allclose(m8.emitted_radiance(np.arange(256)), lut, rtol=1e-15)


def test_field_angle_against_collimator_formula() -> None:
    """Validation Test Description: the default display pixel must subtend one NAVCAM pixel
    (17.6″) within 0.5 %, and field angles equal atan((u − c)·p/f) exactly."""
    m = DisplayModel()
    assert m.ifov_rad == pytest.approx(NAVCAM.ifov_rad, rel=5e-3)
    ax, ay = m.field_angles_rad(np.array([0.0, 1023.0]), np.array([511.5, 0.0]))
    np.testing.assert_allclose(ax, np.arctan(np.array([-511.5, 511.5]) * 6.3 / 73.9e3), rtol=1e-15)
    assert ay[0] == 0.0


def test_bad_configuration_and_drive_are_clear_errors() -> None:
    """Validation Test Description: a decreasing LUT, a 9-bit depth, black ≥ max, and drive
    levels above d_max must each raise DisplayError saying what was expected."""
    with pytest.raises(DisplayError, match="non-decreasing"):
        DisplayModel(lut=tuple(np.r_[np.linspace(0, 1, 255), 0.5]))
    with pytest.raises(DisplayError, match="8, 10 or 12; got 9"):
        DisplayModel(bit_depth=9)  # type: ignore[arg-type]
    with pytest.raises(DisplayError, match="black_radiance < max_radiance"):
        DisplayModel(black_radiance=2.0, max_radiance=1.0)
    with pytest.raises(DisplayError, match=r"integers in 0..255; got dtype uint16, range 0..300"):
        DisplayModel().emitted_radiance(np.array([0, 300], dtype=np.uint16))
