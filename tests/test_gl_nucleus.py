"""Validates renderer.gl's nucleus pass: silhouette, photometry, surface stop, unresolved disc.

References: analytic ray–sphere and ray–ellipsoid intersection (float64 numpy) for the
silhouette (within 1 px) and the Lommel–Seeliger / Lunar–Lambert I/F formulas evaluated at
the exact surface point (within 2e-3 relative away from the limb and terminator); the
float64 reference renderer (renderer.nucleus.render_nucleus, ray-traced with shadow rays)
for the 67P-like mesh's self-shadowed flux (within 1 %).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401
from scipy import ndimage

from renderer.gl.frame import GLRenderer, disc_irradiance_W_m2_nm
from renderer.gl.nucleus_mesh import nucleus_mesh
from renderer.gl.nucleus_pass import (
    NucleusPass,
    SupersamplePlan,
    closed_outward,
    faces_by_tile,
    plan_supersample,
    subsample_budget,
)
from renderer.nucleus import edge_pixels, render_nucleus
from renderer.radiometry import radiance_from_i_over_f
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, Effects, Nucleus, Scene, Sun

pytestmark = pytest.mark.gl

CAM = NAVCAM.with_size(128, 128)
SUN = Sun(s_hat_N=(0.6, 0.8, 0.0))


def nucleus_only(nuc: Nucleus, pose: CameraPose, cam=CAM) -> Scene:
    return Scene(pose=pose, camera=cam, sun=SUN, comet=Comet(nucleus=nuc, coma=Coma()),
                 effects=Effects(coma=False, stars=False))


def ellipsoid_hits(scene: Scene, axes: np.ndarray):
    """Exact first hit of every pixel ray on the ellipsoid (x/a)²+(y/b)²+(z/c)² = 1."""
    cam = scene.camera
    d = cam.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    o = scene.pose.r_C
    od, dd = o / axes, d / axes
    A = np.sum(dd * dd, axis=1)
    B = 2.0 * dd @ od
    C = od @ od - 1.0
    disc = B * B - 4 * A * C
    hit = disc > 0
    t = (-B - np.sqrt(np.where(hit, disc, 0.0))) / (2 * A)
    p = o + t[:, None] * d
    n = p / (axes * axes)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return hit.reshape(128, 128), p, n, d


@pytest.mark.parametrize(
    "nuc",
    [Nucleus(radius_km=2.0),
     Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)],
    ids=["sphere", "ellipsoid"],
)
@pytest.mark.parametrize("dist_km", [40.0, 400.0])
def test_silhouette_against_analytic_intersection(
    gl_renderer: GLRenderer, nuc: Nucleus, dist_km: float  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: the rasterised nucleus mask equals the analytic
    ray–sphere/ellipsoid hit test except in pixels whose ray passes within 1 px of the
    limb (the silhouette is within 1 px)."""
    pose = CameraPose.looking_at((dist_km, 0.3, 0.7))
    scene = nucleus_only(nuc, pose)
    axes = np.asarray(nuc.semi_axes_km or (nuc.radius_km,) * 3, dtype=np.float64)
    hit, *_ = ellipsoid_hits(scene, axes)
    mask = gl_renderer.render(scene).nucleus_mask
    assert hit.sum() > 20
    # A pixel may differ only if the true limb passes within 1 px of its centre, i.e. the
    # analytic classification changes within its 3×3 neighbourhood.
    pad = np.pad(hit, 1, mode="edge")
    shifted = [pad[1 + dy : 129 + dy, 1 + dx : 129 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    near_limb = np.any([s_ != hit for s_ in shifted], axis=0)
    wrong = mask != hit
    assert np.all(near_limb[wrong])


@pytest.mark.parametrize("shading", ["lommel-seeliger", "lunar-lambert"])
def test_radiance_against_photometric_law(gl_renderer: GLRenderer, shading: str) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: nucleus radiance equals the textbook law
    (LS: I/F = 2pμ0/(μ0+μ) f(α); LL: p f(α)[2Lμ0/(μ0+μ) + (1−L)·1.5μ0], the reference's
    normalisation; f = 10^(−0.4βα°); L = I/F·E_sun/π) at the exact ellipsoid surface
    point, to 2e-3 relative (GL steps onto the exact surface and takes its normal) where
    μ0, μ > 0.2, and is zero on the night side — in the pixels that take their centre
    sample (the silhouette and sharp-terminator pixels, renderer.nucleus.edge_pixels, take
    an ss × ss mean as in the reference: tests/test_gl_scenes.py)."""
    axes = np.array([3.0, 2.0, 1.5])
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=tuple(axes), radius_km=1.4, shading=shading,
                  lunar_lambert_L=0.3, albedo=0.06, phase_coeff_mag_deg=0.035)
    scene = nucleus_only(nuc, CameraPose.looking_at((50.0, -25.0, 8.0)))
    hit, p, n, d = ellipsoid_hits(scene, axes)
    s = SUN.s_hat
    mu0, mu = n @ s, -np.sum(n * d, axis=1)
    f = 10.0 ** (-0.4 * 0.035 * np.degrees(np.arccos(-(d @ s))))
    ls = 2 * mu0 / (mu0 + mu)
    i_f = 0.06 * f * (ls if shading == "lommel-seeliger" else 0.3 * ls + 0.7 * 1.5 * mu0)
    ref = radiance_from_i_over_f(i_f, 1.0).reshape(128, 128)
    got = gl_renderer.render(scene).radiance
    lit = hit & (mu0.reshape(128, 128) > 0) & (mu.reshape(128, 128) > 0)
    # GL picks them from its own centre samples: one pixel of margin for the borderline ones
    edge = edge_pixels(hit, np.where(lit, ref, 0.0))
    centre = ~ndimage.binary_dilation(edge, np.ones((3, 3), dtype=bool))
    good = hit & centre & (mu0.reshape(128, 128) > 0.2) & (mu.reshape(128, 128) > 0.2)
    night = hit & centre & (mu0.reshape(128, 128) < -0.05)
    assert good.sum() > 1000 and night.sum() > 100
    np.testing.assert_allclose(got[good], ref[good], rtol=2e-3)
    assert np.all(got[night] == 0.0)


def test_depth_against_analytic_range(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: depth_km (camera → surface distance) equals the
    analytic ray–sphere distance to 1e-3 km where μ > 0.6 (the
    icosphere's sagitta at 2 km radius is 3e-4 km), and is inf elsewhere."""
    scene = nucleus_only(Nucleus(radius_km=2.0), CameraPose.looking_at((30.0, 0.0, 0.0)))
    hit, p, n, d = ellipsoid_hits(scene, np.full(3, 2.0))
    frame = gl_renderer.render(scene)
    rng = np.linalg.norm(p - scene.pose.r_C, axis=1).reshape(128, 128)
    facing = (-np.sum(n * d, axis=1) > 0.6).reshape(128, 128)  # sagitta/μ ≤ 5e-4 km
    core = hit & frame.nucleus_mask & facing
    np.testing.assert_allclose(frame.depth_km[core], rng[core], atol=1e-3)
    assert np.all(np.isinf(frame.depth_km[~frame.nucleus_mask]))


def test_unresolved_nucleus_keeps_its_flux(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the disc-integrated irradiance of a Lommel–Seeliger
    sphere (facet sum) matches the integral of the rasterised image when resolved (ΣL·Ω,
    1 %), and an unresolved nucleus (< 0.5 px) is one splat carrying exactly that flux
    (1e-4), so brightness does not jump when the mesh gives way to the disc."""
    nuc = Nucleus(radius_km=2.0)
    omega = CAM.ifov_rad**2
    near = nucleus_only(nuc, CameraPose.looking_at((60.0, 12.0, 8.0)))
    mesh = nucleus_mesh(nuc)
    e_near = disc_irradiance_W_m2_nm(near, mesh)
    assert abs(float(gl_renderer.render(near).radiance.sum()) * omega / e_near - 1) < 1e-2
    far = nucleus_only(nuc, CameraPose.looking_at((1.5e5, 3e4, 2e4)))
    e_far = disc_irradiance_W_m2_nm(far, mesh)
    img = gl_renderer.render(far).radiance
    assert abs(float(img.sum(dtype=np.float64)) * omega / e_far - 1) < 1e-4
    ratio = e_near / e_far
    assert math.isclose(ratio, (far.pose.r_C @ far.pose.r_C) / (near.pose.r_C @ near.pose.r_C),
                        rel_tol=1e-3)


SHADOW_CASES = [((60.0, 0.0, 0.0), (1.0, 0.0, 1.0)), ((0.0, 60.0, 0.0), (1.0, 0.0, 0.0)),
                ((40.0, 40.0, 10.0), (1.0, 0.0, 1.0))]


@pytest.mark.parametrize("pos, sun", SHADOW_CASES, ids=["x-view", "y-view", "oblique"])
def test_mesh_self_shadowing_flux_against_reference(gl_renderer: GLRenderer, pos, sun) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the 67P-like mesh's disc-integrated radiance (sum over
    the frame) from GL equals the float64 ray-traced reference (shadow rays to the Sun) to
    1 %, at phase angles of 45–90° where the neck shadows the lobes; without the Sun's
    depth map GL is more than 3 % off in the same geometry, so the test sees the shadow."""
    s_hat = tuple(np.asarray(sun) / np.linalg.norm(sun))
    scene = Scene(pose=CameraPose.looking_at(pos), camera=CAM, sun=Sun(s_hat_N=s_hat),
                  comet=Comet(nucleus=Nucleus(shape="mesh", mesh="67p-like")),
                  effects=Effects(coma=False, stars=False))
    ref = float(render_nucleus(scene).radiance.sum())
    got = float(gl_renderer.render(scene).radiance.sum(dtype=np.float64))
    assert abs(got / ref - 1) < 1e-2
    gl_renderer.self_shadowing = False
    try:
        unshadowed = float(gl_renderer.render(scene).radiance.sum(dtype=np.float64))
    finally:
        gl_renderer.self_shadowing = True
    assert unshadowed / ref - 1 > 3e-2


def _covered(plan: SupersamplePlan, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    for x, y in plan.tiles:
        out[y : y + plan.side_px, x : x + plan.side_px] = True
    return out


def test_supersample_plan_covers_the_edges_within_its_bounds() -> None:
    """Validation Test Description: the supersampling plan (renderer.gl.nucleus_pass) for
    a 1 px ring of radius 300 px in a 1024² frame at ss = 4 keeps ss, covers every edge
    pixel with a tile of 32/ss = 8 px, and its tiles are those of the 8 px grid that hold
    an edge pixel (brute force); for the worst mask (every pixel an edge) at ss = 64 it
    stays within the bounds — ≤ 1024 tiles, sub-pixels ≤ 4 × the frame + 2²⁰ — by coarser
    tiles and a lower ss, and still covers every pixel."""
    yy, xx = np.mgrid[:1024, :1024]
    ring = np.abs(np.hypot(xx - 500.3, yy - 520.7) - 300.0) < 0.5
    plan = plan_supersample(ring, 4, 1024 * 1024)
    assert plan.ss == 4 and plan.side_px == 8 and plan.edge_pixels == int(ring.sum())
    assert np.all(_covered(plan, ring.shape)[ring])
    want = {(8 * (x // 8), 8 * (y // 8)) for y, x in zip(*np.nonzero(ring), strict=True)}
    assert set(plan.tiles) == want
    full = np.ones((1024, 1024), dtype=bool)
    worst = plan_supersample(full, 64, full.size)
    assert len(worst.tiles) <= 1024 and worst.sub_samples <= subsample_budget(full.size)
    assert 1 < worst.ss < 64 and np.all(_covered(worst, full.shape))


def test_faces_by_tile_lists_every_face_that_reaches_a_tile() -> None:
    """Validation Test Description: 300 random triangles (some with a vertex behind the
    camera, some spanning many tiles) binned into 12 of the 8 px tiles of a 6 × 5 grid from
    (10, 20): each tile's run plus the faces listed for every tile holds every face whose
    projected box widened by 1 px overlaps the tile (brute force over faces × tiles), a run
    holds no other face, faces behind the camera are among those listed once for all, and
    the runs hold at most faces × 16 entries (the memory bound)."""
    rng = np.random.default_rng(3)
    proj = np.column_stack([rng.uniform(0, 70, 400), rng.uniform(10, 70, 400),
                            rng.uniform(-0.2, 5.0, 400)])
    faces = rng.integers(0, 400, (300, 3))
    origin, side = (10, 20), 8
    grid = [(8 * i, 8 * j) for j in range(5) for i in range(6)]
    tiles = np.array([grid[k] for k in rng.choice(len(grid), 12, replace=False)])
    tri, starts, n_every = faces_by_tile(proj, faces, origin, side, tiles)
    every = {tuple(f) for f in tri[:n_every]}
    assert {tuple(f) for f in faces if np.any(proj[f, 2] <= 0)} <= every
    assert len(tri) - n_every <= 16 * len(faces)
    for t, (tx, ty) in enumerate(tiles):
        run = {tuple(f) for f in tri[starts[t] : starts[t + 1]]}
        lo_x, lo_y = origin[0] + tx, origin[1] + ty
        reach = set()
        for f in faces:
            p = proj[f]
            if (p[:, 0].max() + 1 >= lo_x and p[:, 0].min() - 1 < lo_x + side
                    and p[:, 1].max() + 1 >= lo_y and p[:, 1].min() - 1 < lo_y + side
                    and np.all(p[:, 2] > 0)):
                reach.add(tuple(f))
        assert reach <= run | every, (tx, ty)
        assert run <= reach, (tx, ty)


# The 67P-like mesh seen from 60 km at 1024² (benchmarks/render_gl.py's key mesh scene, no
# coma), and an ellipsoid at 40 km: rugged facets and cast shadows; a smooth terminator.
MASK_CASES = [
    (Nucleus(shape="mesh", mesh="67p-like"), (60.0, 10.0, 5.0), 1024),
    (Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4),
     (40.0, -12.0, 6.0), 256),
]


@pytest.mark.parametrize(("nuc", "pos", "size"), MASK_CASES, ids=["67p-60km", "ellipsoid"])
def test_gpu_edge_mask_against_edge_pixels(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    monkeypatch: pytest.MonkeyPatch, nuc: Nucleus, pos: tuple[float, float, float], size: int,
) -> None:
    """Validation Test Description: the edge mask the GL pass computes on the GPU
    (renderer.gl.edge_passes) is exactly — every pixel — renderer.nucleus.edge_pixels (the
    reference's rule, scipy) applied to the same pixel-centre samples read back from the
    pass's box, for a self-shadowed 67P-like mesh (thousands of silhouette, facet and
    shadow-edge pixels) and an ellipsoid's limb and terminator."""
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    original = NucleusPass._edge_mask

    def spy(self: NucleusPass, scene: Scene, target) -> np.ndarray:  # type: ignore[no-untyped-def]
        got = original(self, scene, target)
        x0, y0, x1, y1 = self._box
        crop = np.frombuffer(target.read(viewport=(x0, y0, x1 - x0, y1 - y0), components=4,
                                         dtype="f4"), np.float32).reshape(y1 - y0, x1 - x0, 4)
        seen.append((got, edge_pixels(crop[..., 2] > 0.5, crop[..., 3].astype(np.float64))))
        return got

    monkeypatch.setattr(NucleusPass, "_edge_mask", spy)
    scene = nucleus_only(nuc, CameraPose.looking_at(pos), NAVCAM.with_size(size, size))
    gl_renderer.render(scene)
    assert len(seen) == 1
    got, want = seen[0]
    assert want.sum() > 500
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("nuc", [Nucleus(shape="mesh", mesh="67p-like"), Nucleus(radius_km=2.0)],
                         ids=["67p", "sphere"])
def test_back_face_culling_leaves_the_frame_unchanged(
    gl_renderer: GLRenderer, nuc: Nucleus,  # noqa: F811 (fixture from gl_fixtures)
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Validation Test Description: on a closed, consistently wound mesh the first facet a
    camera (or Sun) ray meets faces it, so drawing with the facets turned away culled (in
    the frame, the Sun's depth map and the supersampling atlas) gives the same frame as
    drawing every facet, for the self-shadowed 67P-like mesh at 60 km and a sphere: the
    same bits in all but ≤ 0.01 % of the lit pixels at the pixel centres and ≤ 0.1 % of the
    edge pixels with the silhouette supersampled. The exceptions are ties: a sample (or a
    depth-map texel) exactly on a silhouette edge belongs to the culled facet under the
    rasteriser's tie rule (a miss culled; a limb hit, or a texel that shadows, not).
    Culling the wrong side would change most of the frame. A mesh with one facet flipped
    is not culled."""
    scene = nucleus_only(nuc, CameraPose.looking_at((60.0, 10.0, 5.0)), NAVCAM.with_size(256, 256))
    for supersample in (False, True):
        monkeypatch.setattr(NucleusPass, "supersample_silhouette", supersample)
        culled = gl_renderer.render(scene).radiance.copy()
        passes = list(gl_renderer._nucleus.values())
        assert passes and all(p.cull_back for p in passes)
        try:
            for p in passes:
                p.cull_back = False
            drawn_all = gl_renderer.render(scene).radiance
        finally:
            for p in passes:
                p.cull_back = True
        differ = int((culled != drawn_all).sum())
        lit = int((culled > 0).sum())
        assert lit > 10_000
        if not supersample:
            assert differ <= 1e-4 * lit
            continue
        plan = passes[0].last_plan
        assert plan is not None and plan.edge_pixels > 500
        assert differ <= 1e-3 * plan.edge_pixels
    faces = nucleus_mesh(nuc).faces.copy()
    assert closed_outward(faces)
    faces[7] = faces[7, ::-1]
    assert not closed_outward(faces)


def test_atlas_drawn_in_turns_against_one_atlas(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Validation Test Description: with an atlas of 128 slots (2048 × 64 sub-pixels) the
    161 tiles of the self-shadowed 67P-like mesh at 60 km (256², ss 4) are drawn and
    averaged in two turns; the frame equals the one-atlas frame to 1e-5 in total flux
    (measured 2e-7) and in all but 2 % of the edge pixels to 1e-3 (measured 0.8 %: a
    tile's slot moves its sub-pixel grid by float32 roundings, which moves the coverage
    of sub-samples within ~1/256 sub-pixel of a facet edge and the facet normals from
    screen derivatives by ~1e-4)."""
    import renderer.gl.nucleus_pass as nucleus_pass

    scene = nucleus_only(Nucleus(shape="mesh", mesh="67p-like"),
                         CameraPose.looking_at((60.0, 10.0, 5.0)), NAVCAM.with_size(256, 256))
    one = gl_renderer.render(scene).radiance.astype(np.float64)
    npass = next(p for p in gl_renderer._nucleus.values() if p.last_plan is not None)
    atlas = npass._tile_fbo
    monkeypatch.setattr(nucleus_pass, "_ATLAS_SUBPX", (2048, 64))
    # a smaller atlas for this frame (the one-atlas pass's is kept: on Mesa a framebuffer
    # is not released mid-session, and the small one stays unreleased too)
    npass._tile_fbo = None
    try:
        turns = gl_renderer.render(scene).radiance.astype(np.float64)
        plan = npass.last_plan
        assert plan is not None and len(plan.tiles) > 128 and npass.last_draw_calls == 2
    finally:
        npass._tile_fbo = atlas
    assert abs(turns.sum() / one.sum() - 1.0) <= 1e-5
    far = np.abs(turns - one) > 1e-3 * np.maximum(one, 1e-30)
    assert far.sum() <= 0.02 * plan.edge_pixels
