"""Validates renderer.coma (with renderer.ray_segments): the coma's column and I/F per ray.

References:
- whole rays against an independent 40-digit mpmath quadrature (tests/reference_mpmath.py)
  over the hard cases of DESIGN.md §4 — camera at 10⁵ km and 10 km, limb ± 1 m, b → 0 with
  the nucleus removed, camera inside R_max, Sun in front of and behind the camera, K1/K2 at
  the ends of their range — to 1e-9 relative, all finite;
- the shadow segment against scipy.integrate.quad of the density times a shadow indicator;
- Afρ (A'Hearn et al. 1984): for K1 = K2 = 0 the rendered coma's mean I/F inside an
  aperture of radius ρ is Afρ/(4ρ), and I/F·ρ is constant, within 1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_mpmath import ray_column_mp
from reference_quadrature import quad_split

from renderer.coma import CameraInsideNucleusError, column_moments, coma_i_over_f
from renderer.coma_model import afrho_cm, default_bins
from renderer.scene import CameraIntrinsics, CameraPose, Coma, PhaseFunctionSpec, Sun

R = 2.0  # nucleus radius [km]
REL_TOL = 1e-9


def _unit(v: tuple[float, ...]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _ray_towards_offset(o: np.ndarray, offset_km: float, axis: np.ndarray) -> np.ndarray:
    """Unit ray from o aimed at a point ``offset_km`` from the nucleus centre along ``axis``."""
    return _unit(tuple(offset_km * axis - o))


def _hard_cases() -> list[
    tuple[str, np.ndarray, np.ndarray, np.ndarray, float, float, float | None]
]:
    y = np.array([0.0, 1.0, 0.0])
    o_far = np.array([1e5, 0.0, 0.0])
    o_near = np.array([6.0, 8.0, 0.0])  # 10 km from the centre
    sun_side = _unit((0.3, 0.9, 0.3))
    cases = [
        (
            "far, b = 1000 km",
            o_far,
            _ray_towards_offset(o_far, 1000.0, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "far, limb + 1 m",
            o_far,
            _ray_towards_offset(o_far, R + 1e-3, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "far, limb − 1 m",
            o_far,
            _ray_towards_offset(o_far, R - 1e-3, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        ("far, b → 0 hits", o_far, _ray_towards_offset(o_far, 1e-9, y), sun_side, 0.5, 0.2, None),
        ("far, centre", o_far, _unit((-1.0, 0.0, 0.0)), sun_side, 0.5, 0.2, None),
        ("10 km, at nucleus", o_near, _unit(tuple(-o_near)), sun_side, 0.5, 0.2, None),
        ("10 km, away", o_near, _unit(tuple(o_near)), sun_side, 0.5, 0.2, None),
        ("10 km, sideways", o_near, _unit((0.8, -0.6, 0.0)), sun_side, 0.5, 0.2, None),
        (
            "10 km, limb + 1 m",
            o_near,
            _ray_towards_offset(o_near, R + 1e-3, _unit((0.8, -0.6, 0.0))),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "inside R_max",
            np.array([500.0, 0.0, 0.0]),
            _unit((-1.0, 0.3, 0.1)),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
        (
            "inside R_max, outwards",
            np.array([500.0, 0.0, 0.0]),
            _unit((1.0, 0.3, 0.1)),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
        (
            "outside R_max",
            np.array([3000.0, 0.0, 0.0]),
            _ray_towards_offset(np.array([3000.0, 0, 0]), 50.0, y),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
    ]
    o_sun = np.array([0.0, -1e3, 50.0])
    cases += [
        ("Sun in front", o_sun, _unit((0.0, 1.0, 0.0)), _unit((0.0, 1.0, 0.0)), 0.5, 0.2, None),
        ("Sun behind", o_sun, _unit((0.0, 1.0, 0.0)), _unit((0.0, -1.0, 0.0)), 0.5, 0.2, None),
    ]
    o_mid = np.array([3e3, 1e3, -500.0])
    d_mid = _ray_towards_offset(o_mid, 40.0, _unit((0.0, 1.0, 1.0)))
    for K1, K2 in [(-1.0, 0.0), (1.0, 0.0), (-2.0, 1.0), (2.0, 1.0), (0.0, -1.0), (0.0, 1.0)]:
        cases.append((f"K1={K1}, K2={K2}", o_mid, d_mid, sun_side, K1, K2, None))
    return cases


@pytest.mark.parametrize("case", _hard_cases(), ids=lambda c: c[0])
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


def test_shadow_segment_against_quad_with_indicator() -> None:
    """Validation Test Description: with the shadow switched on, the column along rays that
    cross the shadow cylinder behind the nucleus equals scipy.integrate.quad of the density
    times the indicator [outside the cylinder of radius R, or sunward of the nucleus], split
    at the cylinder crossings (found by brentq on a sampled sign change), to 1e-9 relative;
    a ray that misses the shadow is unchanged by the switch."""
    from scipy.optimize import brentq

    s_hat = _unit((1.0, 0.0, 0.0))
    o = np.array([-200.0, -300.0, 0.5])
    targets = [(-50.0, 0.0, 0.0), (-10.0, 1.5, 0.3), (-100.0, 0.0, 1.9), (60.0, 0.0, 0.0)]
    crossed = 0
    for tx in targets:
        d = _unit(tuple(np.asarray(tx) - o))
        t0 = float(o @ d)
        qv = o - t0 * d
        b = float(np.linalg.norm(qv))
        assert b > R  # these rays miss the nucleus: only the shadow cuts them
        lit = column_moments(o, d[None, :], s_hat, R, shadow=False)[0][0]
        shad = column_moments(o, d[None, :], s_hat, R, shadow=True)[0][0]

        def gap(x: float, qv=qv, d=d) -> float:
            return _signed_gap(qv + x * d, s_hat)

        xs = np.linspace(t0, 1e3, 20001)
        signs = np.sign([gap(x) for x in xs])
        idx = np.flatnonzero(np.diff(signs))
        roots = [brentq(gap, xs[i], xs[i + 1], xtol=1e-15, rtol=1e-15) for i in idx]
        pieces = [t0, *roots, math.inf]
        ref = 0.0
        for lo, hi in zip(pieces[:-1], pieces[1:], strict=True):
            probe = 0.5 * (lo + hi) if math.isfinite(hi) else lo + 1.0
            if gap(probe) > 0:
                ref += quad_split(
                    lambda x, qv=qv, d=d: 1.0 / float((qv + x * d) @ (qv + x * d)), lo, hi, b
                )
        if roots:
            crossed += 1
            assert shad < lit
        else:
            assert shad == lit
        assert abs(shad - ref) <= 1e-9 * ref
    assert crossed >= 3


def _signed_gap(p: np.ndarray, s_hat: np.ndarray) -> float:
    """Signed distance-like function that changes sign on the shadow cylinder's wall."""
    along = float(p @ s_hat)
    perp2 = float(p @ p) - along * along
    if along >= 0:
        return 1.0
    return perp2 - R * R


def test_afrho_aperture_mean_and_one_over_rho_profile() -> None:
    """Validation Test Description: an isotropic (K1 = K2 = 0, isotropic phase) coma of
    A(0)fρ = 1000 cm imaged from 10⁵ km by a 1024² NAVCAM: the mean I/F of the pixels within
    ρ = 150 px of the nucleus equals Afρ/(4ρ) and the I/F of pixels at ρ from 5 to 150 px
    times ρ equals Afρ/8, both within 1 % (A'Hearn et al. 1984's definition; the residual is
    perspective, ≈ ρ/(πΔ) ≤ 0.4 %)."""
    bins = default_bins(1000.0, K1=0.0, K2=0.0)
    coma = Coma(bins=bins, phase=PhaseFunctionSpec(kind="henyey-greenstein", g=0.0))
    afrho_km = afrho_cm(coma) / 1e5
    cam = CameraIntrinsics()
    delta_km = 1e5
    pose = CameraPose.looking_at((delta_km, 0.0, 0.0))
    sun = Sun(s_hat_N=(0.0, 1.0, 0.0))
    d_C = cam.ray_directions_C().reshape(-1, 3)
    d_N = d_C @ pose.dcm_CN
    i_f = coma_i_over_f(coma, sun, pose.r_C, d_N, R_inner_km=0.05).reshape(
        cam.height_px, cam.width_px
    )
    cx, cy = cam.principal_point_px
    yy, xx = np.mgrid[0 : cam.height_px, 0 : cam.width_px]
    rho_px = np.hypot(xx - cx, yy - cy)
    rho_km = delta_km * np.tan(rho_px * cam.ifov_rad)
    ap_px = 150.0
    ap_km = delta_km * math.tan(ap_px * cam.ifov_rad)
    mean_if = float(i_f[rho_px <= ap_px].mean())
    assert mean_if == pytest.approx(afrho_km / (4 * ap_km), rel=0.01)
    ring = (rho_px >= 5) & (rho_px <= 150)
    np.testing.assert_allclose(i_f[ring] * rho_km[ring], afrho_km / 8, rtol=0.01)


def test_camera_inside_nucleus_is_refused() -> None:
    """Validation Test Description: a camera inside the nucleus's inner sphere raises
    CameraInsideNucleusError naming the distance and the radius."""
    with pytest.raises(CameraInsideNucleusError, match=r"camera at 1\.5 km .* radius 2 km"):
        column_moments(
            np.array([1.5, 0.0, 0.0]), np.array([[1.0, 0.0, 0.0]]), np.array([1.0, 0, 0]), R
        )
