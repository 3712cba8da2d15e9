"""Procedural bilobed nucleus meshes (the shipped 67P-like shape).

The shape is the zero level set of an implicit field: two ellipsoid lobes joined by a
polynomial smooth minimum (Quilez, "smooth minimum", 2013) plus an optional, seeded,
low-amplitude roughness (a sum of random plane waves). It is meshed by radial projection:
every vertex of an icosphere centred in the neck is moved along its direction to the
field's zero crossing, found by sampling and bisection. A radial graph over the sphere is
watertight and free of self-intersections by construction, so no marching-cubes
dependency (scikit-image) is needed; the price is that the shape must be star-shaped seen
from the projection centre, which :func:`bilobed_mesh` checks and refuses otherwise.

Lobe distances use Quilez's ellipsoid distance bound ``k0 (k0 - 1) / k1`` (k0 = |p/a|,
k1 = |p/a²|): exact on the surface and a good distance estimate near it, which is all the
smooth minimum needs.

Assumptions and limitations: vertices are spread evenly in direction from the projection
centre, so the lobe ends are sampled more coarsely than the neck (≈ 0.1 km spacing at
20 480 faces); vertex coordinates are rounded to 1 mm so the written OBJ is reproducible
byte for byte. Units are km throughout; the mesh frame is the nucleus body frame P with
the origin at the centre of mass (uniform density).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "Lobe",
    "MeshBuildError",
    "BilobedSpec",
    "SPEC_67P_LIKE",
    "lobe_distance_km",
    "shape_field_km",
    "bilobed_mesh",
    "obj_text",
]

Vec3 = tuple[float, float, float]

_N_RADIAL_SAMPLES = 128  # ≈ 50 m steps: far finer than any lobe or roughness scale
_N_BISECTIONS = 48
_N_ROUGHNESS_WAVES = 24
_VERTEX_DECIMALS = 6  # [km] 1 mm: the OBJ's resolution


class MeshBuildError(ValueError):
    """The bilobed shape cannot be meshed by radial projection as specified."""


@dataclass(frozen=True, slots=True)
class Lobe:
    """One ellipsoidal lobe: full extents [km] along its own axes, centre and tilt.

    The lobe frame is the body frame rotated by ``tilt_deg`` about the body +y axis.
    """

    extents_km: Vec3
    centre_km: Vec3 = (0.0, 0.0, 0.0)
    tilt_deg: float = 0.0

    @property
    def semi_axes_km(self) -> NDArray[np.float64]:
        return 0.5 * np.asarray(self.extents_km, dtype=np.float64)

    @property
    def dcm_PL(self) -> NDArray[np.float64]:
        """Maps lobe-frame components to body-frame components."""
        return Rotation.from_euler("y", self.tilt_deg, degrees=True).as_matrix()

    def to_lobe_frame(self, p_P_km: NDArray[np.float64]) -> NDArray[np.float64]:
        """Body-frame points (n, 3) → lobe-frame points (n, 3)."""
        return (p_P_km - np.asarray(self.centre_km)) @ self.dcm_PL


@dataclass(frozen=True, slots=True)
class BilobedSpec:
    """A bilobed nucleus: two lobes, the smooth-union width and the surface roughness.

    ``projection_centre_km`` must see the whole surface (star-shaped): pick it in the neck.
    """

    big: Lobe
    small: Lobe
    blend_km: float = 0.35
    roughness_km: float = 0.0
    roughness_seed: int = 0
    roughness_wavelength_km: tuple[float, float] = (0.4, 1.6)
    projection_centre_km: Vec3 = (0.0, 0.0, 0.0)
    subdivisions: int = 5


# 67P/Churyumov–Gerasimenko-like: big lobe 4.1 × 3.3 × 1.8 km, small lobe 2.6 × 2.3 × 1.8 km
# (DESIGN.md §4), the small "head" sitting tilted on one end of the "body".
SPEC_67P_LIKE = BilobedSpec(
    big=Lobe(extents_km=(4.1, 3.3, 1.8)),
    small=Lobe(extents_km=(2.6, 2.3, 1.8), centre_km=(2.1, 0.0, 0.85), tilt_deg=-35.0),
    blend_km=0.4,
    roughness_km=0.02,
    roughness_seed=67,
    projection_centre_km=(1.2, 0.0, 0.3),
    subdivisions=5,
)


def lobe_distance_km(lobe: Lobe, p_P_km: NDArray[np.float64]) -> NDArray[np.float64]:
    """Approximate signed distance [km] of body-frame points (n, 3) to the lobe surface.

    Quilez's ellipsoid bound k0 (k0 − 1) / k1: negative inside, exact on the surface.
    """
    q = lobe.to_lobe_frame(p_P_km)
    a = lobe.semi_axes_km
    k0 = np.linalg.norm(q / a, axis=-1)
    k1 = np.linalg.norm(q / (a * a), axis=-1)
    # At the lobe centre k1 = 0; any negative value is right there (deep inside).
    return np.where(k1 > 1e-12, k0 * (k0 - 1.0) / np.maximum(k1, 1e-12), -float(a.min()))


def _smooth_min(a: NDArray[np.float64], b: NDArray[np.float64], k: float) -> NDArray[np.float64]:
    """Polynomial smooth minimum of width k (Quilez 2013): adds material only where
    the two distances are within k of each other, i.e. in the neck."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _roughness_waves(spec: BilobedSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    rng = np.random.default_rng(spec.roughness_seed)
    directions = rng.normal(size=(_N_ROUGHNESS_WAVES, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    lo, hi = spec.roughness_wavelength_km
    wavelengths = np.exp(rng.uniform(math.log(lo), math.log(hi), _N_ROUGHNESS_WAVES))
    k_vectors = directions * (2.0 * math.pi / wavelengths)[:, None]
    phases = rng.uniform(0.0, 2.0 * math.pi, _N_ROUGHNESS_WAVES)
    return k_vectors, phases


def shape_field_km(spec: BilobedSpec, p_P_km: NDArray[np.float64]) -> NDArray[np.float64]:
    """The implicit field (negative inside) whose zero level set is the nucleus surface."""
    field = _smooth_min(
        lobe_distance_km(spec.big, p_P_km), lobe_distance_km(spec.small, p_P_km), spec.blend_km
    )
    if spec.roughness_km > 0.0:
        k_vectors, phases = _roughness_waves(spec)
        # Normalised so that the roughness has an rms of roughness_km.
        waves = np.sin(p_P_km @ k_vectors.T + phases).sum(axis=-1)
        field = field + spec.roughness_km * math.sqrt(2.0 / _N_ROUGHNESS_WAVES) * waves
    return field


def _surface_radii_km(
    spec: BilobedSpec, centre: NDArray[np.float64], u: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from ``centre`` along unit directions ``u`` (n, 3) to the zero crossing."""
    r_max = 1.5 * max(
        float(np.linalg.norm(np.asarray(lobe.centre_km) - centre) + lobe.semi_axes_km.max())
        for lobe in (spec.big, spec.small)
    )
    radii = np.linspace(0.0, r_max, _N_RADIAL_SAMPLES)
    where = tuple(round(float(c), 6) for c in centre)
    inside = np.stack([shape_field_km(spec, centre + u * r) < 0.0 for r in radii], axis=1)
    if not inside[:, 0].all() or inside[:, -1].any():
        raise MeshBuildError(
            f"the projection centre {where} km must lie inside the shape and the "
            f"shape inside {r_max:.3g} km of it"
        )
    crossings = np.count_nonzero(inside[:, 1:] != inside[:, :-1], axis=1)
    if (crossings != 1).any():
        bad = int(np.argmax(crossings != 1))
        raise MeshBuildError(
            f"the shape is not star-shaped from {where} km: direction {np.round(u[bad], 4)} "
            f"crosses the surface {crossings[bad]} times (expected 1); move the projection "
            "centre or reduce the lobe overlap"
        )
    i_last = _N_RADIAL_SAMPLES - 1 - np.argmax(inside[:, ::-1], axis=1)
    lo = radii[i_last]
    hi = radii[i_last + 1]
    for _ in range(_N_BISECTIONS):
        mid = 0.5 * (lo + hi)
        mid_inside = shape_field_km(spec, centre + u * mid[:, None]) < 0.0
        lo = np.where(mid_inside, mid, lo)
        hi = np.where(mid_inside, hi, mid)
    return 0.5 * (lo + hi)


def bilobed_mesh(spec: BilobedSpec = SPEC_67P_LIKE, recentre: bool = True) -> trimesh.Trimesh:
    """The watertight triangle mesh of ``spec`` [km], deterministic.

    With ``recentre`` the vertices are shifted so the centre of mass (uniform density) is
    the origin, as a body-fixed frame should be; without it they stay in the spec's frame.
    """
    sphere = trimesh.creation.icosphere(subdivisions=spec.subdivisions)
    u = np.asarray(sphere.vertices, dtype=np.float64)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    centre = np.asarray(spec.projection_centre_km, dtype=np.float64)
    vertices = centre + u * _surface_radii_km(spec, centre, u)[:, None]
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.asarray(sphere.faces), process=False)
    if recentre:
        mesh = trimesh.Trimesh(
            vertices=vertices - mesh.center_mass, faces=mesh.faces, process=False
        )
    rounded = np.round(np.asarray(mesh.vertices), _VERTEX_DECIMALS) + 0.0  # no "-0.0"
    return trimesh.Trimesh(vertices=rounded, faces=mesh.faces, process=False)


def obj_text(mesh: trimesh.Trimesh, comment: str = "") -> str:
    """Wavefront OBJ text of a mesh, vertices in km to 1 mm.

    Written by hand rather than with ``trimesh.exchange`` so that the bytes do not depend
    on the trimesh version (the shipped file is checked against a rebuild by hash).
    """
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(mesh.vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(mesh.faces)]
    return "\n".join(lines) + "\n"
