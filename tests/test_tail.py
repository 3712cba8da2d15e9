"""Tests of the Finson–Probstein dust tail layer (renderer/tail.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.ndimage import map_coordinates

from renderer.coma import coma_radiance
from renderer.coma_model import default_bins
from renderer.phase import phase_function
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import CameraPose, Coma, Comet, Effects, Scene, Sun
from renderer.tail import (
    GM_SUN_KM3_S2,
    TailCache,
    TailConfig,
    _thick_shell_column,
    beta_rp,
    field_within_join_radius,
    fp_positions,
    join_radius_km,
    nucleus_state,
    tail_map,
    tail_peak_radiance,
    tail_radiance,
)

DAY_S = 86400.0


def _scene(range_km: float, K1: float = 0.5, K2: float = 0.2, px: int = 128) -> Scene:
    from renderer.scene import NAVCAM

    pose = CameraPose.looking_at((0.0, -range_km, 0.0))
    return Scene(
        pose=pose,
        camera=NAVCAM.with_size(px, px),
        sun=Sun(s_hat_N=(1.0, 0.0, 0.0), r_h_au=1.0),
        comet=Comet(coma=Coma(bins=default_bins(K1=K1, K2=K2))),
        effects=Effects(stars=False, tail=True),
    )


def _two_body(mu: float):
    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        r = y[:3]
        return np.concatenate([y[3:], -mu * r / np.linalg.norm(r) ** 3])

    return rhs


@pytest.mark.parametrize("beta", [0.02, 0.2, 0.57])
@pytest.mark.parametrize("tau_days", [1.0, 5.0, 10.0])
def test_syndyne_positions_against_solve_ivp(beta: float, tau_days: float) -> None:
    """Validation Test Description: the Finson–Probstein position of a grain of β released
    τ ago (universal-variable Kepler flow) must agree with a direct scipy solve_ivp (DOP853,
    rtol 1e-13) integration of the heliocentric motion — the nucleus integrated back τ under
    μ☉, the grain forward τ under μ☉(1 − β) from the nucleus's state — within 0.5 % of the
    grain's distance from the nucleus."""
    scene = _scene(1e5)
    cfg = TailConfig(eccentricity=0.9, perihelion_au=0.8)
    state = nucleus_state(scene, cfg)
    tau = tau_days * DAY_S
    y0 = np.concatenate([state.r_N_km, state.v_N_km_s])
    back = solve_ivp(_two_body(GM_SUN_KM3_S2), (0.0, -tau), y0, method="DOP853",
                     rtol=1e-13, atol=1e-6)
    grain = solve_ivp(_two_body(GM_SUN_KM3_S2 * (1 - beta)), (0.0, tau), back.y[:, -1],
                      method="DOP853", rtol=1e-13, atol=1e-6)
    truth = grain.y[:3, -1] - state.r_N_km
    model = fp_positions(state, beta, tau)
    assert np.linalg.norm(model - truth) <= 5e-3 * np.linalg.norm(truth)


def test_beta_rp_against_burns_lamy_soter() -> None:
    """Validation Test Description: β_rp for a 1 µm, 1000 kg m⁻³ grain with Q_pr = 1 must be
    5.7e-4 / (ρ s) = 0.57 (Burns, Lamy & Soter 1979) within 1 %, and scale as 1/(ρ s)."""
    assert float(beta_rp(1.0, 1000.0)) == pytest.approx(0.57, rel=0.01)
    assert float(beta_rp(10.0, 2000.0)) == pytest.approx(float(beta_rp(1.0, 1000.0)) / 20)


@pytest.mark.parametrize("rho_km", [10.0, 150.0, 900.0, 1500.0])
def test_thick_shell_column_against_quadrature(rho_km: float) -> None:
    """Validation Test Description: the closed-form column of a shell spread uniformly in
    radius over [200, 1000] km must equal scipy quad of the thin-shell projected density
    1/(2π R √(R² − ρ²)) over R (algebraic end-point weight) within 1e-8 relative."""
    r_in, r_out = 200.0, 1000.0
    lo = max(r_in, rho_km)
    if lo >= r_out:
        ref = 0.0
    elif lo == rho_km:  # the 1/√(R − ρ) end point as quad's algebraic weight
        ref = quad(lambda R: 1.0 / (2 * math.pi * R * math.sqrt(R + rho_km)), lo, r_out,
                   weight="alg", wvar=(-0.5, 0.0))[0]
    else:
        ref = quad(lambda R: 1.0 / (2 * math.pi * R * math.sqrt(R * R - rho_km**2)), lo,
                   r_out)[0]
    ref /= r_out - r_in
    got = float(_thick_shell_column(np.array(rho_km), r_in, r_out))
    assert got == pytest.approx(ref, rel=1e-8, abs=1e-300)


def _ring(scene: Scene, tmap, rho_km: float, n: int = 36):
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = rho_km * (np.cos(ang)[:, None] * tmap.e1_N + np.sin(ang)[:, None] * tmap.e2_N)
    d = p - scene.pose.r_C
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    coma = coma_radiance(scene.comet.coma, scene.sun, scene.pose.r_C, d, 2.0)
    uvw = scene.camera.K @ (scene.pose.dcm_CN @ d.T)
    g = tmap.homography_grid_from_px(scene) @ np.vstack([uvw[:2] / uvw[2], np.ones(n)])
    col = map_coordinates(tmap.column.astype(float), [g[1] / g[2], g[0] / g[2]], order=1)
    alpha = np.arccos(np.clip(-(d @ scene.sun.s_hat), -1, 1))
    tail = solar_irradiance_W_m2_nm(1.0) / math.pi * phase_function(scene.comet.coma.phase,
                                                                     alpha) * col
    return coma, tail


@pytest.mark.parametrize("range_km", [1e5, 1e6])
@pytest.mark.parametrize(("K1", "K2"), [(0.0, 0.0), (0.5, 0.2)])
def test_seam_with_the_coma_is_continuous_within_5_percent(range_km, K1, K2) -> None:
    """Validation Test Description: around the join ring ρ_J (36 azimuths, just outside by
    one grid cell) the composite coma + tail must differ from the coma's closed-form 1/r²
    radiance alone (the inner solution, renderer.coma) by < 5 %, at 10⁵ and 10⁶ km, for an
    isotropic and an asymmetric coma; inside the ring the tail layer must be exactly 0."""
    scene = _scene(range_km, K1, K2)
    tmap = tail_map(scene, TailConfig(grid_px=128))
    coma, tail = _ring(scene, tmap, tmap.join_radius_km + tmap.cell_km)
    assert np.max(np.abs(tail / coma)) < 0.05
    lay = tail_radiance(scene, tmap)
    cam = scene.camera
    H = tmap.homography_grid_from_px(scene)
    u, v = np.meshgrid(np.arange(cam.width_px), np.arange(cam.height_px))
    g = H @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    xi = (g[:2] / g[2] + 0.5) * tmap.cell_km - tmap.half_width_km
    inside = (np.hypot(*xi) < tmap.join_radius_km).reshape(u.shape)
    assert inside.any() and np.all(lay[inside] == 0.0)


def test_tail_points_anti_sunward_and_grows_outward() -> None:
    """Validation Test Description: at 10⁶ km with the Sun in the image plane, the tail
    layer's positive excess must lie on the anti-solar side (its column-weighted mean along
    the projected anti-solar axis e1 > 0.2 of the grid half-width), and its relative size
    at 5 ρ_J must exceed that at the seam (radiation pressure acts with distance)."""
    scene = _scene(1e6)
    tmap = tail_map(scene, TailConfig(grid_px=128))
    col = tmap.column.astype(float)
    axis = -tmap.half_width_km + (np.arange(col.shape[0]) + 0.5) * tmap.cell_km
    pos = np.clip(col, 0, None)
    mean_e1 = float(np.sum(pos * axis[None, :]) / np.sum(pos))
    assert mean_e1 > 0.2 * tmap.half_width_km
    c0, t0 = _ring(scene, tmap, tmap.join_radius_km + tmap.cell_km)
    c5, t5 = _ring(scene, tmap, 5 * tmap.join_radius_km)
    assert np.max(np.abs(t5 / c5)) > np.max(np.abs(t0 / c0))


def test_homography_against_ray_plane_intersection() -> None:
    """Validation Test Description: for a camera turned 1° off the nucleus, the homography's
    grid coordinates of 50 random pixels must equal the direct intersection of each pixel
    ray (K⁻¹, dcm_CN) with the map's plane, expressed on its axes, within 1e-9 cells."""
    scene = _scene(1e5)
    tmap = tail_map(scene, TailConfig(grid_px=32))
    q = (CameraPose.looking_at((0.0, -1e5, 0.0), (1745.0, 0.0, 300.0))).q_CN
    turned = dataclasses.replace(scene, pose=dataclasses.replace(scene.pose, q_CN=q))
    rng = np.random.default_rng(3)
    uv = rng.uniform(0, 127, (50, 2))
    g = tmap.homography_grid_from_px(turned) @ np.vstack([uv.T, np.ones(50)])
    d = (np.linalg.inv(turned.camera.K) @ np.vstack([uv.T, np.ones(50)])).T @ turned.pose.dcm_CN
    o = turned.pose.r_C
    s = -(o @ tmap.n_N) / (d @ tmap.n_N)
    p = o + s[:, None] * d
    want = (np.stack([p @ tmap.e1_N, p @ tmap.e2_N]) + tmap.half_width_km) / tmap.cell_km - 0.5
    np.testing.assert_allclose(g[:2] / g[2], want, atol=1e-9)


def test_cache_refreshes_only_beyond_the_geometry_budget() -> None:
    """Validation Test Description: a cached map must be reused when the camera only turns
    or moves by < the 0.5 px budget (and then differ from a fresh map by < 1 % of its peak),
    and recomputed after a 5° change of the nucleus → camera direction."""
    scene = _scene(1e6)
    cache = TailCache(TailConfig(grid_px=64))
    first = tail_radiance(scene, cache.get(scene))
    turned = dataclasses.replace(scene, pose=CameraPose.looking_at((0.0, -1e6, 0.0),
                                                                   (500.0, 0.0, 0.0)))
    cache.get(turned)
    nudged = dataclasses.replace(scene, pose=CameraPose.looking_at((30.0, -1e6, 0.0)))
    reused = tail_radiance(nudged, cache.get(nudged))
    assert cache.refreshes == 1
    fresh = tail_radiance(nudged, tail_map(nudged, TailConfig(grid_px=64)))
    assert np.max(np.abs(reused - fresh)) < 0.01 * np.max(np.abs(first))
    r = 1e6 * np.array([math.sin(math.radians(5)), -math.cos(math.radians(5)), 0.0])
    cache.get(dataclasses.replace(scene, pose=CameraPose.looking_at(r)))
    assert cache.refreshes == 2


def test_tail_peak_radiance_bounds_the_layer_and_is_off_at_close_range() -> None:
    """Validation Test Description: the planner's bound tail_peak_radiance must be ≥ the
    peak |tail layer| of the full render at 10⁵ and 10⁶ km, and exactly 0 at 1000 km (the
    frame lies inside the join: the tail effect is not called for)."""
    for range_km in (1e5, 1e6):
        scene = _scene(range_km)
        lay = tail_radiance(scene, tail_map(scene, TailConfig(grid_px=128)))
        assert tail_peak_radiance(scene) >= np.max(np.abs(lay)) > 0
    assert tail_peak_radiance(_scene(1e3)) == 0.0


@pytest.mark.parametrize("join_radii", [3.2, 4.0, 30.0, 300.0])
def test_field_within_join_radius_predicts_a_zero_layer(join_radii: float) -> None:
    """Validation Test Description: the planner's shortcut (renderer.tail.
    field_within_join_radius) is exact: wherever it says the field lies inside the join
    radius, the full tail layer (tail_map + tail_radiance, 128²) is zero in every pixel;
    and at 30 and 300 join radii, where the field reaches past ρ_J, it says so and the
    layer there is non-zero somewhere (the reference is the layer itself)."""
    rho_j = join_radius_km(1.0, TailConfig())
    scene = _scene(join_radii * rho_j)
    within = field_within_join_radius(scene)
    layer = tail_radiance(scene, tail_map(scene))
    if within:
        assert np.all(layer == 0.0)
        assert tail_peak_radiance(scene) == 0.0
    # NAVCAM's 5° field meets the sky plane within 0.061 d of the nucleus: inside ρ_J up
    # to d ≈ 16 ρ_J.
    assert within == (join_radii < 16.0)
    if not within:
        assert np.max(np.abs(layer)) > 0.0
