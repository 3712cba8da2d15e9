"""Tests of renderer/ray_mesh.py against trimesh's ray–triangle intersector.

The reference is ``trimesh.ray.ray_triangle.RayMeshIntersector`` (plane–line intersection
plus a barycentric containment test, r-tree broad phase), run on the same rays and the same
rotated mesh. Two exact intersectors may legitimately disagree only on measure-zero ties: a
ray through a shared edge or vertex hits every face there at the same t, and each picks
one. Such rays must hit a face sharing a vertex with the reference's face, at the same t.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from trimesh.ray.ray_triangle import RayMeshIntersector

from renderer.nucleus import _frame_with_z, load_mesh
from renderer.ray_mesh import RayMeshGrid

T_TOL_KM = 1e-9  # 1 µm: far below any pixel footprint, far above float64 rounding here
MAX_TIES_PER_10K = 5  # edge/vertex ties: measure zero, a few by rounding at most


@pytest.fixture(scope="module")
def mesh() -> trimesh.Trimesh:
    return load_mesh("67p-like").mesh


def _reference(
    mesh_V: trimesh.Trimesh, o: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's first hit per ray: face (−1 for a miss) and t along the unit d (inf)."""
    tri, ray, loc = RayMeshIntersector(mesh_V).intersects_id(
        o, d, multiple_hits=False, return_locations=True
    )
    face = np.full(len(d), -1, dtype=np.int64)
    t = np.full(len(d), np.inf)
    if len(ray):
        face[ray] = tri
        t[ray] = np.einsum("ij,ij->i", loc - o[ray], d[ray])
    return face, t


def _assert_matches_reference(
    mesh_V: trimesh.Trimesh, o: np.ndarray, d: np.ndarray, min_hits: int
) -> None:
    """Same hit/miss, same face except ties (then a face sharing a vertex), same t."""
    face, t = RayMeshGrid(mesh_V.vertices, mesh_V.faces).first_hits(o, d)
    ref_face, ref_t = _reference(mesh_V, o, d)
    np.testing.assert_array_equal(face >= 0, ref_face >= 0)
    hit = face >= 0
    assert hit.sum() >= min_hits  # the bundle really exercises the mesh
    np.testing.assert_allclose(t[hit], ref_t[hit], rtol=0, atol=T_TOL_KM)
    assert np.all(np.isinf(t[~hit]))
    tie = np.flatnonzero(hit & (face != ref_face))
    assert len(tie) <= max(1, MAX_TIES_PER_10K * len(d) // 10_000)
    faces = np.asarray(mesh_V.faces)
    for k in tie:
        assert np.intersect1d(faces[face[k]], faces[ref_face[k]]).size > 0


def _view(mesh: trimesh.Trimesh, z: np.ndarray) -> tuple[np.ndarray, trimesh.Trimesh]:
    """The mesh rotated into the frame whose z is ``z`` (as renderer.nucleus does)."""
    dcm = _frame_with_z(z)
    return dcm, trimesh.Trimesh(np.asarray(mesh.vertices) @ dcm.T, mesh.faces, process=False)


def _camera_bundle(
    mesh: trimesh.Trimesh, range_km: float, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Unit rays from a camera at ``range_km`` to random points of the bounding disc,
    started at their bounding-sphere entry (renderer.nucleus._mesh_hits's convention)."""
    rng = np.random.default_rng(seed)
    r_bound = float(np.linalg.norm(mesh.vertices, axis=1).max())
    view = rng.normal(size=3)
    view /= np.linalg.norm(view)
    camera = -range_km * view
    target = rng.uniform(-r_bound, r_bound, size=(n, 3))
    d = target - camera
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t0 = -(d @ camera)
    b2 = np.maximum(camera @ camera - t0**2, 0.0)
    half = np.sqrt(np.maximum(r_bound**2 - b2, 0.0))
    o = camera + np.maximum(t0 - half, 0.0)[:, None] * d
    return o, d


@pytest.mark.parametrize("range_km", [1e5, 1000.0, 10.0])
def test_camera_bundles_against_trimesh(mesh, range_km):
    """Validation Test Description: 10⁴ camera rays from 10⁵ km, 1000 km and 10 km (the
    last spans ~35°) to random points of the bounding disc, in the frame whose z is their
    mean direction: hit/miss identical to trimesh, t within 1e-9 km, the same face except
    ≤ 5 edge/vertex ties, which hit a face sharing a vertex at the same t."""
    o, d = _camera_bundle(mesh, range_km, 10_000, seed=int(range_km) % 97)
    dcm, mesh_V = _view(mesh, d.mean(axis=0))
    _assert_matches_reference(mesh_V, o @ dcm.T, d @ dcm.T, min_hits=1500)


def test_oblique_bundle_in_body_frame_against_trimesh(mesh):
    """Validation Test Description: 1000 rays of a 10 km bundle in the body frame itself,
    within 17° of perpendicular to the grid's z (their segments are cut into many pieces):
    same result as trimesh to the tolerances above."""
    o, d = _camera_bundle(mesh, 10.0, 10_000, seed=5)
    flat = np.flatnonzero(np.abs(d[:, 2]) < 0.3)[:1000]  # nearly perpendicular to z
    # (1000 rays: trimesh's r-tree box of such a ray spans most of the mesh, so it is slow)
    _assert_matches_reference(mesh, o[flat], d[flat], min_hits=200)


def test_sun_rays_from_the_surface_against_trimesh(mesh):
    """Validation Test Description: parallel Sun-like rays from 10⁴ random surface points
    (random barycentric points of random faces, lifted 1 cm along the facet normal as the
    renderer's shadow rays are), Sun 60° from the body z axis: same shadowing (hit/miss),
    faces and t as trimesh, to the tolerances above."""
    rng = np.random.default_rng(11)
    s_hat = np.array([np.sin(np.radians(60.0)), 0.0, np.cos(np.radians(60.0))])
    dcm, mesh_V = _view(mesh, s_hat)
    fi = rng.integers(0, len(mesh.faces), 10_000)
    uv = rng.uniform(size=(10_000, 2))
    uv = np.where(uv.sum(axis=1, keepdims=True) > 1.0, 1.0 - uv, uv)
    tri = np.asarray(mesh.triangles)[fi]
    p = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    p += 1e-5 * np.asarray(mesh.face_normals)[fi]
    d = np.broadcast_to(s_hat, p.shape)
    _assert_matches_reference(mesh_V, p @ dcm.T, d @ dcm.T, min_hits=200)


def test_rays_inside_the_bounding_sphere_against_trimesh(mesh):
    """Validation Test Description: 5000 rays with random origins inside the bounding
    sphere (inside and outside the body) and isotropic random directions: same result as
    trimesh to the tolerances above (rays from inside the body hit a face from behind)."""
    rng = np.random.default_rng(3)
    r_bound = float(np.linalg.norm(mesh.vertices, axis=1).max())
    o = rng.uniform(-r_bound, r_bound, size=(5000, 3))
    o = o[np.linalg.norm(o, axis=1) < r_bound]
    d = rng.normal(size=o.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    inside = mesh.contains(o)
    assert 0 < inside.sum() < len(o)
    face, _ = RayMeshGrid(mesh.vertices, mesh.faces).first_hits(o, d)
    assert np.all(face[inside] >= 0)  # a closed surface: every ray from inside leaves it
    _assert_matches_reference(mesh, o, d, min_hits=len(o) // 4)


def test_rays_pointing_away_miss(mesh):
    """Validation Test Description: rays from 10 km whose lines pass through the body but
    point away from it (the body behind them) all miss: face −1, t inf (only t ≥ 0 hits)."""
    o, d = _camera_bundle(mesh, 10.0, 2000, seed=7)
    start = o - 20.0 * d  # 20 km before the bounding sphere, well outside the body
    grid = RayMeshGrid(mesh.vertices, mesh.faces)
    face, t = grid.first_hits(start, -d)
    assert np.all(face == -1) and np.all(np.isinf(t))
    face_fwd, _ = grid.first_hits(start, d)
    assert (face_fwd >= 0).sum() > 500  # the same lines, forward, do meet the body


def test_empty_input(mesh):
    """Validation Test Description: no rays gives empty (0,) face and t arrays."""
    face, t = RayMeshGrid(mesh.vertices, mesh.faces).first_hits(np.zeros((0, 3)),
                                                                np.zeros((0, 3)))
    assert face.shape == (0,) and t.shape == (0,)
    assert face.dtype == np.int64 and t.dtype == np.float64


def test_determinism_and_chunking(mesh):
    """Validation Test Description: two calls give bit-identical faces and t, and so does
    a call whose candidate pairs are processed in chunks of 1000 instead of ~5·10⁵ (the
    tie-break, smallest t then smallest face, does not depend on the chunking)."""
    o, d = _camera_bundle(mesh, 10.0, 5000, seed=9)
    grid = RayMeshGrid(mesh.vertices, mesh.faces)
    f1, t1 = grid.first_hits(o, d)
    f2, t2 = grid.first_hits(o, d)
    f3, t3 = grid.first_hits(o, d, max_pairs=1000)
    assert (f1 >= 0).sum() > 1000
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(t1.view(np.int64), t2.view(np.int64))
    np.testing.assert_array_equal(f1, f3)
    np.testing.assert_array_equal(t1.view(np.int64), t3.view(np.int64))


def test_shared_edge_tie_takes_the_smaller_face():
    """Validation Test Description: a ray exactly through the shared edge of two coplanar
    triangles (a unit square split on its diagonal) hits, at t = 1 exactly, the face with
    the smaller index whichever order the faces are listed in (no crack on the edge)."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    o, d = np.array([[0.5, 0.5, 1.0]]), np.array([[0.0, 0.0, -1.0]])
    for faces in ([[0, 1, 2], [0, 2, 3]], [[0, 2, 3], [0, 1, 2]]):
        face, t = RayMeshGrid(v, np.array(faces)).first_hits(o, d)
        assert face[0] == 0 and t[0] == 1.0


@settings(max_examples=25)
@given(
    origin=st.tuples(*[st.floats(-8.0, 8.0) for _ in range(3)]),
    direction=st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)]).filter(
        lambda v: sum(c * c for c in v) > 1e-2
    ),
)
def test_single_rays_against_trimesh(mesh, origin, direction):
    """Validation Test Description: any single ray from within 8 km of the body, in any
    direction: the same hit/miss as trimesh and t within 1e-9 km (ties aside, as above)."""
    o = np.array([origin])
    d = np.array([direction]) / np.linalg.norm(direction)
    face, t = RayMeshGrid(mesh.vertices, mesh.faces).first_hits(o, d)
    ref_face, ref_t = _reference(mesh, o, d)
    assert (face[0] >= 0) == (ref_face[0] >= 0)
    if face[0] >= 0:
        assert abs(t[0] - ref_t[0]) <= T_TOL_KM
