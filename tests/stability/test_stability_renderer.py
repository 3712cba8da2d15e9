"""Stability suite — renderer in float64: the hard rays of tests/test_coma.py (10⁵ km,
10 km, inside R_max, limb ± 1 m, b → 0, Sun in front/behind) against 40-digit mpmath, and
the nucleus's far-camera and ±1 m limb intersections against mpmath
(tests/test_nucleus.py), run from those modules' own case lists; the float32 variants are
test_stability_float32.py.
"""

from __future__ import annotations

import pytest
from test_coma import _hard_cases
from test_coma import test_hard_case_column_against_mpmath as _column
from test_nucleus import test_ellipsoid_limb_rays_at_plus_minus_one_metre as _limb
from test_nucleus import test_sphere_intersection_against_mpmath_far_camera_and_limb as _far


@pytest.mark.parametrize("case", _hard_cases(), ids=lambda c: c[0])
def test_float64_hard_ray_column_against_mpmath(case) -> None:
    """Validation Test Description: tests/test_coma.py's hard-case check (finite, within its
    float64 tolerance of the mpmath column) on each of its hard rays."""
    _column(case)


def test_nucleus_far_camera_and_limb_against_mpmath() -> None:
    """Validation Test Description: tests/test_nucleus.py's sphere intersection at 10⁵ km
    and at the limb against mpmath."""
    _far()


def test_nucleus_ellipsoid_limb_plus_minus_one_metre() -> None:
    """Validation Test Description: tests/test_nucleus.py's ellipsoid limb rays ±1 m."""
    _limb()
