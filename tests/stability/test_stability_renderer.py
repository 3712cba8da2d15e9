"""Stability suite — renderer in float64 (DESIGN.md §4's hard cases), the single home of
these checks:

- the coma column of each hard ray (tests/coma_hard_cases.py: 10⁵ km, 10 km, limb ± 1 m,
  b → 0, inside R_max, Sun in front/behind, K1/K2 at their ends) against an independent
  40-digit mpmath quadrature (tests/reference_mpmath.py), 1e-9 relative, all finite;
- the nucleus's sphere intersection seen from 10⁵ km and 10 km with rays at the limb ± 1 m,
  and the Halley ellipsoid's limb ± 1 m, against the ray–quadric root at 40 digits (mpmath).

The float32 variants are test_stability_float32.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from coma_hard_cases import R, hard_cases
from reference_mpmath import quadric_first_root_mp as _mp_first_root
from reference_mpmath import ray_column_mp

from renderer.coma import column_moments
from renderer.nucleus import intersect
from renderer.scene import Nucleus

REL_TOL = 1e-9
M = 1e-3  # [km] one metre


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("case", hard_cases(), ids=lambda c: c[0])
def test_hard_case_column_against_mpmath(case) -> None:
    """Validation Test Description: the column ∫ρ/C ds of one ray (I0 + K1 I1 + K2 I2 over
    its segments) equals a 40-digit mpmath quadrature of the density along the ray, to 1e-9
    relative, and is finite (zero exactly where the ray misses the coma)."""
    _, o, d, s_hat, K1, K2, R_max = case
    i0, i1, i2 = column_moments(o, d[None, :], s_hat, R, R_max)
    got = float(i0[0] + K1 * i1[0] + K2 * i2[0])
    ref = ray_column_mp(tuple(o), tuple(d), tuple(s_hat), R, K1, K2, R_max)
    assert math.isfinite(got)
    if ref == 0.0:
        assert got == 0.0
    else:
        assert abs(got - ref) <= REL_TOL * abs(ref)


def test_sphere_intersection_against_mpmath_far_camera_and_limb():
    """Validation Test Description: a sphere (R = 2 km) seen from 10⁵ km and from 10 km;
    rays aimed at impact parameters R − 1 m, R + 1 m, 0 and random ones. Reference: the
    ray–sphere quadratic solved at 40 digits with mpmath. Hit vs miss must agree exactly
    (R ± 1 m included) and the hit distance to 1e-12 relative (the issue asks 1e-9); the
    hit point lies on the sphere to 1e-9 km and the normal is the radial unit vector."""
    radius = 2.0
    nucleus = Nucleus(shape="sphere", radius_km=radius)
    rng = np.random.default_rng(7)
    for range_km in (1e5, 10.0):
        o = range_km * _unit([0.3, -0.5, 0.8])
        side = _unit(np.cross(o, [0.0, 0.0, 1.0]))
        up = _unit(np.cross(o, side))
        # Rays with impact parameter exactly b: d = cos γ (−ô) + sin γ ê, sin γ = b / |o|.
        rays = []
        for b, e in ((radius - M, side), (radius + M, side), (radius - M, up),
                     (radius + M, up), (0.0, up)):
            sin_g = b / range_km
            rays.append(-math.sqrt(1 - sin_g**2) * _unit(o) + sin_g * e)
        targets = (rng.uniform(-1.5 * radius, 1.5 * radius, (40, 1)) * side
                   + rng.uniform(-1.5 * radius, 1.5 * radius, (40, 1)) * up)
        d = np.array(rays + [_unit(t - o) for t in targets])
        s, normal = intersect(nucleus, o, d)
        ref = np.array([_mp_first_root(o, di, (radius,) * 3) for di in d])
        np.testing.assert_array_equal(np.isfinite(s), np.isfinite(ref))
        assert np.isfinite(s[[0, 2, 4]]).all() and not np.isfinite(s[[1, 3]]).any()
        hit = np.isfinite(ref)
        np.testing.assert_allclose(s[hit], ref[hit], rtol=1e-12, atol=0)
        points = o + s[hit, None] * d[hit]
        np.testing.assert_allclose(np.linalg.norm(points, axis=1), radius, atol=1e-9)
        np.testing.assert_allclose(normal[hit], points / radius, atol=1e-9)
        assert (normal[~hit] == 0).all()




def test_ellipsoid_limb_rays_at_plus_minus_one_metre():
    """Validation Test Description: Halley ellipsoid (8, 4, 4) km viewed along −z from 10⁵ km:
    its limb is the ellipse x²/64 + y²/16 = 1. Rays parallel to the view axis aimed 1 m
    inside/outside the limb at several position angles must hit/miss (reference: the
    ellipse equation; tolerance: exact classification), and the hits lie on the surface to
    1e-9 in Σ p_i²/a_i²."""
    nucleus = Nucleus(shape="ellipsoid", semi_axes_km=(8.0, 4.0, 4.0))
    a = np.array([8.0, 4.0, 4.0])
    for t in np.linspace(0.0, 2 * math.pi, 13):
        limb = np.array([8.0 * math.cos(t), 4.0 * math.sin(t), 0.0])
        outward = _unit([math.cos(t) / 8.0, math.sin(t) / 4.0, 0.0])  # limb-ellipse normal
        for offset, should_hit in ((-M, True), (M, False)):
            o = limb + offset * outward + np.array([0.0, 0.0, 1e5])
            s, _ = intersect(nucleus, o, np.array([[0.0, 0.0, -1.0]]))
            assert np.isfinite(s[0]) == should_hit, (t, offset)
            if should_hit:
                p = o + s[0] * np.array([0.0, 0.0, -1.0])
                assert np.sum((p / a) ** 2) == pytest.approx(1.0, abs=1e-9)
