"""Validates renderer.gl's dust tail layer (renderer/gl/tail_layer.py, the coma pass's TAIL
variant) against the float64 reference layer renderer.tail.tail_radiance.

Far scene: NAVCAM (256²) 10⁵ km from the nucleus, turned 1.3° off it so the homography is
a general one, the Sun abeam, the default five-bin asymmetric coma; the map is computed
once for the untuned pose and reused for the turned one (the homography maps the turned
camera's pixels onto it; pixels beyond the grid get zero in both renderers).

Tolerance: relative error ≤ 1e-4 wherever |layer| > 1e-6 of its peak. Justification: the
texels are the map's own float32 values (no error against the reference's grid), the
homography, the grid position, the fraction and the bilinear sum are float64 in the
shader (in float32 the position alone is off by ~2e-5 cells: 1.7e-4 relative at the
shell rims and 7e-3 at the signed layer's zero crossings, measured), and what is float32
— E☉/π, the phase factor (the coma pass's own, ≤ 1e-5 in tests/test_gl_coma.py) and the
final rounding (6e-8) — stays an order of magnitude inside 1e-4. The reference samples the
grid the same way (scipy map_coordinates, order 1, zero outside the node range); a
second, independent float64 evaluation written here (ray–plane intersection from K⁻¹ and
dcm_CN, a hand-written bilinear) checks the geometry without the homography.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.coma_model import default_bins
from renderer.gl.coma_pass import coma_fragment_shader
from renderer.gl.frame import GLRenderer
from renderer.phase import phase_function
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.reference import render as reference_render
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, Effects, Scene, Sun
from renderer.tail import TailCache, TailConfig, TailMap, tail_map, tail_radiance

pytestmark = pytest.mark.gl

REL_TOL = 1e-4
FLOOR = 1e-6
RANGE_KM = 1e5
CAM = NAVCAM.with_size(256, 256)
R_CAM = (2.0e4, -RANGE_KM, 5.0e3)


def far_scene(coma_on: bool = False, turned: bool = True) -> Scene:
    target = (-1500.0, 0.0, 1500.0) if turned else (0.0, 0.0, 0.0)
    return Scene(
        pose=CameraPose.looking_at(R_CAM, target),
        camera=CAM,
        sun=Sun(s_hat_N=(0.8, 0.6, 0.0), r_h_au=1.0),
        comet=Comet(coma=Coma(bins=default_bins(K1=0.5, K2=0.2))),
        effects=Effects(coma=coma_on, nucleus=False, stars=False, tail=True),
    )


@pytest.fixture(scope="module")
def far_map() -> TailMap:
    return tail_map(far_scene(turned=False), TailConfig())


def gl_signed_layer(r: GLRenderer, scene: Scene, tmap: TailMap) -> np.ndarray:
    """The signed tail layer from GL: with the coma off the pass draws max(tail, 0), so the
    map and its negative give the two halves."""
    pos = r.render(scene, tail_map=tmap).radiance.astype(np.float64)
    neg_map = dataclasses.replace(tmap, column=-tmap.column)
    neg = r.render(scene, tail_map=neg_map).radiance.astype(np.float64)
    assert np.all(pos >= 0.0) and np.all(neg >= 0.0) and not np.any((pos > 0) & (neg > 0))
    return pos - neg


def independent_layer(scene: Scene, tmap: TailMap) -> np.ndarray:
    """float64, without the homography: each pixel ray (K⁻¹, dcm_CN) meets the map's plane
    n·x = 0, the point's grid coordinates on (e1, e2), a hand-written bilinear with zero
    outside the node range and inside ρ_J, times E☉/π Φ(α)."""
    cam = scene.camera
    u, v = np.meshgrid(np.arange(cam.width_px, dtype=float), np.arange(cam.height_px, dtype=float))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    d_N = (np.linalg.inv(cam.K) @ pix).T @ scene.pose.dcm_CN
    d_N /= np.linalg.norm(d_N, axis=1, keepdims=True)
    o = scene.pose.r_C
    den = d_N @ tmap.n_N
    hit = den < 0.0
    s = -(o @ tmap.n_N) / np.where(hit, den, -1.0)
    p = o + s[:, None] * d_N
    h, w_half, n = tmap.cell_km, tmap.half_width_km, tmap.column.shape[0]
    x1, x2 = p @ tmap.e1_N, p @ tmap.e2_N
    j1, j2 = (x1 + w_half) / h - 0.5, (x2 + w_half) / h - 0.5
    inside = hit & (j1 >= 0) & (j1 <= n - 1) & (j2 >= 0) & (j2 <= n - 1)
    inside &= np.hypot(x1, x2) >= tmap.join_radius_km
    i1 = np.clip(np.floor(np.where(inside, j1, 0)).astype(int), 0, n - 2)
    i2 = np.clip(np.floor(np.where(inside, j2, 0)).astype(int), 0, n - 2)
    f1, f2 = np.where(inside, j1, 0) - i1, np.where(inside, j2, 0) - i2
    c = tmap.column.astype(np.float64)
    col = ((1 - f2) * ((1 - f1) * c[i2, i1] + f1 * c[i2, i1 + 1])
           + f2 * ((1 - f1) * c[i2 + 1, i1] + f1 * c[i2 + 1, i1 + 1]))
    alpha = np.arccos(np.clip(-(d_N @ scene.sun.s_hat), -1.0, 1.0))
    phi = phase_function(scene.comet.coma.phase, alpha)
    lay = solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi * phi * np.where(inside, col, 0)
    return lay.reshape(cam.height_px, cam.width_px)


def rel_err_above_floor(got: np.ndarray, ref: np.ndarray) -> float:
    sel = np.abs(ref) > FLOOR * np.max(np.abs(ref))
    return float(np.max(np.abs(got[sel] - ref[sel]) / np.abs(ref[sel])))


def test_tail_layer_against_float64_reference_at_1e5_km(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    far_map: TailMap,
) -> None:
    """Validation Test Description: at 10⁵ km, camera turned off the nucleus, the GL tail
    layer (signed, from the map and its negative) equals renderer.tail.tail_radiance on the
    same map to 1e-4 relative wherever |layer| > 1e-6 of its peak, and is exactly zero
    where the reference is (inside the join radius ρ_J, off the grid); the layer has both
    signs and a zero region, so all three branches are exercised."""
    scene = far_scene()
    ref = tail_radiance(scene, far_map)
    got = gl_signed_layer(gl_renderer, scene, far_map)
    assert (ref > 0).any() and (ref < 0).any() and (ref == 0).any()
    np.testing.assert_array_equal(got == 0.0, ref == 0.0)
    assert rel_err_above_floor(got, ref) <= REL_TOL


def test_tail_layer_against_independent_ray_plane_bilinear(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    far_map: TailMap,
) -> None:
    """Validation Test Description: the GL tail layer equals a float64 evaluation written
    in this test (pixel rays from K⁻¹ and dcm_CN intersected with the map's plane, grid
    coordinates on its axes, hand-written bilinear, zero inside ρ_J and off the nodes) to
    1e-4 relative wherever |layer| > 1e-6 of its peak — the pixel → grid mapping, the y
    direction (OpenCV rows) and the interpolation checked without the homography."""
    scene = far_scene()
    ref = independent_layer(scene, far_map)
    got = gl_signed_layer(gl_renderer, scene, far_map)
    assert rel_err_above_floor(got, ref) <= REL_TOL


def test_coma_plus_tail_is_clamped_at_zero_as_the_reference(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    far_map: TailMap,
) -> None:
    """Validation Test Description: with the coma on and the map scaled ×300 (so that the
    sunward deficit outweighs the coma and the clamp acts), the GL frame equals the
    reference's composite max(coma + tail, 0) (renderer.reference.render's coma layer plus
    renderer.tail.tail_radiance) to 2e-5 of coma + |tail| in every pixel (each layer's
    float32 error, ≤ 1e-5 of itself, summed), the clamp zeroes pixels in both, and no GL
    pixel is negative."""
    scene = far_scene(coma_on=True)
    big = dataclasses.replace(far_map, column=(300.0 * far_map.column).astype(np.float32))
    coma = reference_render(dataclasses.replace(
        scene, effects=dataclasses.replace(scene.effects, tail=False))).coma
    tail = tail_radiance(scene, big)
    ref = np.maximum(coma + tail, 0.0)
    got = gl_renderer.render(scene, tail_map=big).radiance.astype(np.float64)
    clamped = ref == 0.0
    assert clamped.any() and np.all(got >= 0.0)
    assert np.all(np.abs(got - ref) <= 2e-5 * (coma + np.abs(tail)))


def test_reference_render_with_the_tail_matches_gl(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: renderer.reference.render(scene, tail_cache=cache) and
    the GL frame drawn with the map from the same cache (computed once: one refresh) agree
    to 1e-4 relative wherever the frame is above 1e-6 of its peak (coma + tail; the GL
    coma's own error is ≤ 1e-5)."""
    scene = far_scene(coma_on=True)
    cache = TailCache(TailConfig())
    ref = reference_render(scene, tail_cache=cache)
    got = gl_renderer.render(scene, tail_map=cache.get(scene)).radiance.astype(np.float64)
    assert cache.refreshes == 1 and ref.tail is not None and np.any(ref.tail != 0.0)
    assert rel_err_above_floor(got, ref.radiance) <= REL_TOL


def test_map_is_uploaded_only_when_the_cache_refreshes(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: over a sequence of frames drawn from one TailCache —
    the same pose twice, a turn of the camera (within the cache's budget), then a 5° move
    of the camera around the nucleus (beyond it) — the GL renderer uploads the map exactly
    as often as the cache recomputes it (2 of 4 frames)."""
    cache = TailCache(TailConfig(grid_px=32, n_radii=8))
    base = far_scene(turned=False)
    far = 1e6
    r5 = far * np.array([math.sin(math.radians(5.0)), -math.cos(math.radians(5.0)), 0.0])
    poses = [CameraPose.looking_at((0.0, -far, 0.0)), CameraPose.looking_at((0.0, -far, 0.0)),
             CameraPose.looking_at((0.0, -far, 0.0), (500.0, 0.0, 0.0)), CameraPose.looking_at(r5)]
    before = gl_renderer.tail.uploads
    for pose in poses:
        scene = dataclasses.replace(base, pose=pose)
        gl_renderer.render(scene, tail_map=cache.get(scene))
    assert cache.refreshes == 2
    assert gl_renderer.tail.uploads - before == 2


def test_tail_off_is_the_tail_free_shader_and_image(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    far_map: TailMap,
) -> None:
    """Validation Test Description: with effects.tail off, a map handed to the renderer
    changes nothing (the image is bit-identical to the one rendered without a map), and the
    coma pass's tail-free variants neither define TAIL nor declare the tail's uniforms (the
    tail's code is preprocessed out, so the coma pass costs nothing extra otherwise)."""
    scene = far_scene(coma_on=True)
    off = dataclasses.replace(scene, effects=dataclasses.replace(scene.effects, tail=False))
    plain = gl_renderer.render(off).radiance
    np.testing.assert_array_equal(gl_renderer.render(off, tail_map=far_map).radiance, plain)
    for key in ((False, False, False, True, 0, True), (True, True, True, False, 2, False)):
        src, src_tail = coma_fragment_shader(*key), coma_fragment_shader(*key, tail=True)
        assert "#define TAIL\n" not in src and "uniform sampler2D u_tail" not in src
        assert "#define TAIL\n" in src_tail and "uniform sampler2D u_tail" in src_tail
