"""Validates renderer.coma (with renderer.ray_segments): the coma's column and I/F per ray.

References (the hard rays of DESIGN.md §4 — 10⁵ km, 10 km, limb ± 1 m, b → 0, inside
R_max, Sun in front/behind, K1/K2 at their ends — against 40-digit mpmath are the stability
suite's, tests/stability/test_stability_renderer.py, and run once there):
- the shadow segment against scipy.integrate.quad of the density times a shadow indicator;
- Afρ (A'Hearn et al. 1984): for K1 = K2 = 0 the rendered coma's mean I/F inside an
  aperture of radius ρ is Afρ/(4ρ), and I/F·ρ is constant, within 1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_quadrature import quad_split

from renderer.coma import CameraInsideNucleusError, column_moments, coma_i_over_f
from renderer.coma_model import afrho_cm, default_bins
from renderer.scene import CameraIntrinsics, CameraPose, Coma, PhaseFunctionSpec, Sun

R = 2.0  # nucleus radius [km]


def _unit(v: tuple[float, ...]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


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
