"""Tests of renderer/nucleus_mesh.py and the shipped 67P-like mesh."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from renderer.nucleus import SHIPPED_MESHES, load_mesh
from renderer.nucleus_mesh import (
    SPEC_67P_LIKE,
    Lobe,
    MeshBuildError,
    bilobed_mesh,
    lobe_distance_km,
    shape_field_km,
)

BUILDER = Path(__file__).resolve().parents[1] / "builders" / "build_67p_mesh.py"


@pytest.fixture(scope="module")
def unshifted_mesh():
    """The 67P-like mesh in the spec's frame (not recentred)."""
    return bilobed_mesh(SPEC_67P_LIKE, recentre=False)


def _load_builder():
    spec = importlib.util.spec_from_file_location("build_67p_mesh", BUILDER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_shipped_mesh_is_a_closed_outward_mesh_of_the_right_size():
    """Validation Test Description: the shipped renderer/data/67p_like.obj, loaded as the
    renderer loads it, is watertight and winding-consistent with positive volume (trimesh's
    checks), has 5 000–20 480 faces (the issue's ~5–20 k), and its centre of mass is the
    origin to 1 m (a body frame; uniform density)."""
    mesh = load_mesh("67p-like").mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert 5000 <= len(mesh.faces) <= 20480
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-3)


def test_lobe_extents_against_spec(unshifted_mesh):
    """Validation Test Description: each lobe of the mesh, fitted by least squares with an
    ellipsoid in the lobe's own frame (vertices nearer that lobe, outside the smooth-union
    neck), has full extents within 5 % of DESIGN.md §4: big lobe 4.1 × 3.3 × 1.8 km, small
    lobe 2.6 × 2.3 × 1.8 km."""
    v = np.asarray(unshifted_mesh.vertices)
    d_big = lobe_distance_km(SPEC_67P_LIKE.big, v)
    d_small = lobe_distance_km(SPEC_67P_LIKE.small, v)
    away_from_neck = np.abs(d_big - d_small) > 2 * SPEC_67P_LIKE.blend_km
    for lobe, own, expected in (
        (SPEC_67P_LIKE.big, d_big < d_small, (4.1, 3.3, 1.8)),
        (SPEC_67P_LIKE.small, d_small < d_big, (2.6, 2.3, 1.8)),
    ):
        q = lobe.to_lobe_frame(v[own & away_from_neck])
        # Σ c_i q_i² = 1 with c_i = 1 / a_i²: linear least squares for c.
        c, *_ = np.linalg.lstsq(q**2, np.ones(len(q)), rcond=None)
        extents = 2.0 / np.sqrt(c)
        np.testing.assert_allclose(extents, expected, rtol=0.05)


def test_shipped_file_matches_a_fresh_build_byte_for_byte():
    """Validation Test Description: rebuilding with builders/build_67p_mesh.py gives the
    same SHA-256 as the committed renderer/data/67p_like.obj (reference: the committed
    file, built in another process: the build is deterministic, roughness seeded)."""
    builder = _load_builder()
    text = builder.build_text()
    shipped = SHIPPED_MESHES["67p-like"].read_bytes()
    assert hashlib.sha256(text.encode("utf-8")).hexdigest() == hashlib.sha256(shipped).hexdigest()


def test_mesh_vertices_lie_on_the_implicit_surface(unshifted_mesh):
    """Validation Test Description: every vertex is a zero of the shape field (the surface
    it meshes) to the OBJ's 1 mm rounding: |field| ≤ 2 mm (the field is a distance
    estimate with gradient ≲ 1.5)."""
    field = shape_field_km(SPEC_67P_LIKE, np.asarray(unshifted_mesh.vertices))
    assert np.abs(field).max() <= 2e-3


def test_lobe_distance_zero_on_the_ellipsoid_against_its_equation():
    """Validation Test Description: points on a tilted lobe's ellipsoid (built from the
    ellipsoid equation in the lobe frame) have lobe distance 0 to 1e-12 km; points 1.1×
    and 0.9× as far from the centre are outside (> 0) and inside (< 0)."""
    lobe = Lobe(extents_km=(2.6, 2.3, 1.8), centre_km=(2.0, 0.5, -0.3), tilt_deg=-35.0)
    rng = np.random.default_rng(11)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    q = u * lobe.semi_axes_km  # on the ellipsoid in the lobe frame
    to_body = lambda x: x @ lobe.dcm_PL.T + np.asarray(lobe.centre_km)  # noqa: E731
    np.testing.assert_allclose(lobe_distance_km(lobe, to_body(q)), 0.0, atol=1e-12)
    assert (lobe_distance_km(lobe, to_body(1.1 * q)) > 0).all()
    assert (lobe_distance_km(lobe, to_body(0.9 * q)) < 0).all()


def test_projection_centre_outside_the_shape_is_refused():
    """Validation Test Description: a projection centre outside the shape cannot mesh it
    by radial projection: MeshBuildError saying the centre must lie inside the shape."""
    bad = dataclasses.replace(SPEC_67P_LIKE, projection_centre_km=(9.0, 0.0, 0.0),
                              subdivisions=2)
    with pytest.raises(MeshBuildError, match=r"projection centre \(9.0, 0.0, 0.0\) km must lie"):
        bilobed_mesh(bad)


def test_non_star_shaped_spec_is_refused():
    """Validation Test Description: two lobes far apart joined only by a thin blend, seen
    from inside one lobe, are not star-shaped (some directions cross the surface 3 times):
    MeshBuildError naming the crossing count."""
    bad = dataclasses.replace(
        SPEC_67P_LIKE,
        small=Lobe(extents_km=(2.6, 2.3, 1.8), centre_km=(4.2, 0.0, 0.0)),
        projection_centre_km=(-1.0, 0.0, 0.0),
        roughness_km=0.0,
        subdivisions=2,
    )
    with pytest.raises(MeshBuildError, match=r"not star-shaped .* crosses the surface 3 times"):
        bilobed_mesh(bad)


def test_equivalent_radius_of_shipped_mesh_is_67p_like():
    """Validation Test Description: the shipped mesh's volume-equivalent radius is within
    10 % of 67P's 1.65 km (Jorda et al. 2016: volume 18.8 km³), a sanity anchor that the
    lobes and their overlap add up to a 67P-sized body."""
    volume = load_mesh("67p-like").volume_km3
    radius = (3 * volume / (4 * math.pi)) ** (1 / 3)
    assert radius == pytest.approx(1.65, rel=0.10)
