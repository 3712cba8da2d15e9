"""Triangle meshes of the nucleus for rasterisation: sphere, ellipsoid, or a shape file.

Spheres and ellipsoids are icospheres (trimesh.creation.icosphere) scaled to the semi-axes,
with the analytic surface normal (x/a², y/b², z/c²) at each vertex. A file mesh (OBJ/PLY,
or the shipped "67p-like" shape renderer/data/67p_like.obj) is loaded with trimesh and
uses trimesh's area-weighted vertex normals.

Assumptions and limitations: an icosphere of subdivision level k has an edge angle of
≈ 63.4°/2ᵏ, so its inscribed silhouette lies within R·(1 − cos(edge/2)) of the true
one (1.5e-4 R at k = 5, the default): under a pixel unless the nucleus spans more than
~6000 px. The renderer draws the coarsest level whose gap is under 0.05 px and steps each
fragment onto the exact quadric (renderer.gl.nucleus_pass). Coordinates are in the body
frame P [km].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from renderer.nucleus import load_mesh
from renderer.scene import Nucleus

__all__ = ["NucleusMesh", "nucleus_mesh"]

@dataclass(frozen=True, slots=True)
class NucleusMesh:
    """Vertices [km] and unit normals in the body frame P, triangle indices, bounding radius."""

    vertices_P_km: NDArray[np.float64]  # (n, 3)
    normals_P: NDArray[np.float64]  # (n, 3)
    faces: NDArray[np.int32]  # (m, 3)
    bounding_radius_km: float


def nucleus_mesh(nucleus: Nucleus, subdivisions: int = 5) -> NucleusMesh:
    """The mesh that the nucleus pass rasterises for ``nucleus``."""
    if nucleus.shape == "mesh":
        m = load_mesh(str(nucleus.mesh)).mesh
        v = np.asarray(m.vertices, dtype=np.float64)
        nrm = np.asarray(m.vertex_normals, dtype=np.float64)
    else:
        axes = (
            np.full(3, float(nucleus.radius_km))
            if nucleus.shape == "sphere"
            else np.asarray(nucleus.semi_axes_km, dtype=np.float64)
        )
        m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
        v = np.asarray(m.vertices, dtype=np.float64) * axes
        nrm = v / (axes * axes)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    faces = np.asarray(m.faces, dtype=np.int32)
    return NucleusMesh(v, nrm, faces, float(np.max(np.linalg.norm(v, axis=1))))
