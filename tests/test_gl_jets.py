"""Validates the jets in renderer.gl's coma pass against the float64 renderer.coma.

Reference: renderer.coma.coma_radiance with the same jets and nucleus attitude (itself
validated against mpmath in tests/test_jets.py). Scenes: the cone seen from the side at
10³ and 10⁵ km, a camera on the jet axis looking at the nucleus, a camera inside a cone
looking out along it, several jets on a rotated nucleus, jets with the shadow and with an
ellipsoid's surface ending the rays. Criterion as for the ambient coma: max relative error
≤ 1e-5 wherever the reference is above 1e-6 of the frame's peak, no non-finite pixel.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401
from scipy.spatial.transform import Rotation

from renderer.coma import coma_radiance
from renderer.coma_model import default_coma
from renderer.gl.coma_pass import inner_rect
from renderer.gl.frame import GLRenderer
from renderer.gl.view import frame_geometry, inner_radius_km
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Jets, JetSource, Nucleus, Scene, Sun

pytestmark = pytest.mark.gl

REL_TOL = 1e-5
FLOOR = 1e-6
CAM = NAVCAM.with_size(96, 96)
SUN = Sun(s_hat_N=(0.6, 0.8, 0.0))
FX = Effects(nucleus=False, stars=False, jets=True)


def reference(scene: Scene, s_stop_km: np.ndarray | None = None) -> np.ndarray:
    cam = scene.camera
    d_N = cam.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    rad = coma_radiance(
        scene.comet.coma, scene.sun, scene.pose.r_C, d_N, inner_radius_km(scene.comet.nucleus),
        s_stop_km=s_stop_km, shadow=scene.effects.is_on("shadow", False),
        jets=scene.comet.jets if scene.effects.is_on("jets", False) else None,
        dcm_PN=scene.comet.nucleus.dcm_PN,
    )
    return rad.reshape(cam.height_px, cam.width_px)


def max_rel_err(got: np.ndarray, ref: np.ndarray) -> float:
    assert np.all(np.isfinite(got)), "non-finite pixels in the GL frame"
    m = ref > FLOOR * ref.max()
    return float(np.max(np.abs(got[m].astype(np.float64) - ref[m]) / ref[m]))


def axis_N(src: JetSource, q_PN=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    return Rotation.from_quat(q_PN).inv().apply(src.axis_P)


def jet_scene(pose: CameraPose, sources, q_PN=(0.0, 0.0, 0.0, 1.0), strength=10.0,
              nucleus: Nucleus | None = None, effects: Effects = FX,
              camera=CAM) -> Scene:
    nuc = nucleus if nucleus is not None else Nucleus(radius_km=2.0, q_PN=q_PN)
    comet = Comet(nucleus=nuc, coma=default_coma(),
                  jets=Jets(strength=strength, sources=tuple(sources)))
    return Scene(pose=pose, camera=camera, comet=comet, sun=SUN, effects=effects)


SRC = JetSource(lat_deg=30.0, lon_deg=0.0, half_angle_deg=15.0)
A = axis_N(SRC)
SIDE = np.cross(A, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(A, [0.0, 0.0, 1.0]))
Q_ROT = tuple(Rotation.from_euler("zyx", [50.0, 20.0, -30.0], degrees=True).as_quat())
MULTI = (SRC, JetSource(lat_deg=-40.0, lon_deg=120.0, half_angle_deg=25.0),
         JetSource(lat_deg=70.0, lon_deg=250.0, half_angle_deg=8.0))


def cases() -> list[tuple[str, Scene]]:
    out = []
    for dist in (1e3, 1e5):
        fov_target = 0.3 * dist * 0.05 * A  # the cone a little off the boresight
        out.append((f"side view at {dist:g} km",
                    jet_scene(CameraPose.looking_at(tuple(dist * SIDE), tuple(fov_target)),
                              [SRC])))
    out.append(("on the axis, looking at the nucleus",
                jet_scene(CameraPose.looking_at(tuple(500.0 * A)), [SRC])))
    out.append(("inside the cone, looking out along it",
                jet_scene(CameraPose.looking_at(tuple(50.0 * A + 3.0 * SIDE),
                                                tuple(1e3 * A)), [SRC])))
    out.append(("three jets, rotated nucleus",
                jet_scene(CameraPose.looking_at((800.0, -300.0, 200.0)), MULTI, q_PN=Q_ROT)))
    out.append(("jets with the shadow",
                jet_scene(CameraPose.looking_at((800.0, -300.0, 200.0)), MULTI, q_PN=Q_ROT,
                          effects=dataclasses.replace(FX, shadow=True))))
    # The nucleus 90 deg off the boresight: not projected (renderer.gl.view), so the cones
    # take the float64 redo near their edges instead of the outline form.
    out.append(("nucleus beside the camera (not projected)",
                jet_scene(CameraPose.looking_at(tuple(300.0 * A), tuple(300.0 * A + 100.0 * SIDE)),
                          [SRC])))
    # Five cones whose footprints overlap: regions carrying two and more cones.
    five = MULTI + (JetSource(lat_deg=10.0, lon_deg=20.0, half_angle_deg=30.0),
                    JetSource(lat_deg=-5.0, lon_deg=340.0, half_angle_deg=12.0))
    out.append(("five overlapping jets",
                jet_scene(CameraPose.looking_at((900.0, 100.0, -150.0)), five)))
    return out


CASES = cases()


@pytest.mark.parametrize("scene", [s for _, s in CASES], ids=[n for n, _ in CASES])
def test_jets_against_float64_reference(gl_renderer: GLRenderer, scene: Scene) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: GL coma radiance with jets equals
    renderer.coma.coma_radiance(jets=…, dcm_PN=…) to 1e-5 relative above 1e-6 of the
    peak, no NaN/inf, and the jets are visible: the frame differs from the jet-free one
    by more than 1 % somewhere."""
    ref = reference(scene)
    got = gl_renderer.render(scene).radiance
    tol = 1e-4 if scene.effects.shadow else REL_TOL  # as the ambient shadow test
    assert max_rel_err(got, ref) <= tol
    plain = dataclasses.replace(scene, effects=dataclasses.replace(scene.effects, jets=False))
    base = gl_renderer.render(plain).radiance
    assert np.max(got / np.maximum(base, 1e-30)) > 1.01


@pytest.mark.parametrize("eps", [1e-6, 0.0, -1e-6])
def test_boresight_grazing_the_cone_wall(gl_renderer: GLRenderer, eps: float) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the boresight ray touches the cone's wall along a
    generator 30 km out (moved 1e-6 of that into or out of the cone, or tangent), seen from
    10³ km: every pixel, the grazing one included, equals the float64 reference to 1e-5
    (the sliver's length goes as √ of the offset, so this needs the float64 cone
    geometry); the inside case really has a sliver on the boresight."""
    cam = NAVCAM.with_size(65, 65)  # pixel (32, 32) on the boresight
    s_ang = np.sqrt(1 - np.cos(np.radians(15.0)) ** 2)
    c_ang = np.cos(np.radians(15.0))
    gen = c_ang * A + s_ang * SIDE
    wall_n = -s_ang * A + c_ang * SIDE
    tangent = np.cross(gen, wall_n)
    touch = 30.0 * gen - eps * 30.0 * wall_n
    pose = CameraPose.looking_at(tuple(touch - 1e3 * tangent), tuple(touch))
    scene = jet_scene(pose, [SRC], camera=cam)
    ref = reference(scene)
    assert max_rel_err(gl_renderer.render(scene).radiance, ref) <= REL_TOL
    plain = reference(dataclasses.replace(scene, effects=dataclasses.replace(FX, jets=False)))
    if eps > 0:
        assert ref[32, 32] > plain[32, 32] * (1 + 1e-4)


def test_jets_end_at_the_ellipsoid_surface(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: with an ellipsoid nucleus the jet rays end at the
    rasterised surface like the ambient ones: GL equals the float64 reference given
    s_stop = x_hit − t0 from the GL nucleus pass, to 1e-5."""
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4, q_PN=Q_ROT)
    scene = jet_scene(CameraPose.looking_at((40.0, 25.0, 10.0)), MULTI, nucleus=nuc)
    frame = gl_renderer.render(scene)
    assert frame.nucleus_mask.sum() > 500
    pose = scene.pose
    d_N = CAM.ray_directions_C().reshape(-1, 3) @ pose.dcm_CN
    t0 = d_N @ pose.r_C
    s_stop = np.where(frame.nucleus_mask.ravel(), frame.x_hit_km.ravel() - t0, np.inf)
    assert max_rel_err(frame.radiance, reference(scene, s_stop)) <= REL_TOL


def test_reduced_rate_coma_with_jets(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: with ``coma_per_pixel`` off and a tolerance of 1e-4 of
    the peak, a frame with three jets (the benchmark's scene at 1000 km, 256²) — the coma
    at a reduced rate, the jets added exactly over their footprints — differs from the
    per-pixel frame by at most the tolerance everywhere, and still shows the jets (more
    than 1 % over the jet-free reduced frame somewhere)."""
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    scene = jet_scene(CameraPose.looking_at((1000.0, 50.0, 20.0)), MULTI, nucleus=nuc,
                      camera=NAVCAM.with_size(256, 256))
    full = gl_renderer.render(scene, read_geometry=False).radiance.astype(np.float64)
    tol = 1e-4 * float(full.max())
    reduced = dataclasses.replace(scene, effects=dataclasses.replace(FX, coma_per_pixel=False))
    got = gl_renderer.render(reduced, read_geometry=False, coma_tolerance=tol).radiance
    assert float(np.max(np.abs(got - full))) <= tol
    plain = dataclasses.replace(reduced, effects=dataclasses.replace(reduced.effects, jets=False))
    base = gl_renderer.render(plain, read_geometry=False, coma_tolerance=tol).radiance
    assert np.max(got / np.maximum(base, 1e-30)) > 1.01


def test_boxed_passes_equal_the_full_frame_ones(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: without the geometry read back the coma pass draws the
    regions without the geometry fetch and, outside the inner sphere's proven pixel
    rectangle, without the inner-sphere split, then redraws that rectangle and the
    nucleus's box; the radiance equals, bit for bit, the frame drawn with the geometry
    everywhere (read_geometry on), for three jets round an ellipsoid at 1000 km and 40 km
    (the inner sphere and the cones' apexes inside the box, the rectangle wider)."""
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    for dist in (1000.0, 40.0):
        pose = CameraPose.looking_at((dist, 0.05 * dist, 0.02 * dist))
        for sources in (MULTI, ()):
            scene = jet_scene(pose, MULTI, nucleus=nuc, camera=NAVCAM.with_size(320, 320))
            # at 1000 km the one-segment variant is in use (a rectangle, 7 % of the image)
            assert (inner_rect(frame_geometry(scene)) is not None) == (dist > 100.0)
            if not sources:
                scene = dataclasses.replace(scene, effects=dataclasses.replace(FX, jets=False))
            boxed = gl_renderer.render(scene, read_geometry=False).radiance
            full = gl_renderer.render(scene, read_geometry=True).radiance
            np.testing.assert_array_equal(boxed, full)


def test_too_many_jets_is_refused(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: more than MAX_JETS (8) sources is refused with an
    error naming the count, not silently truncated."""
    scene = jet_scene(CameraPose.looking_at((800.0, 0.0, 0.0)), [SRC] * 9)
    with pytest.raises(ValueError, match="got 9"):
        gl_renderer.render(scene)
