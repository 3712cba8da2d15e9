"""Tests of renderer/nucleus.py: intersection, photometry, images, flux-equivalent disc."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_mpmath import quadric_first_root_mp as _mp_first_root
from scipy import integrate
from scipy.spatial.transform import Rotation
from scipy.special import roots_legendre

from renderer.nucleus import (
    NucleusMeshError,
    equivalent_radius_km,
    intersect,
    load_mesh,
    render_nucleus,
)
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import (
    NAVCAM,
    CameraIntrinsics,
    CameraPose,
    Comet,
    Effects,
    Nucleus,
    Scene,
    Sun,
)

M = 1e-3  # [km] one metre
E_SUN = solar_irradiance_W_m2_nm(1.0)


# --------------------------------------------------------------------------- references


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _ls(mu0, mu, alpha, p):
    """Lommel–Seeliger I/F written out independently (textbook form, β = 0)."""
    return 2 * p * mu0 / (mu0 + mu)


def _lambert(mu0, mu, alpha, p):
    """Lambert I/F with normal albedo 3p/2 (geometric albedo p for a sphere)."""
    return 1.5 * p * mu0


def _reference_flux(law, radius_km, range_km, alpha_rad, p) -> float:
    """Irradiance [W m⁻² nm⁻¹] of a sphere seen from (0, 0, range) with the Sun at phase α,
    by scipy dblquad of L μ dA / distance² over the visible hemisphere cap, parallax
    included (camera at a finite distance)."""
    s_hat = np.array([math.sin(alpha_rad), 0.0, math.cos(alpha_rad)])
    cam = np.array([0.0, 0.0, range_km])
    theta_v = math.acos(radius_km / range_km)

    def integrand(theta: float, phi: float) -> float:
        n = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                      math.cos(theta)])
        v = cam - radius_km * n
        dist = float(np.linalg.norm(v))
        e = v / dist
        mu, mu0 = float(n @ e), float(n @ s_hat)
        if mu <= 0 or mu0 <= 0:
            return 0.0
        radiance = law(mu0, mu, 0.0, p) * E_SUN / math.pi
        return radiance * mu * radius_km**2 * math.sin(theta) / dist**2

    value, _ = integrate.dblquad(integrand, 0.0, 2 * math.pi, 0.0, theta_v, epsrel=1e-7)
    return value


def _scene(nucleus: Nucleus, range_km: float, alpha_deg: float = 0.0, camera=NAVCAM,
           effects: Effects | None = None) -> Scene:
    alpha = math.radians(alpha_deg)
    return Scene(
        pose=CameraPose.looking_at((0.0, 0.0, range_km)),
        camera=camera,
        sun=Sun(s_hat_N=(math.sin(alpha), 0.0, math.cos(alpha))),
        comet=Comet(nucleus=nucleus),
        effects=effects or Effects(),
    )


def _narrow_camera(disc_px: float, radius_km: float, range_km: float, size: int = 96):
    """A test camera whose pixel makes the sphere ``disc_px`` pixels across."""
    ifov = 2 * radius_km / range_km / disc_px
    return CameraIntrinsics(width_px=size, height_px=size, focal_length_mm=13e-3 / ifov)


# --------------------------------------------------------------------------- intersection
# The sphere at 10⁵ km / 10 km and limb ± 1 m, and the ellipsoid's limb ± 1 m, against mpmath:
# tests/stability/test_stability_renderer.py.


@settings(deadline=None, max_examples=60)
@given(
    range_km=st.floats(9.0, 2e5),
    direction=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
    aim=st.tuples(*[st.floats(-12, 12)] * 3),
    quat=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1),
)
def test_ellipsoid_intersection_against_mpmath(range_km, direction, aim, quat):
    """Validation Test Description: a rotated Halley ellipsoid (semi-axes 8, 4, 4 km) from
    hypothesis-drawn camera positions (9 km to 2·10⁵ km) and aim points. Reference: the
    body-frame quadratic Σ (o_i + s d_i)² / a_i² = 1 solved at 40 digits with mpmath.
    Hit/miss agree away from tangency (|b_unit − 1| > 1e-9), distance to 1e-10 relative,
    normal parallel to the ellipsoid gradient at the hit to 1e-9."""
    q = _unit(quat)
    nucleus = Nucleus(shape="ellipsoid", semi_axes_km=(8.0, 4.0, 4.0), q_PN=tuple(q))
    o = range_km * _unit(direction)
    d = _unit(np.asarray(aim) - o)[None, :]
    s, normal = intersect(nucleus, o, d)
    dcm_PN = Rotation.from_quat(q).as_matrix()
    a = np.array([8.0, 4.0, 4.0])
    ref = _mp_first_root(dcm_PN @ o, dcm_PN @ d[0], a)
    # Skip only the measure-zero tangent case, where float64 cannot decide either way.
    o_u, d_u = dcm_PN @ o / a, _unit(dcm_PN @ d[0] / a)
    b_unit = np.linalg.norm(o_u - (o_u @ d_u) * d_u)
    if abs(b_unit - 1.0) < 1e-9:
        return
    assert np.isfinite(s[0]) == np.isfinite(ref)
    if np.isfinite(ref):
        assert s[0] == pytest.approx(ref, rel=1e-10)
        p_P = dcm_PN @ (o + ref * d[0])
        grad_N = dcm_PN.T @ _unit(p_P / a**2)
        np.testing.assert_allclose(normal[0], grad_N, atol=1e-9)


def test_mesh_intersection_against_trimesh_intersects_location():
    """Validation Test Description: the shipped 67P-like mesh, rotated by q_PN, hit by a
    bundle of oblique rays from a camera at 10⁵ km. Reference: trimesh's own
    ``intersects_location`` on the mesh transformed into N (first hit per ray, rays
    starting at 60 km so its float64 stays exact). Hit/miss must agree and the hit
    distance to 1e-6 km (1 mm); the normal is the hit facet's normal to 1e-9."""
    q = _unit([0.2, -0.4, 0.3, 0.8])
    nucleus = Nucleus(shape="mesh", mesh="67p-like", q_PN=tuple(q))
    model = load_mesh("67p-like")
    dcm_PN = Rotation.from_quat(q).as_matrix()
    mesh_N = trimesh.Trimesh(model.mesh.vertices @ dcm_PN, model.mesh.faces, process=False)
    rng = np.random.default_rng(3)
    o = 1e5 * _unit([0.5, 0.6, -0.62])
    aims = rng.uniform(-2.5, 2.5, (80, 3))
    d = np.array([_unit(t - o) for t in aims])
    s, normal = intersect(nucleus, o, d)
    start = o + (np.linalg.norm(o) - 60.0) * d  # 60 km from the nucleus along each ray
    loc, ray, tri = mesh_N.ray.intersects_location(start, d, multiple_hits=False)
    ref = np.full(len(d), np.inf)
    ref[ray] = (np.linalg.norm(o) - 60.0) + np.einsum("ij,ij->i", loc - start[ray], d[ray])
    np.testing.assert_array_equal(np.isfinite(s), np.isfinite(ref))
    assert np.isfinite(s).sum() > 15  # the bundle really hits the body
    hit = np.isfinite(ref)
    np.testing.assert_allclose(s[hit], ref[hit], rtol=0, atol=1e-6)
    ref_normal = np.zeros_like(normal)
    ref_normal[ray] = mesh_N.face_normals[tri]
    np.testing.assert_allclose(normal[hit], ref_normal[hit], atol=1e-9)


def test_icosphere_mesh_against_analytic_sphere(tmp_path):
    """Validation Test Description: an icosphere mesh (subdivision 4, R = 2 km) written to
    OBJ and loaded as a mesh nucleus vs the analytic sphere, camera at 1000 km. Reference:
    the closed-form sphere hit. Tolerance: the facets' sagitta, 5 m along the ray for
    impact parameters < 0.9 R; normals within 2.5°; the volume-equivalent radius within
    0.5 % of R (the polyhedron is inscribed)."""
    path = tmp_path / "sphere.obj"
    trimesh.creation.icosphere(subdivisions=4, radius=2.0).export(path)
    mesh_nucleus = Nucleus(shape="mesh", mesh=str(path))
    sphere = Nucleus(shape="sphere", radius_km=2.0)
    o = np.array([0.0, 600.0, 800.0])
    rng = np.random.default_rng(5)
    aims = rng.uniform(-1.8, 1.8, (300, 3))
    d = np.array([_unit(t - o) for t in aims])
    s_mesh, n_mesh = intersect(mesh_nucleus, o, d)
    s_ref, n_ref = intersect(sphere, o, d)
    b = np.linalg.norm(np.cross(o, d), axis=1)
    inner = b < 1.8
    assert np.isfinite(s_mesh[inner]).all()
    np.testing.assert_allclose(s_mesh[inner], s_ref[inner], rtol=0, atol=5 * M)
    cos_angle = np.einsum("ij,ij->i", n_mesh[inner], n_ref[inner])
    assert cos_angle.min() > math.cos(math.radians(2.5))
    assert not np.isfinite(s_mesh[b > 2.0]).any()
    assert equivalent_radius_km(mesh_nucleus) == pytest.approx(2.0, rel=5e-3)


def test_equivalent_radius_against_closed_forms():
    """Validation Test Description: volume-equivalent radius: the sphere's own radius, and
    for the Halley ellipsoid (8, 4, 4) km the closed form (a b c)^(1/3) = 128^(1/3) km, to
    1e-12 relative."""
    assert equivalent_radius_km(Nucleus(shape="sphere", radius_km=2.5)) == 2.5
    halley = Nucleus(shape="ellipsoid", semi_axes_km=(8.0, 4.0, 4.0))
    assert equivalent_radius_km(halley) == pytest.approx(128.0 ** (1 / 3), rel=1e-12)


# --------------------------------------------------------------------------- photometry


@pytest.mark.parametrize(
    ("shading", "weight"), [("lommel-seeliger", 0.5), ("lunar-lambert", 0.3),
                            ("lunar-lambert", 0.0)]
)
def test_geometric_albedo_at_opposition_against_definition(shading, weight):
    """Validation Test Description: a sphere (R = 2 km, p = 0.05) at exact opposition, 10⁵ km
    away (parallax 2e-5 rad), rendered 50 px across. Reference: the definition of geometric
    albedo, F = p · πR²/Δ² · E_sun/π. Tolerance 1 % (Lommel–Seeliger and Lunar–Lambert for
    L = 0.3 and the pure-Lambert limit L = 0)."""
    radius, range_km = 2.0, 1e5
    nucleus = Nucleus(shape="sphere", radius_km=radius, shading=shading,
                      lunar_lambert_L=weight, phase_coeff_mag_deg=0.0)
    scene = _scene(nucleus, range_km, camera=_narrow_camera(50.0, radius, range_km))
    image = render_nucleus(scene)
    expected = nucleus.albedo * math.pi * radius**2 / range_km**2 * E_SUN / math.pi
    assert image.resolved
    assert image.flux_W_m2_nm == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("alpha_deg", [30.0, 60.0, 90.0, 120.0])
def test_lunar_lambert_lambert_limit_against_lambert_phase_integral(alpha_deg):
    """Validation Test Description: Lunar–Lambert with L = 0 is a Lambert sphere; its
    disc-integrated flux at phase α relative to opposition is the Lambert phase integral
    Φ(α) = [sin α + (π − α) cos α] / π (Russell 1916). Sphere 10⁵ km away, 60 px across.
    Tolerance 1 % of the opposition flux."""
    radius, range_km = 2.0, 1e5
    nucleus = Nucleus(shape="sphere", radius_km=radius, shading="lunar-lambert",
                      lunar_lambert_L=0.0, phase_coeff_mag_deg=0.0)
    camera = _narrow_camera(60.0, radius, range_km, size=100)
    f0 = render_nucleus(_scene(nucleus, range_km, 0.0, camera)).flux_W_m2_nm
    fa = render_nucleus(_scene(nucleus, range_km, alpha_deg, camera)).flux_W_m2_nm
    alpha = math.radians(alpha_deg)
    phi = (math.sin(alpha) + (math.pi - alpha) * math.cos(alpha)) / math.pi
    assert fa / f0 == pytest.approx(phi, abs=0.01)


@pytest.mark.parametrize(
    ("shading", "law", "alpha_deg", "range_km"),
    [("lommel-seeliger", _ls, 40.0, 1000.0), ("lommel-seeliger", _ls, 100.0, 50.0),
     ("lunar-lambert", _lambert, 70.0, 200.0)],
)
def test_disc_flux_against_dblquad_with_parallax(shading, law, alpha_deg, range_km):
    """Validation Test Description: disc-integrated irradiance of a sphere (R = 2 km) at
    phase α from a camera at a finite range (1000, 200, 50 km: the camera sees less than a
    hemisphere and μ0 ≠ μ at opposition). Reference: scipy dblquad of L μ dA / r² over the
    visible cap, with the photometric law written out independently in the test. Tolerance
    0.5 %."""
    radius = 2.0
    weight = 0.0 if shading == "lunar-lambert" else 0.5
    nucleus = Nucleus(shape="sphere", radius_km=radius, shading=shading,
                      lunar_lambert_L=weight, phase_coeff_mag_deg=0.0)
    camera = _narrow_camera(80.0, radius, range_km, size=128)
    image = render_nucleus(_scene(nucleus, range_km, alpha_deg, camera))
    expected = _reference_flux(law, radius, range_km, math.radians(alpha_deg), nucleus.albedo)
    assert image.flux_W_m2_nm == pytest.approx(expected, rel=5e-3)


def test_phase_coefficient_against_magnitude_law():
    """Validation Test Description: with β = 0.04 mag/deg the flux at α = 50° is
    10^(−0.4 · 0.04 · 50) times the β = 0 flux (the linear phase law, by definition).
    Sphere at 10⁶ km: α varies by ±R/Δ = ±2e-6 rad across the disc, f(α) by ±4e-6, so
    the tolerance is 1e-5."""
    nucleus0 = Nucleus(shape="sphere", radius_km=2.0, phase_coeff_mag_deg=0.0)
    nucleus1 = Nucleus(shape="sphere", radius_km=2.0, phase_coeff_mag_deg=0.04)
    camera = _narrow_camera(30.0, 2.0, 1e6, size=48)
    f0 = render_nucleus(_scene(nucleus0, 1e6, 50.0, camera)).flux_W_m2_nm
    f1 = render_nucleus(_scene(nucleus1, 1e6, 50.0, camera)).flux_W_m2_nm
    assert f1 / f0 == pytest.approx(10 ** (-0.4 * 0.04 * 50.0), rel=1e-5)


# --------------------------------------------------------------------------- images


def test_depth_and_mask_against_range_minus_radius():
    """Validation Test Description: sphere R = 2 km, 1000 km on the boresight of an odd-sized
    camera (the centre pixel's ray is the boresight). Reference: its depth is Δ − R exactly
    (to 1e-9 km); pixels outside the projected radius + 1 px have depth inf and no mask;
    pixels 1 px inside it are masked with finite depth."""
    camera = CameraIntrinsics(width_px=63, height_px=63)
    scene = _scene(Nucleus(shape="sphere", radius_km=2.0), 1000.0, 20.0, camera)
    image = render_nucleus(scene)
    assert image.depth_km[31, 31] == pytest.approx(998.0, abs=1e-9)
    rows, cols = np.indices(image.depth_km.shape)
    r_px = np.hypot(rows - 31, cols - 31)
    disc_px = math.asin(2.0 / 1000.0) / camera.ifov_rad
    assert np.isinf(image.depth_km[r_px > disc_px + 1]).all()
    assert not image.mask[r_px > disc_px + 1].any()
    assert np.isfinite(image.depth_km[r_px < disc_px - 1]).all()
    assert image.mask[r_px < disc_px - 1].all()


def test_flux_equivalent_disc_preserves_flux_across_threshold():
    """Validation Test Description: a sphere (R = 2 km, α = 30°) on a 1024-pitch NAVCAM
    (128² crop) at ranges straddling the 1.5 px resolved/unresolved switch (bounding
    diameter 1.9 … 1.1 px). Reference: scipy dblquad disc flux (Lommel–Seeliger written
    out in the test). Each render within 1 %; the switch happens where it should; the
    forced-resolved and unresolved renders at one range agree within 1 %."""
    nucleus = Nucleus(shape="sphere", radius_km=2.0, phase_coeff_mag_deg=0.0)
    camera = CameraIntrinsics(width_px=128, height_px=128)
    threshold_range = 4.0 / (1.5 * camera.ifov_rad)
    for factor in (0.8, 0.95, 1.05, 1.3):
        range_km = factor * threshold_range
        image = render_nucleus(_scene(nucleus, range_km, 30.0, camera))
        assert image.resolved == (factor < 1.0)
        expected = _reference_flux(_ls, 2.0, range_km, math.radians(30.0), nucleus.albedo)
        assert image.flux_W_m2_nm == pytest.approx(expected, rel=0.01)
        assert image.radiance.sum() * camera.ifov_rad**2 == pytest.approx(image.flux_W_m2_nm)
    range_km = 0.95 * threshold_range
    resolved = render_nucleus(_scene(nucleus, range_km, 30.0, camera), unresolved_below_px=0.0)
    disc = render_nucleus(_scene(nucleus, range_km, 30.0, camera), unresolved_below_px=10.0)
    assert resolved.resolved and not disc.resolved
    assert disc.flux_W_m2_nm == pytest.approx(resolved.flux_W_m2_nm, rel=0.01)


def test_forced_disc_keeps_flux_and_photocentre_of_resolved_render():
    """Validation Test Description: effects.nucleus_mesh = False on a resolved sphere
    (25 px across, α = 60°) and on the 67P-like mesh (unresolved at 2·10⁵ km). Reference:
    the resolved render of the same scene: flux within 1 % and photocentre within 0.1 px;
    the image centroid of the deposited footprint equals the reported photocentre to
    0.02 px, and the footprint is masked."""
    camera = CameraIntrinsics(width_px=64, height_px=64)
    nucleus = Nucleus(shape="sphere", radius_km=2.0)
    range_km = 4.0 / (25.0 * camera.ifov_rad)
    resolved = render_nucleus(_scene(nucleus, range_km, 60.0, camera))
    disc = render_nucleus(
        _scene(nucleus, range_km, 60.0, camera, effects=Effects(nucleus_mesh=False))
    )
    assert resolved.resolved and not disc.resolved
    assert disc.flux_W_m2_nm == pytest.approx(resolved.flux_W_m2_nm, rel=0.01)
    np.testing.assert_allclose(disc.centroid_px, resolved.centroid_px, atol=0.1)
    rows, cols = np.indices(disc.radiance.shape)
    total = disc.radiance.sum()
    image_centroid = ((cols * disc.radiance).sum() / total, (rows * disc.radiance).sum() / total)
    np.testing.assert_allclose(image_centroid, disc.centroid_px, atol=0.02)
    assert disc.mask[disc.radiance > 0].all()


def test_unresolved_mesh_flux_and_photocentre_against_fine_resolved_render():
    """Validation Test Description: the 67P-like mesh, α ≈ 60°, shadows on, unresolved
    (bounding diameter 1.3 px on a 32² camera). References: (1) the resolved render of the
    same scene (unresolved_below_px = 0, silhouette supersampled ≥ 128 samples across):
    flux within 1 %; (2) the resolved render on a camera with 8× finer pixels (the nucleus
    10 px across, so pixel-phase bias is negligible), its centroid mapped back to the coarse
    pixels: photocentre within 0.02 px. The deposited footprint's image centroid equals the
    reported photocentre to 1e-9 px (bilinear splat)."""
    nucleus = Nucleus(shape="mesh", mesh="67p-like")
    r_b = load_mesh("67p-like").bounding_radius_km
    range_km = 2 * r_b / (1.3 * CameraIntrinsics().ifov_rad)

    def scene(k: int) -> Scene:
        camera = CameraIntrinsics(width_px=32 * k, height_px=32 * k, pixel_pitch_um=13.0 / k)
        return Scene(
            pose=CameraPose.looking_at(tuple(range_km * _unit([0.3, -0.8, 0.5]))),
            camera=camera,
            sun=Sun(s_hat_N=tuple(_unit([0.9, -0.4, 0.2]))),
            comet=Comet(nucleus=nucleus),
        )

    unresolved = render_nucleus(scene(1))
    resolved = render_nucleus(scene(1), unresolved_below_px=0.0)
    fine = render_nucleus(scene(8))
    assert resolved.resolved and fine.resolved and not unresolved.resolved
    assert unresolved.flux_W_m2_nm == pytest.approx(resolved.flux_W_m2_nm, rel=0.01)
    assert unresolved.flux_W_m2_nm == pytest.approx(fine.flux_W_m2_nm, rel=0.01)
    fine_centroid = (np.asarray(fine.centroid_px) - (8 * 32 - 1) / 2) / 8 + (32 - 1) / 2
    np.testing.assert_allclose(unresolved.centroid_px, fine_centroid, atol=0.02)
    rows, cols = np.indices(unresolved.radiance.shape)
    total = unresolved.radiance.sum()
    image_centroid = ((cols * unresolved.radiance).sum() / total,
                      (rows * unresolved.radiance).sum() / total)
    np.testing.assert_allclose(image_centroid, unresolved.centroid_px, atol=1e-9)


def test_nucleus_effect_off_and_nucleus_behind_camera_give_empty_images():
    """Validation Test Description: effects.nucleus = False, and a nucleus behind the camera
    (reference: nothing is in view), give zero radiance, inf depth, an empty mask and NaN
    centroid."""
    camera = CameraIntrinsics(width_px=32, height_px=32)
    nucleus = Nucleus(shape="sphere", radius_km=2.0)
    off = render_nucleus(_scene(nucleus, 500.0, 0.0, camera, effects=Effects(nucleus=False)))
    behind_pose = CameraPose.looking_at((0.0, 0.0, 5e5), target_N_km=(0.0, 0.0, 1e6))
    behind = render_nucleus(Scene(pose=behind_pose, camera=camera, comet=Comet(nucleus=nucleus)))
    for image in (off, behind):
        assert image.flux_W_m2_nm == 0.0 and not image.mask.any()
        assert np.isinf(image.depth_km).all() and np.isnan(image.centroid_px).all()


# --------------------------------------------------------------------------- bad input


def test_missing_mesh_file_error_names_the_path(tmp_path):
    """Validation Test Description: a mesh path that does not exist raises NucleusMeshError
    whose message names the path and the shipped shapes."""
    path = tmp_path / "no_such_nucleus.obj"
    with pytest.raises(NucleusMeshError, match="no_such_nucleus.obj does not exist") as err:
        equivalent_radius_km(Nucleus(shape="mesh", mesh=str(path)))
    assert "67p-like" in str(err.value)


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [("garbage.obj", "this is not a mesh\n", "is not a triangle mesh"),
     ("garbage.xyz", "1 2 3\n", "is not a triangle mesh"),
     ("broken.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 9\n"
      "property float x\nend_header\n\x00", "could not be read"),
     ("open.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
      "v 2 2 2\nf 1 2 5\n", "not watertight"),
     ("inside_out.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 4 2\nf 1 3 4\n"
      "f 2 4 3\n", "inward-facing")],
)
def test_bad_mesh_file_error_names_the_path(tmp_path, name, content, expected):
    """Validation Test Description: a file that is not a readable, closed, outward-facing
    triangle mesh raises NucleusMeshError naming the path and what is wrong."""
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(NucleusMeshError, match=expected) as err:
        load_mesh(str(path))
    assert str(path) in str(err.value)


def test_bad_ray_directions_are_refused():
    """Validation Test Description: ray directions of the wrong shape or zero length raise
    ValueError saying what shape/values were expected."""
    nucleus = Nucleus(shape="sphere", radius_km=2.0)
    with pytest.raises(ValueError, match=r"shape \(n, 3\), got \(2, 2\)"):
        intersect(nucleus, np.zeros(3) + 10, np.ones((2, 2)))
    with pytest.raises(ValueError, match="non-zero"):
        intersect(nucleus, np.zeros(3) + 10, np.zeros((1, 3)))


def test_mesh_loading_is_cached_per_path():
    """Validation Test Description: loading the shipped mesh by name and by its path gives
    the very same cached object (functools.lru_cache on the resolved path), so a render
    never re-parses the OBJ."""
    by_name = load_mesh("67p-like")
    assert load_mesh("67p-like") is by_name
    assert load_mesh(str(by_name.path)) is by_name


def _limb_pixel_mean(radiance, rho, cx, cy, i, j, n=32):
    """[W m⁻² sr⁻¹ nm⁻¹] the area mean over pixel (row i, column j) of ``radiance(u, v)``
    inside the circle of radius ``rho`` px about (cx, cy): Gauss–Legendre (scipy) in u over
    the pieces between the circle's crossings of the pixel's edges, and in v between the
    pixel's edges and the circle (the integrand is smooth on each piece)."""
    x, w = roots_legendre(n)
    cuts = {j - 0.5, j + 0.5, cx - rho, cx + rho}
    for v_edge in (i - 0.5, i + 0.5):
        h = rho * rho - (v_edge - cy) ** 2
        if h > 0:
            cuts |= {cx - math.sqrt(h), cx + math.sqrt(h)}
    cuts = sorted(c for c in cuts if j - 0.5 <= c <= j + 0.5)
    total = 0.0
    for a, b in zip(cuts[:-1], cuts[1:], strict=False):
        u = (a + b) / 2 + (b - a) / 2 * x
        half = np.sqrt(np.maximum(rho * rho - (u - cx) ** 2, 0.0))
        lo = np.maximum(i - 0.5, cy - half)
        hi = np.maximum(np.minimum(i + 0.5, cy + half), lo)
        v = (lo + hi)[:, None] / 2 + (hi - lo)[:, None] / 2 * x[None, :]
        inner = (radiance(np.broadcast_to(u[:, None], v.shape), v) * w).sum(axis=1)
        total += float((inner * (hi - lo) / 2 * w).sum() * (b - a) / 2)
    return total


def test_limb_pixels_against_area_quadrature():
    """Validation Test Description: the silhouette pixels of a sphere (R = 2 km, 60 px
    across, 200 km, Lommel–Seeliger, phase 30°) are pixel-area means. Reference: each
    pixel's radiance integrated over the part of its square inside the limb (an exact
    circle about the principal point: the sphere is on the boresight), by Gauss–Legendre
    quadrature on the pieces where the integrand is smooth, the radiance written out in the
    test (ray–sphere quadratic, the LS law). Tolerances: the reference averages ss × ss =
    4 × 4 rays, whose coverage of a straight edge is off by at most 1/(2 ss) of the pixel:
    each pixel within 1/8 of the peak radiance; the errors average out along the limb, so
    the limb's summed radiance within 1e-3 (measured 3e-4; 32 vs 48 nodes agree to 1e-5)."""
    radius, range_km, alpha = 2.0, 200.0, math.radians(30.0)
    nucleus = Nucleus(shape="sphere", radius_km=radius, phase_coeff_mag_deg=0.0)
    camera = _narrow_camera(60.0, radius, range_km)
    scene = _scene(nucleus, range_km, 30.0, camera)
    image = render_nucleus(scene).radiance
    f = camera.fx_px
    cx, cy = camera.principal_point_px
    dcm = np.asarray(scene.pose.dcm_CN)
    o = np.array([0.0, 0.0, range_km])
    s_hat = np.array([math.sin(alpha), 0.0, math.cos(alpha)])

    def radiance(u, v):
        d = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], axis=-1) @ dcm
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        b = d @ o
        t = -b - np.sqrt(np.maximum(b * b - (o @ o - radius**2), 0.0))
        n = (o + t[..., None] * d) / radius
        mu0, mu = n @ s_hat, -np.einsum("...i,...i", n, d)
        lit = (mu0 > 0) & (mu > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            i_f = np.where(lit, _ls(mu0, mu, 0.0, nucleus.albedo), 0.0)
        return i_f * E_SUN / math.pi

    rho = f * math.tan(math.asin(radius / range_km))
    rows, cols = np.indices(image.shape)
    limb = np.abs(np.hypot(cols - cx, rows - cy) - rho) < 0.75  # every partly covered pixel
    want = np.array([_limb_pixel_mean(radiance, rho, cx, cy, i, j)
                     for i, j in zip(*np.nonzero(limb), strict=True)])
    got = image[limb]
    assert limb.sum() > 300
    assert np.max(np.abs(got - want)) <= image.max() / 8
    assert abs(got.sum() / want.sum() - 1) <= 1e-3
