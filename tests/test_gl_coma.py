"""Validates renderer.gl's coma pass against the float64 reference renderer.coma.coma_radiance.

Hard-case suite (issue 3): camera at 10⁵ km, 10³ km and 10 km; a pixel ray grazing the
limb 1 m outside and 1 m inside the nucleus at each of those ranges; camera inside R_max;
Sun in front of and behind the camera and abeam; K1, K2 at the ends of their range; the
shadow switch. Criterion: max relative error ≤ 1e-5 wherever the reference radiance is
above 1e-6 of the frame's peak, and no non-finite pixel.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.coma import coma_radiance
from renderer.coma_model import default_coma
from renderer.gl.frame import GLRenderer
from renderer.gl.view import inner_radius_km
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, DustBin, Effects, Nucleus, Scene, Sun

pytestmark = pytest.mark.gl

REL_TOL = 1e-5
FLOOR = 1e-6
R_KM = 2.0
CAM = NAVCAM.with_size(96, 96)
CAM_ODD = NAVCAM.with_size(65, 65)  # pixel (32, 32) lies on the boresight
SUN_ABEAM = Sun(s_hat_N=(0.6, 0.8, 0.0))


def reference(scene: Scene, s_stop_km: np.ndarray | None = None) -> np.ndarray:
    cam = scene.camera
    d_N = cam.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    rad = coma_radiance(
        scene.comet.coma,
        scene.sun,
        scene.pose.r_C,
        d_N,
        inner_radius_km(scene.comet.nucleus),
        s_stop_km=s_stop_km,
        shadow=scene.effects.is_on("shadow", False),
    )
    return rad.reshape(cam.height_px, cam.width_px)


def max_rel_err(got: np.ndarray, ref: np.ndarray) -> float:
    assert np.all(np.isfinite(got)), "non-finite pixels in the GL frame"
    m = ref > FLOOR * ref.max()
    return float(np.max(np.abs(got[m].astype(np.float64) - ref[m]) / ref[m]))


def limb_pose(dist_km: float, b_km: float) -> CameraPose:
    """A pose whose boresight ray passes b_km from the nucleus centre (float64 geometry)."""
    y = b_km * dist_km / math.sqrt(dist_km * dist_km - b_km * b_km)
    return CameraPose.looking_at((dist_km, 0.0, 0.0), (0.0, y, 0.0))


def coma_only(scene: Scene) -> Scene:
    return dataclasses.replace(scene, effects=Effects(nucleus=False, stars=False))


def hard_cases() -> list[tuple[str, Scene]]:
    coma = default_coma()
    comet = Comet(nucleus=Nucleus(radius_km=R_KM), coma=coma)
    cases = []
    for dist in (1e5, 1e3, 10.0):
        target = (0.0, 0.0, 0.0) if dist > 20 else (0.0, 2.0005, 0.0)
        cases.append(
            (
                f"range {dist:g} km",
                Scene(pose=CameraPose.looking_at((dist, 0.0, 0.0), target), camera=CAM,
                      comet=comet, sun=SUN_ABEAM),
            )
        )
        for off_m in (1.0, -1.0):
            cases.append(
                (
                    f"limb {off_m:+g} m at {dist:g} km",
                    Scene(pose=limb_pose(dist, R_KM + off_m * 1e-3), camera=CAM_ODD,
                          comet=comet, sun=SUN_ABEAM),
                )
            )
    bounded = Comet(nucleus=Nucleus(radius_km=R_KM), coma=dataclasses.replace(coma, R_max_km=5e3))
    for label, s_hat in (("in front", (1.0, 0.0, 0.0)), ("behind", (-1.0, 0.0, 0.0))):
        # Sun in front of the camera: camera between Sun and nucleus looks away from it.
        cases.append(
            (
                f"inside R_max, Sun {label}",
                Scene(pose=CameraPose.looking_at((1e3, 100.0, 0.0)), camera=CAM,
                      comet=bounded, sun=Sun(s_hat_N=s_hat)),
            )
        )
    cases.append(
        (
            "inside R_max looking outwards",
            Scene(pose=CameraPose.looking_at((1e3, 0.0, 0.0), (2e3, 10.0, 0.0)), camera=CAM,
                  comet=bounded, sun=SUN_ABEAM),
        )
    )
    for K1, K2 in ((1.0, 0.0), (-1.0, 0.0), (2.0, 1.0), (-2.0, 1.0)):
        c = Coma(bins=(DustBin(radius_um=10.0, C_km_inv=1e9, K1=K1, K2=K2),))
        cases.append(
            (
                f"K1={K1:g} K2={K2:g}",
                Scene(pose=CameraPose.looking_at((1e4, 0.0, 0.0)), camera=CAM,
                      comet=Comet(coma=c), sun=Sun(s_hat_N=(0.0, 1.0, 0.0))),
            )
        )
    return cases


CASES = hard_cases()


@pytest.mark.parametrize("scene", [s for _, s in CASES], ids=[n for n, _ in CASES])
def test_coma_radiance_against_float64_reference(gl_renderer: GLRenderer, scene: Scene) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the GL coma radiance of every pixel equals
    renderer.coma.coma_radiance (float64 closed form) to 1e-5 relative wherever the
    reference is above 1e-6 of the frame's peak, with no NaN/inf pixel, for one case of
    the hard-case suite (far/mid/close range, limb ± 1 m, inside R_max, Sun in
    front/behind, K1/K2 extremes)."""
    frame = gl_renderer.render(coma_only(scene))
    assert max_rel_err(frame.radiance, reference(scene)) <= REL_TOL


def test_limb_grazing_pixel_sits_on_the_limb(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the limb cases really graze: the boresight pixel's
    radiance 1 m inside the limb (ray cut at the surface) is 0.5–0.7 of the one 1 m
    outside (full column), both from the float64 reference and from GL (to 1e-5)."""
    out_s = coma_only(Scene(pose=limb_pose(1e5, R_KM + 1e-3), camera=CAM_ODD, sun=SUN_ABEAM,
                            comet=Comet(coma=default_coma())))
    in_s = dataclasses.replace(out_s, pose=limb_pose(1e5, R_KM - 1e-3))
    ref_out, ref_in = reference(out_s)[32, 32], reference(in_s)[32, 32]
    assert 0.5 < ref_in / ref_out < 0.7
    got_in = float(gl_renderer.render(in_s).radiance[32, 32])
    assert abs(got_in - ref_in) <= REL_TOL * ref_in


@pytest.mark.parametrize("s_hat", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)])
def test_shadowed_coma_against_float64_reference(gl_renderer: GLRenderer, s_hat) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: with the nucleus shadow on, GL matches
    coma_radiance(shadow=True) to 1e-4 relative (above 1e-6 of the peak). The looser
    tolerance: the shadow cylinder's edges come from a float32 quadratic whose roots
    move by ~1e-7 km, and pixels whose rays graze the cylinder carry that error."""
    scene = coma_only(Scene(pose=CameraPose.looking_at((1e3, 100.0, 0.0)), camera=CAM,
                            comet=Comet(coma=default_coma()), sun=Sun(s_hat_N=s_hat),
                            effects=Effects(shadow=True)))
    scene = dataclasses.replace(scene, effects=Effects(nucleus=False, shadow=True))
    assert max_rel_err(gl_renderer.render(scene).radiance, reference(scene)) <= 1e-4


def test_mesh_surface_ends_the_rays(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: for an ellipsoid nucleus the coma rays end at the
    rasterised surface: GL equals the float64 reference given s_stop = x_hit − t0 from
    the GL nucleus pass (float64 conversion of the read-back hit coordinate), to 1e-5."""
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    pose = CameraPose.looking_at((60.0, 5.0, 3.0))
    scene = Scene(pose=pose, camera=CAM, comet=Comet(nucleus=nuc, coma=default_coma()),
                  sun=SUN_ABEAM, effects=Effects(nucleus=False, stars=False))
    frame = gl_renderer.render(scene)
    assert frame.nucleus_mask.sum() > 500
    d_N = CAM.ray_directions_C().reshape(-1, 3) @ pose.dcm_CN
    t0 = d_N @ pose.r_C
    s_stop = np.where(frame.nucleus_mask.ravel(), frame.x_hit_km.ravel() - t0, np.inf)
    assert max_rel_err(frame.radiance, reference(scene, s_stop)) <= REL_TOL


def test_boxed_fast_path_equals_full_frame(gl_renderer: GLRenderer) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: the fast path (read_geometry=False: the nucleus's
    target cleared, drawn and fetched only inside its pixel box) gives the same radiance
    as the full-frame path (to 1e-6 relative of the peak) for an ellipsoid nucleus with coma
    and stars, on a frame that follows one with the nucleus elsewhere in the image, so
    nothing left outside the new box from the old frame leaks in."""
    from renderer.gl.star_pass import StarSplats

    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    comet = Comet(nucleus=nuc, coma=default_coma())
    stars = StarSplats.of([10.3, 50.7, 80.1], [20.2, 47.5, 70.9], [1e-13, 2e-13, 5e-14])
    first = Scene(pose=CameraPose.looking_at((60.0, 5.0, 3.0), (0.0, 4.0, 3.0)), camera=CAM,
                  comet=comet, sun=SUN_ABEAM, effects=Effects(stars=True))
    second = dataclasses.replace(first, pose=CameraPose.looking_at((60.0, 5.0, 3.0),
                                                                   (0.0, -3.0, -2.0)))
    gl_renderer.render(first, stars=stars, read_geometry=False)
    fast = gl_renderer.render(second, stars=stars, read_geometry=False).radiance
    full = gl_renderer.render(second, stars=stars).radiance
    assert np.all(np.isfinite(fast))
    assert np.max(np.abs(fast - full)) <= 1e-6 * full.max()
    assert (full > 0).all()
