"""Tests of the resolved-grains effect (renderer/grains.py)."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from scipy.integrate import tplquad

from gnc.dust import GrainBin, coma_density_km3
from renderer.coma_model import default_bins
from renderer.grains import (
    GrainConfig,
    GrainSample,
    expected_grains_in_frame,
    expected_grains_per_bin,
    grain_peak_radiance,
    grain_streaks,
    render_grains,
    sample_grains,
)
from renderer.phase import halley_marcus
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, Effects, Scene, Sun

E_SUN = 3.63e-11 * 10 ** (0.4 * 26.76)  # [W m⁻² nm⁻¹] at 1 au: V_sun = −26.76 (Willmer 2018)
NOISE = 3e-7
V_KM_S = 70.0


def _scene(range_km: float = 300.0) -> Scene:
    """Camera at closest approach looking perpendicular to the velocity (+x), active comet
    with a 10 cm bin (the grains that streak visibly at fly-by speed)."""
    bins = default_bins(1e4, radii_um=(1.0, 10.0, 100.0, 1e3, 1e4, 1e5))
    pose = CameraPose.looking_at((0.0, -range_km, 0.0), (0.0, -range_km, 1.0),
                                 v_CN_N_km_s=(V_KM_S, 0.0, 0.0))
    return Scene(pose=pose, camera=NAVCAM.with_size(256, 256),
                 sun=Sun(s_hat_N=(0.0, 0.6, 0.8)),
                 comet=Comet(coma=Coma(bins=bins)), effects=Effects(stars=False, grains=True))


def _reference_integrals(scene: Scene, cfg: GrainConfig) -> tuple[float, float]:
    """Independent view-pyramid integrals ∫ρ s² and ∫ρ s³ (scipy tplquad, gnc.dust density,
    the resolved range written out from the brightness formula)."""
    cam = scene.camera
    cx, cy = cam.principal_point_px
    fx = cam.fx_px
    dcm = scene.pose.dcm_CN
    o = scene.pose.r_C
    v = np.array(scene.pose.v_CN_N_km_s)
    ifov = cam.ifov_rad
    omega = ifov * ifov
    n_tot = s_tot = 0.0
    for b in scene.comet.coma.bins:
        gb = GrainBin(C_km_inv=b.C_km_inv, K1=b.K1, K2=b.K2, mass_kg=b.mass_kg,
                      radius_um=b.radius_um)
        sigma_km2 = math.pi * (b.radius_um * 1e-9) ** 2

        def s_max(x: float, y: float, b=b, sigma_km2=sigma_km2) -> float:
            u = dcm.T @ (np.array([x, y, 1.0]) / math.sqrt(1 + x * x + y * y))
            alpha = math.acos(float(np.clip(-u @ scene.sun.s_hat, -1, 1)))
            a = E_SUN * float(halley_marcus(alpha)) * b.albedo * sigma_km2 / math.pi
            vp = float(np.linalg.norm(v - (u @ v) * u))
            # brightest pixel = a / (s² Ω max(1, vp t / (s ifov))) = noise, solved for s
            s_static = math.sqrt(a / (omega * cfg.noise_radiance))
            if s_static * ifov >= vp * cfg.exposure_s:
                return min(s_static, 150.0)
            return min(a * ifov / (omega * vp * cfg.exposure_s * cfg.noise_radiance), 150.0)

        def f(s: float, y: float, x: float, power: int, gb=gb) -> float:
            q = 1 + x * x + y * y
            u = dcm.T @ (np.array([x, y, 1.0]) / math.sqrt(q))
            rho = coma_density_km3([gb], o + s * u, scene.sun.s_hat, 2.0)[0]
            return float(rho) * s**power / q**1.5

        if s_max(0.0, 0.0) < 10 * cfg.s_min_km:
            continue
        lims = ((-0.5 - cx) / fx, (cam.width_px - 0.5 - cx) / fx)
        for power in (2, 3):
            val, _ = tplquad(f, lims[0], lims[1], lims[0], lims[1], cfg.s_min_km,
                             lambda x, y: s_max(x, y), args=(power,), epsrel=1e-5)
            if power == 2:
                n_tot += val
            else:
                s_tot += val
    return n_tot, s_tot


@pytest.mark.slow
def test_expected_grains_in_frame_against_view_cone_integral_10k_frames() -> None:
    """Validation Test Description: over 10⁴ seeded frames at 300 km and 70 km/s, the mean
    number of sampled resolved grains must agree with the dust model's integral over the
    view pyramid (scipy tplquad of gnc.dust's density out to the resolved range) within 3 %,
    and so must the mean distance of the sampled grains (∫ρ s³ / ∫ρ s²)."""
    scene = _scene()
    cfg = GrainConfig(exposure_s=0.01, noise_radiance=2 * NOISE)  # ~3 grains per frame
    n_ref, s_ref = _reference_integrals(scene, cfg)
    assert float(np.sum(expected_grains_per_bin(scene, cfg))) == pytest.approx(n_ref, rel=3e-3)
    sample = sample_grains(scene, cfg, np.random.default_rng(11), n_frames=10_000)
    assert len(sample) / 10_000 == pytest.approx(n_ref, rel=0.03)
    assert float(np.mean(sample.s_km)) == pytest.approx(s_ref / n_ref, rel=0.03)
    u_C = (sample.r_N_km - scene.pose.r_C) @ scene.pose.dcm_CN.T
    assert np.all(u_C[:, 2] > 0)
    pix = scene.camera.K @ (u_C / u_C[:, 2:3]).T
    assert np.all((pix[:2] > -0.5) & (pix[:2] < 255.5))


def test_sampling_is_seeded_and_deterministic() -> None:
    """Validation Test Description: two samplings with generators of the same seed must give
    bit-identical grains, and a different seed different ones."""
    scene = _scene()
    cfg = GrainConfig()
    a = sample_grains(scene, cfg, np.random.default_rng(5), n_frames=50)
    b = sample_grains(scene, cfg, np.random.default_rng(5), n_frames=50)
    c = sample_grains(scene, cfg, np.random.default_rng(6), n_frames=50)
    np.testing.assert_array_equal(a.r_N_km, b.r_N_km)
    assert a.r_N_km.shape != c.r_N_km.shape or not np.array_equal(a.r_N_km, c.r_N_km)


def _one_grain(scene: Scene, offset_C_km: tuple[float, float, float], bin_index: int):
    r = scene.pose.r_C + scene.pose.dcm_CN.T @ np.asarray(offset_C_km)
    return GrainSample(np.zeros(1, dtype=np.int64), np.array([bin_index]), r[None],
                       np.array([np.linalg.norm(offset_C_km)]))


def test_streak_geometry_and_flux_against_cv2_and_the_brightness_formula() -> None:
    """Validation Test Description: a 10 cm grain 2 km ahead, crossing the field at 70 km/s
    during 0.5 ms, must draw a streak whose end points equal cv2.projectPoints of the grain's
    camera-relative positions at ∓t/2 within 1e-9 px, whose summed image radiance × Ω equals
    E☉ Φ(α) p σ / (π s²) (the coma's I/F for a one-grain column) within 1 %, and whose
    brightest pixel is at most (and within a factor 0.3 of) irradiance / (Ω · streak length),
    the peak the resolved range assumes."""
    scene = _scene()
    cfg = GrainConfig(exposure_s=5e-4)
    g = _one_grain(scene, (0.0, 0.0, 2.0), 5)
    st = grain_streaks(scene, g, cfg)
    v_C = scene.pose.dcm_CN @ np.array(scene.pose.v_CN_N_km_s)
    rel = np.array([[0.0, 0.0, 2.0]]) + np.array([[0.5], [-0.5]]) * cfg.exposure_s * v_C
    pts, _ = cv2.projectPoints(rel.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), scene.camera.K,
                               np.zeros(5))
    pts = pts.reshape(-1, 2)
    np.testing.assert_allclose([st.x0_px[0], st.y0_px[0]], pts[0], atol=1e-9)
    np.testing.assert_allclose([st.x1_px[0], st.y1_px[0]], pts[1], atol=1e-9)
    b = scene.comet.coma.bins[5]
    u = scene.pose.dcm_CN.T @ np.array([0.0, 0.0, 1.0])
    alpha = math.acos(float(-u @ scene.sun.s_hat))
    irr = E_SUN * float(halley_marcus(alpha)) * b.albedo * b.cross_section_km2 / (math.pi * 4.0)
    img = np.zeros((256, 256))
    render_grains(scene, st, img)
    omega = scene.camera.ifov_rad**2
    assert img.sum() * omega == pytest.approx(irr, rel=0.01)
    length = float(np.hypot(*(pts[1] - pts[0])))
    assert 20 < length < 200
    line_density = irr / (omega * length)  # the resolved-range criterion's peak
    assert 0.3 * line_density < img.max() <= 1.01 * line_density


def test_planner_functions_switch_grains_on_only_at_close_range() -> None:
    """Validation Test Description: expected_grains_in_frame must be ≥ 0.1 at 300 km and
    < 1e-3 at 10⁵ km for the same comet; grain_peak_radiance(p) must be the level L at
    which the expected number of grains brighter than L is −ln(1 − p) (within 1 %), and
    it must be above the pixel noise at 300 km and below it at 10⁵ km."""
    near, far = _scene(300.0), _scene(1e5)
    assert expected_grains_in_frame(near, 0.01, NOISE) >= 0.1
    assert expected_grains_in_frame(far, 0.01, NOISE) < 1e-3
    level = grain_peak_radiance(near, 0.01, NOISE, p_exceed=0.05)
    assert expected_grains_in_frame(near, 0.01, level) == pytest.approx(-math.log(0.95),
                                                                         rel=0.01)
    assert level > NOISE > grain_peak_radiance(far, 0.01, NOISE)


def test_reference_render_draws_grains_only_when_switched_on() -> None:
    """Validation Test Description: renderer.reference.render with the grains switch on must
    add exactly the streaks' radiance (the rendered image minus the grains-off image equals
    render_grains of the returned streaks, to 1e-12 relative), and with it off return
    grains None."""
    from renderer import reference

    scene = _scene()
    cfg = GrainConfig(seed=4)
    on = reference.render(scene, grain_config=cfg)
    off = reference.render(dataclasses.replace(scene, effects=Effects(stars=False)))
    assert off.grains is None and on.grains is not None
    expect = np.zeros_like(on.radiance)
    render_grains(scene, on.grains, expect)
    np.testing.assert_allclose(on.radiance - off.radiance, expect, rtol=1e-12,
                               atol=1e-12 * max(float(expect.max()), 1e-30))
