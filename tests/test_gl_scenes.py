"""Validates the GL renderer against the float64 reference on the shipped scenes.

Reference: renderer.reference.render (float64, closed-form coma per pixel, ray-traced
nucleus). Tolerances: the issue's bounds — at 1024², ≤ 1e-4 at the 99.9th percentile of
the per-pixel relative error and ≤ 1e-3 in the frame's total flux; with a mesh and the
nucleus's light off, ≤ 1e-3 of the peak anywhere.

The nucleus's own light at its silhouette: the reference supersamples silhouette pixels
(and sharp-terminator and cast-shadow-edge pixels, renderer.nucleus.edge_pixels) with
ss × ss rays on a regular sub-pixel grid; the GL nucleus pass picks the same pixels from its
pixel-centre samples and draws them again on the same grid, in a bounded number of tiles
(renderer/gl/nucleus_pass.py). Both the light-on and the light-off frames are compared:
light off isolates the coma, its stop at the mesh surface and the stars' occlusion; light
on adds the nucleus's radiance (before the supersampling: mid −4.2e-3 in total flux, close
+2.2e-3, inside 5.2e-4 at the 99.9th percentile, single limb pixels up to 13 %).

The closed-loop geometry that stalled an unbounded version (a 512² NAVCAM and a 512² star
tracker 30 s before a 1000 km, 70 km/s fly-by's closest approach, tests/test_multicam_fusion.py):
what the supersampling draws is asserted against its bounds (tiles, draw commands,
sub-pixels), not timed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.gl.frame import GLRenderer
from renderer.gl.nucleus_pass import NucleusPass, SupersamplePlan, subsample_budget
from renderer.reference import render
from renderer.scene import NAVCAM, CameraIntrinsics, CameraPose, Scene
from renderer.scene_yaml import load_scene

pytestmark = pytest.mark.gl
SCENES = Path(__file__).resolve().parents[1] / "campaigns" / "scenes"


def _scene(name: str, size: int, **effects: bool) -> Scene:
    sc = load_scene(SCENES / f"{name}.yaml")
    fx = dataclasses.replace(sc.effects, coma_per_pixel=True, stars=False, **effects)
    return dataclasses.replace(sc, camera=sc.camera.with_size(size, size), effects=fx)


def test_mesh_rays_end_at_the_surface_with_the_nucleus_off(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: the close scene (67P-like mesh, 10³ km) at 256² with
    ``effects.nucleus: false``: both backends end the coma's rays at the mesh
    (Nucleus.rays_end_at_surface), so they agree to 1e-3 of the peak in every pixel (the
    reference used to end them at the volume-equivalent sphere: 74 pixels up to 59 %)."""
    sc = _scene("close", 256, nucleus=False)
    ref = render(sc).radiance
    gl = gl_renderer.render(sc).radiance.astype(np.float64)
    assert float(np.max(np.abs(gl - ref))) <= 1e-3 * float(ref.max())


@pytest.mark.slow
@pytest.mark.parametrize("light", [False, True], ids=["nucleus-light-off", "nucleus-light-on"])
@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
def test_shipped_scenes_at_1024_against_reference(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    name: str,
    light: bool,
) -> None:
    """Validation Test Description: each shipped scene at 1024² (stars off), with the
    nucleus's own light off and as shipped (on): the 99.9th percentile of |GL − ref|/ref
    over pixels above 1e-6 of the peak is ≤ 1e-4 and the total flux agrees to 1e-3. With
    the light on, GL's silhouette pixels are the reference's ss × ss means (GL at pixel
    centres gave 5.2e-4 at the 99.9th percentile in ``inside`` and −4.2e-3 in total flux
    in ``mid``)."""
    sc = _scene(name, 1024) if light else _scene(name, 1024, nucleus=False)
    ref = render(sc).radiance
    gl = gl_renderer.render(sc).radiance.astype(np.float64)
    lit = ref > 1e-6 * float(ref.max())
    rel = np.abs(gl - ref)[lit] / ref[lit]
    assert float(np.percentile(rel, 99.9)) <= 1e-4
    assert abs(float(gl.sum()) / float(ref.sum()) - 1.0) <= 1e-3


# 30 s before the closest approach of tests/test_multicam_fusion.py's fly-by (1000 km miss,
# 70 km/s): 2 326 km from the 67P-like nucleus of campaigns/scenes/close.yaml.
R_FLYBY = np.array([-2100.0, 1000.0, 0.0])
# The fusion test's star tracker: 50 mm, 20° field, 512².
STAR_TRACKER = CameraIntrinsics(
    width_px=512, height_px=512, focal_length_mm=50.0, f_number=1.2,
    pixel_pitch_um=1e3 * 50.0 * float(np.tan(np.radians(10.0))) / 256.0,
)


def _flyby_scene(camera: CameraIntrinsics, off_deg: float) -> Scene:
    """close.yaml's comet from R_FLYBY, the boresight ``off_deg`` from the nucleus (in the
    plane of the fly-by), the nucleus's light on, stars off."""
    sc = _scene("close", 512)
    a = np.radians(off_deg)
    to_n = -R_FLYBY / np.linalg.norm(R_FLYBY)
    z = np.array([0.0, 0.0, 1.0])
    look = np.cos(a) * to_n + np.sin(a) * np.cross(z, to_n)
    pose = CameraPose.looking_at(tuple(R_FLYBY), tuple(R_FLYBY + 1e3 * look),
                                 v_CN_N_km_s=(70.0, 0.0, 0.0))
    return dataclasses.replace(sc, pose=pose, camera=camera)


def _render_recording(
    gl_renderer: GLRenderer,  # noqa: F811
    scene: Scene,
    monkeypatch: pytest.MonkeyPatch,
) -> tuple[np.ndarray, list[tuple[SupersamplePlan | None, int]]]:
    """The GL frame, and each nucleus pass's supersampling plan and draw commands."""
    seen: list[tuple[SupersamplePlan | None, int]] = []
    original = NucleusPass._supersample_edges

    def spy(self: NucleusPass, *args: object) -> None:
        original(self, *args)  # type: ignore[arg-type]
        seen.append((self.last_plan, self.last_draws))

    monkeypatch.setattr(NucleusPass, "_supersample_edges", spy)
    return gl_renderer.render(scene).radiance.astype(np.float64), seen


@pytest.mark.parametrize(("camera", "off_deg"), [(NAVCAM.with_size(512, 512), 0.0),
                                                  (STAR_TRACKER, 120.0)])
def test_closed_loop_geometry_supersampling_is_bounded(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    monkeypatch: pytest.MonkeyPatch,
    camera: CameraIntrinsics,
    off_deg: float,
) -> None:
    """Validation Test Description: the frames that stalled the closed loop (minutes each)
    when every pixel of a resolved nucleus behind the star tracker counted as "near a small
    disc": the NAVCAM at 512² looking at the 67P-like nucleus from 2 326 km (~13 px: its
    silhouette is supersampled at ss ≥ 4 in a few tiles, ≤ 1/4 of the frame's pixels in
    sub-pixels, two draw commands a tile at most, in one multi-draw call) and the star
    tracker 120° off it (behind: nothing drawn at all). Bounds, not times: the cost of a
    frame is its pixels plus the plan's sub-pixels and draws, and the plan is within the
    pass's budget whatever the geometry."""
    scene = _flyby_scene(camera, off_deg)
    _, seen = _render_recording(gl_renderer, scene, monkeypatch)
    assert len(seen) == 1
    plan, draws = seen[0]
    assert plan is not None
    frame_px = camera.width_px * camera.height_px
    if off_deg == 0.0:
        assert plan.ss >= 4 and 0 < len(plan.tiles) <= 64 and draws <= 2 * len(plan.tiles)
        assert plan.sub_samples <= frame_px // 4
        assert [p.last_draw_calls for p in gl_renderer._nucleus.values() if p.last_plan] == [1]
    else:
        assert plan.edge_pixels == 0 and not plan.tiles and draws == 0
    assert plan.sub_samples <= subsample_budget(frame_px)


@pytest.mark.parametrize("off_deg", [180.0, 175.0])
def test_resolved_nucleus_behind_the_star_tracker_against_reference(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    monkeypatch: pytest.MonkeyPatch,
    off_deg: float,
) -> None:
    """Validation Test Description: the star tracker with the (resolved, ~2.6 px) nucleus
    straight behind it and 175° off its boresight (the mirror point 5° off the centre, in
    its 20° field): the GL frame is the reference's to 1e-3 of the peak in every pixel, and
    the supersampling draws nothing (the pixels of the mirror point are not "near the
    disc")."""
    scene = _flyby_scene(STAR_TRACKER, off_deg)
    gl, seen = _render_recording(gl_renderer, scene, monkeypatch)
    ref = render(scene).radiance
    peak = float(ref.max())
    assert peak > 0.0
    assert float(np.max(np.abs(gl - ref))) <= 1e-3 * peak
    assert all(plan is None or not plan.tiles for plan, _ in seen)
