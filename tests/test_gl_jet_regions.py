"""Validates the jets' CPU geometry for the GL coma pass: the footprints, the region tiling
and the outline form of the discriminant (renderer.gl.jet_footprint, jet_regions,
jet_outline).

References: the float64 ray/cone code of renderer.jets and renderer.ray_segments (itself
validated against mpmath in tests/test_jets.py) per pixel centre, and exact point-in-
triangle counts. No GL context is needed.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_gl_jets import CASES, MULTI, SIDE, SRC, jet_scene

from renderer.gl.jet_footprint import cone_footprint_px
from renderer.gl.jet_outline import cut, outline_form, outline_uniforms
from renderer.gl.jet_regions import regions
from renderer.gl.view import frame_geometry, inner_radius_km
from renderer.jets import jet_axes_N, jet_column_i0
from renderer.ray_segments import coma_segments, ray_geometry
from renderer.scene import NAVCAM, CameraPose, JetSource, Nucleus, Scene


def _random_scenes(n: int, seed: int = 7) -> list[Scene]:
    """Jets of random axes and widths seen from random places 20-3000 km out."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        srcs = [JetSource(lat_deg=float(rng.uniform(-80, 80)), lon_deg=float(rng.uniform(0, 360)),
                          half_angle_deg=float(rng.uniform(3, 40)))
                for _ in range(int(rng.integers(1, 5)))]
        r = float(10 ** rng.uniform(1.3, 3.5))
        o = rng.normal(size=3)
        o *= r / np.linalg.norm(o)
        target = o + rng.normal(size=3) * 0.3 * r - o * float(rng.uniform(0.5, 1.0))
        out.append(jet_scene(CameraPose.looking_at(tuple(o), tuple(target)), srcs,
                             camera=NAVCAM.with_size(80, 64)))
    return out


def _bench_like() -> Scene:
    """The benchmark's key scene (benchmarks/render_gl.py) at 128²: 1000 km, three jets."""
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    return jet_scene(CameraPose.looking_at((1000.0, 50.0, 20.0)), MULTI, nucleus=nuc,
                     camera=NAVCAM.with_size(128, 128))


SCENES = [s for _, s in CASES] + [_bench_like()] + _random_scenes(12)


def _pixel_centres(scene: Scene) -> np.ndarray:
    cam = scene.camera
    jj, ii = np.mgrid[0:cam.height_px, 0:cam.width_px]
    return np.stack([ii.ravel(), jj.ravel()], axis=1).astype(np.float64)


def _inside_convex(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Closed point-in-convex-polygon test (either orientation)."""
    crosses = []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        crosses.append((q[0] - p[0]) * (pts[:, 1] - p[1]) - (q[1] - p[1]) * (pts[:, 0] - p[0]))
    c = np.stack(crosses, axis=1)
    return np.all(c >= 0, axis=1) | np.all(c <= 0, axis=1)


def _jet_i0_per_cone(scene: Scene) -> np.ndarray:
    """(m, n) float64 I0 inside each cone along each pixel's ray (the reference's segments)."""
    cam, pose = scene.camera, scene.pose
    d_N = cam.ray_directions_C().reshape(-1, 3) @ pose.dcm_CN
    g = ray_geometry(pose.r_C, d_N, scene.sun.s_hat)
    x_a, x_z = coma_segments(g, inner_radius_km(scene.comet.nucleus), scene.comet.coma.R_max_km)
    axes, cos_half = jet_axes_N(scene.comet.jets, scene.comet.nucleus.dcm_PN)
    return np.stack([jet_column_i0(pose.r_C, d_N, x_a, x_z, axes[k:k + 1], cos_half[k:k + 1])
                     for k in range(len(cos_half))])


@pytest.mark.parametrize("scene", SCENES)
def test_footprint_holds_every_pixel_the_jet_reaches(scene: Scene) -> None:
    """Validation Test Description: every pixel whose ray gains jet light from cone k in the
    float64 reference (I0 inside the cone > 0, segments cut by the inner sphere and R_max)
    lies inside cone k's footprint polygon; and for the side view and the benchmark scene
    the footprint is a proper part of the image (it saves work)."""
    g = frame_geometry(scene)
    pts = _pixel_centres(scene)
    i0 = _jet_i0_per_cone(scene)
    for k in range(i0.shape[0]):
        inside = _inside_convex(cone_footprint_px(g, k), pts)
        missed = (i0[k] > 0) & ~inside
        assert not missed.any(), f"cone {k}: {int(missed.sum())} jet pixels outside"


def test_footprints_are_tight_where_the_cones_are_seen_from_outside() -> None:
    """Validation Test Description: at 1000 km the benchmark scene's three footprints each
    cover less than 30 % of the image and at most 1.2 × (plus 2 % of the image) the pixels
    the cone really reaches."""
    scene = _bench_like()
    g = frame_geometry(scene)
    pts = _pixel_centres(scene)
    i0 = _jet_i0_per_cone(scene)
    for k in range(i0.shape[0]):
        frac = _inside_convex(cone_footprint_px(g, k), pts).mean()
        assert frac < 0.3
        assert frac <= 1.2 * (i0[k] > 0).mean() + 0.02


@pytest.mark.parametrize("scene", SCENES)
def test_regions_tile_the_image_by_footprint_sets(scene: Scene) -> None:
    """Validation Test Description: the region triangles cover every pixel centre exactly
    once, and a centre's region is the set of footprints holding it (centres within 1e-6
    px of a footprint's edge excepted: the footprints' 2 px margin makes either side
    correct)."""
    g = frame_geometry(scene)
    polys = [cone_footprint_px(g, k) for k in range(g.jet_axes_C.shape[0])]
    # Nudged off the triangles' shared edges (a diagonal may run through centres): GL's
    # top-left rule gives such a centre to one side; the test checks the partition.
    pts = _pixel_centres(scene) + np.array([1.234e-7, 2.345e-7])
    tiles = regions(polys, scene.camera.width_px, scene.camera.height_px)
    count = np.zeros(len(pts), dtype=int)
    label = np.full(len(pts), -1)
    keys = sorted(tiles)
    for i, key in enumerate(keys):
        for tri in tiles[key].reshape(-1, 3, 2):
            a, b, c = tri
            if abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) == 0.0:
                continue  # degenerate: covers nothing
            hit = _inside_convex(tri, pts)
            count += hit
            label[hit] = i
    assert np.all(count == 1)
    member = np.stack([_inside_convex(p, pts) for p in polys], axis=1)
    near = np.zeros(len(pts), dtype=bool)
    for p in polys:
        for i in range(len(p)):
            e0, e1 = p[i], p[(i + 1) % len(p)]
            t = e1 - e0
            dist = np.abs(t[0] * (pts[:, 1] - e0[1]) - t[1] * (pts[:, 0] - e0[0])) / np.hypot(*t)
            near |= dist < 1e-6
    for i, key in enumerate(keys):
        want = np.zeros(len(polys), dtype=bool)
        want[list(key)] = True
        sel = (label == i) & ~near
        assert np.all(member[sel] == want)


@pytest.mark.parametrize("scene", SCENES[:8])
def test_outline_form_is_the_discriminant(scene: Scene) -> None:
    """Validation Test Description: (n_z/|w|)² δᵀHδ from the outline's factors equals the
    cone discriminant (s b)² − κ² formed directly in float64 from the shader's c = n × d
    (renderer.gl.view's projected form) to 1e-9 of (s b)², at every pixel; and the uploaded
    head/middle/tail parts add back to L exactly enough (1e-15 relative)."""
    g = frame_geometry(scene)
    if not g.projected:
        pytest.skip("the outline form is for projected frames")
    pts = _pixel_centres(scene)
    c0, f = np.asarray(g.c_px), np.asarray(g.f_px)
    apex = np.add(g.px_n_int, g.px_n_frac)
    uv, n = np.asarray(g.uv_n), g.n_C_km
    w = np.concatenate([(pts - c0) / f, np.ones((len(pts), 1))], axis=1)
    inv2 = 1.0 / np.sum(w * w, axis=1)
    duv = (pts - apex) / f
    c = n[2] * np.stack([-duv[:, 1], duv[:, 0], uv[0] * duv[:, 1] - uv[1] * duv[:, 0]], axis=1)
    c *= np.sqrt(inv2)[:, None]
    b = np.linalg.norm(c, axis=1)
    for k in range(g.jet_axes_C.shape[0]):
        s = np.sqrt(1.0 - g.jet_cos[k] ** 2)
        kappa = c @ g.jet_axes_C[k]
        e = (s * b - kappa) * (s * b + kappa)
        L1, L2, mode = outline_form(g, k)
        dp = pts - apex
        Q = (dp @ L1) * (dp @ L2) if mode == 0.0 else mode * ((dp @ L1) ** 2 + (dp @ L2) ** 2)
        scale = np.max((s * b) ** 2)
        np.testing.assert_allclose(n[2] ** 2 * inv2 * Q, e, rtol=0, atol=1e-9 * scale)
        u = outline_uniforms(g, [k])
        back = (u["u_L_hh"].astype(np.float64) + u["u_L_hl"] + u["u_L_lo"])
        np.testing.assert_allclose(back, np.concatenate([L1, L2]), rtol=1e-15, atol=0)


def test_cut_keeps_the_leading_bits() -> None:
    """Validation Test Description: cut(x, 14) has at most 14 significant bits and is x
    within 2⁻¹⁴ relative, so a cut head times an integer below 2¹⁰ is exact in float32."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=1000) * 10.0 ** rng.uniform(-5, 5, 1000)
    h = cut(x, 14)
    m, _ = np.frexp(h)
    assert np.all(np.abs(m * 2 ** 14 - np.round(m * 2 ** 14)) == 0)
    assert np.all(np.abs(h - x) <= 2.0 ** -14 * np.abs(x))
    J = np.float32(1023.0)
    assert np.all(np.float32(h) * J == h * 1023.0)


def test_side_view_footprint_excludes_the_far_side() -> None:
    """Validation Test Description: seen from the side at 1000 km the cone's footprint
    holds the pixels along the cone and not the opposite half-plane through the nucleus."""
    scene = jet_scene(CameraPose.looking_at(tuple(1e3 * SIDE)), [SRC])
    g = frame_geometry(scene)
    poly = cone_footprint_px(g, 0)
    apex = np.add(g.px_n_int, g.px_n_frac)
    axis_px = (g.jet_axes_C[0][:2] - np.asarray(g.uv_n) * g.jet_axes_C[0][2]) * np.asarray(g.f_px)
    axis_px /= np.linalg.norm(axis_px)
    pts = np.array([apex + 30.0 * axis_px, apex - 30.0 * axis_px])
    assert _inside_convex(poly, pts).tolist() == [True, False]
