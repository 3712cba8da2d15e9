"""The nucleus: shapes, ray intersection, photometry, and its radiance image.

Shapes (:class:`renderer.scene.Nucleus`): a sphere of ``radius_km``; a tri-axial ellipsoid
with ``semi_axes_km`` along the body axes P (oriented by ``q_PN``; Halley is (8, 4, 4) km);
a closed triangle mesh in P, in km (an OBJ/PLY path or the shipped name ``"67p-like"``).

Ray intersection is float64 and vectorised. Sphere and ellipsoid are analytic: the ray is
written relative to its point of closest approach to the centre, t0 = −o·d, b = |o + t0 d|,
and the hit is at s = t0 − √((R − b)(R + b)), which keeps full precision for a camera at
10⁵ km and for rays grazing the limb (the textbook quadratic loses 10 digits there). The
ellipsoid is mapped onto the unit sphere first. Meshes go through
:class:`renderer.ray_mesh.RayMeshGrid` (exact float64 Möller–Trumbore on a uniform grid,
vectorised; trimesh's own intersector is the test reference) after a bounding-sphere
pre-filter; the rays start at their bounding-sphere entry (again for precision) and are
rotated into a frame whose z axis is their mean direction, where the grid's cells are
tall along z, so nearly parallel rays (camera rays at range, Sun rays) touch few cells.
Mesh normals are the flat facet normals; meshes cast shadows (a second ray to the
Sun), the convex analytic shapes need none.

Photometry, with μ0 = n·ŝ, μ = n·(−d), cos α = ŝ·(−d), f(α) = 10^(−0.4 β α_deg):

- Lommel–Seeliger: I/F = 2 p μ0 / (μ0 + μ) · f(α).
- Lunar–Lambert (McEwen 1991): I/F = p f(α) [L · 2 μ0 / (μ0 + μ) + (1 − L) · (3/2) μ0].

Normalisation: the geometric albedo p is the disc-averaged I/F of a sphere at opposition
(the definition of geometric albedo: the body's brightness at α = 0 relative to a Lambert
disc of the same cross-section). The Lommel–Seeliger term averages to 1 over the disc at
α = 0; the Lambert term μ0 averages to 2/3, hence its factor 3/2. Both laws therefore give
exactly p for a sphere at opposition, for every L. Unlit (μ0 ≤ 0), back-facing (μ ≤ 0) and
shadowed points are black. Radiance is L = I/F · E_sun(r_h) / π.

Images: pixel values are pixel-area averages of radiance. Only pixels near the projected
bounding sphere are traced; pixels on the silhouette, and pixels whose 3 × 3 neighbourhood
spans more than 20 % of its peak radiance (cast-shadow edges, sharp terminators), are
supersampled (at least ss × ss, more for small discs so that the disc spans ≥ 128 samples).
Other pixels take their centre sample. Irradiance is Σ L · Ω_pix with Ω_pix = IFOV².

Flux-equivalent disc: when the bounding sphere subtends less than ``unresolved_below_px``
pixels (or ``effects.nucleus_mesh`` is False) the nucleus is traced on a fine grid over
its projected bounding disc, and the integrated flux is deposited at the photocentre as a
pixel-integrated box (width max(1 px, equivalent diameter); bilinear at 1 px) or, when
larger than 2 px, a pixel-integrated uniform disc of the volume-equivalent diameter. The
deposited flux equals the traced flux exactly (less what falls outside the image).

Assumptions and limitations: pinhole camera without distortion (the simulated camera
distorts later); Ω_pix = IFOV² everywhere, as for the coma; the Sun is a point at
infinity; mesh files are in km, closed and outward-oriented (checked); mesh loading is
cached per path, so a file edited during a run is not reloaded.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy import ndimage

from renderer.radiometry import radiance_from_i_over_f
from renderer.ray_mesh import RayMeshGrid
from renderer.scene import Nucleus, Scene

__all__ = [
    "SHIPPED_MESHES",
    "MeshModel",
    "NucleusImage",
    "NucleusMeshError",
    "bounding_diameter_px",
    "bounding_radius_km",
    "edge_pixels",
    "edge_supersample",
    "equivalent_radius_km",
    "i_over_f",
    "intersect",
    "load_mesh",
    "near_bounding_disc",
    "render_nucleus",
    "small_disc",
]

SHIPPED_MESHES: dict[str, Path] = {
    "67p-like": Path(__file__).resolve().parent / "data" / "67p_like.obj",
}

_UNRESOLVED_GRID = 96  # samples across the bounding disc of an unresolved nucleus
_MIN_SAMPLES_ACROSS = 128  # silhouette supersampling: samples across the disc, at least
_MAX_SUPERSAMPLE = 64
_SMALL_DISC_PX = 4.0  # below this every candidate pixel is supersampled
_CONTRAST_EDGE = 0.2  # 3 × 3 radiance span / maximum above which a pixel is supersampled
_SHADOW_OFFSET_KM = 1e-5  # 1 cm: shadow rays leave the surface without hitting their facet
_VIEW_DIR_DECIMALS = 3  # view-frame cache key: mrad steps keep nearly-parallel rays thin


class NucleusMeshError(ValueError):
    """A nucleus mesh file is missing, unreadable, or not a closed triangle mesh."""


@dataclass(frozen=True, slots=True, eq=False)
class MeshModel:
    """A loaded nucleus mesh in the body frame P [km] (shared: do not mutate)."""

    path: Path
    mesh: trimesh.Trimesh
    volume_km3: float
    bounding_radius_km: float


@dataclass(frozen=True, slots=True, eq=False)
class NucleusImage:
    """The nucleus's contribution to one frame.

    ``radiance`` [W m⁻² sr⁻¹ nm⁻¹] pixel-area averages; ``depth_km`` the centre ray's hit
    distance (inf where it misses); ``mask`` pixels that receive nucleus light (resolved:
    any sample hits; unresolved: the deposited footprint); ``flux_W_m2_nm`` Σ L · Ω_pix
    over the image; ``centroid_px`` the photocentre (x, y) in OpenCV pixel coordinates
    (NaN when no flux reaches the image).
    """

    radiance: NDArray[np.float64]
    depth_km: NDArray[np.float64]
    mask: NDArray[np.bool_]
    resolved: bool
    flux_W_m2_nm: float
    centroid_px: tuple[float, float]


# --------------------------------------------------------------------------- mesh I/O


def load_mesh(mesh: str | Path) -> MeshModel:
    """Load a nucleus mesh (OBJ/PLY path, or a name in :data:`SHIPPED_MESHES`), cached."""
    key = str(mesh)
    path = SHIPPED_MESHES[key] if key in SHIPPED_MESHES else Path(key).expanduser().resolve()
    return _load_mesh_cached(path)


@functools.lru_cache(maxsize=16)
def _load_mesh_cached(path: Path) -> MeshModel:
    if not path.is_file():
        raise NucleusMeshError(
            f"nucleus mesh file {path} does not exist; expected an OBJ or PLY file in km "
            f"or one of the shipped shapes {sorted(SHIPPED_MESHES)}"
        )
    try:
        loaded = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many types for unreadable files
        raise NucleusMeshError(
            f"nucleus mesh file {path} could not be read as an OBJ/PLY triangle mesh: {err}"
        ) from err
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) < 4:
        n_faces = len(getattr(loaded, "faces", ()))
        raise NucleusMeshError(
            f"nucleus mesh file {path} is not a triangle mesh: expected at least 4 faces, "
            f"found {n_faces}"
        )
    if not loaded.is_watertight:
        raise NucleusMeshError(
            f"nucleus mesh {path} is not watertight ({len(loaded.faces)} faces): a nucleus "
            "must be a closed surface so rays and its volume are well defined"
        )
    volume = float(loaded.volume)
    if volume <= 0.0:
        raise NucleusMeshError(
            f"nucleus mesh {path} has inward-facing normals (signed volume {volume:.6g} km³); "
            "expected outward-facing triangles"
        )
    radius = float(np.linalg.norm(loaded.vertices, axis=1).max())
    return MeshModel(path=path, mesh=loaded, volume_km3=volume, bounding_radius_km=radius)


@functools.lru_cache(maxsize=16)
def _view_intersector(
    path: Path, z_key: tuple[float, float, float]
) -> tuple[NDArray[np.float64], RayMeshGrid]:
    """The mesh rotated into a frame V whose z is ``z_key``, with its ray intersector."""
    model = _load_mesh_cached(path)
    dcm_VP = _frame_with_z(np.asarray(z_key))
    grid = RayMeshGrid(np.asarray(model.mesh.vertices) @ dcm_VP.T, np.asarray(model.mesh.faces))
    return dcm_VP, grid


def _frame_with_z(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation matrix whose third row is the unit vector z."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


# --------------------------------------------------------------------------- shapes


def equivalent_radius_km(nucleus: Nucleus) -> float:
    """Radius of the sphere of equal volume [km] (the sphere's own radius for a sphere)."""
    if nucleus.shape == "sphere":
        return float(nucleus.radius_km)
    if nucleus.shape == "ellipsoid":
        return float(np.prod(nucleus.semi_axes_km)) ** (1.0 / 3.0)
    return (3.0 * load_mesh(nucleus.mesh).volume_km3 / (4.0 * math.pi)) ** (1.0 / 3.0)


def bounding_radius_km(nucleus: Nucleus) -> float:
    """Radius of the smallest origin-centred sphere that contains the nucleus [km]."""
    if nucleus.shape == "sphere":
        return float(nucleus.radius_km)
    if nucleus.shape == "ellipsoid":
        return float(max(nucleus.semi_axes_km))
    return load_mesh(nucleus.mesh).bounding_radius_km


def _closest_approach(
    o: NDArray[np.float64], d: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """t0 (distance along d to the closest approach), the closest point c, and b = |c|."""
    t0 = -np.einsum("...i,...i->...", o, d)
    c = o + t0[..., None] * d
    return t0, c, np.linalg.norm(c, axis=-1)


def _sphere_hits(
    o: NDArray[np.float64], d: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """First hit s ≥ 0 of rays o + s d (d unit) on the origin-centred sphere, and the point.

    Half chord h = √((R − b)(R + b)) (no cancellation for grazing rays); the near root
    t0 − h, or t0 + h for an origin inside the sphere.
    """
    t0, c, b = _closest_approach(o, d)
    hit = b <= radius
    h = np.sqrt(np.where(hit, (radius - b) * (radius + b), 0.0))
    s = np.where(t0 - h >= 0.0, t0 - h, t0 + h)
    hit &= s >= 0.0
    s = np.where(hit, s, np.inf)
    sign = np.where(t0 - h >= 0.0, -1.0, 1.0)
    point = c + (sign * h)[..., None] * d
    return s, point


def _as_rays(
    o_N_km: NDArray[np.float64], d_N: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    d = np.atleast_2d(np.asarray(d_N, dtype=np.float64))
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"ray directions must have shape (n, 3), got {d.shape}")
    o = np.broadcast_to(np.asarray(o_N_km, dtype=np.float64), d.shape)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if not np.all(norm > 0.0):
        raise ValueError("ray directions must be non-zero vectors")
    return o, d / norm


def intersect(
    nucleus: Nucleus, o_N_km: NDArray[np.float64], d_N: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """First intersection of rays o + s d with the nucleus surface, N frame.

    ``o_N_km`` is one origin (3,) or one per ray (n, 3) [km]; ``d_N`` (n, 3) directions
    (normalised here). Returns ``s_hit_km`` (n,) — inf for a miss — and the outward unit
    surface normal ``normal_N`` (n, 3) (zero for a miss).
    """
    o, d = _as_rays(o_N_km, d_N)
    if nucleus.shape == "sphere":
        s, point = _sphere_hits(o, d, float(nucleus.radius_km))
        normal = point / float(nucleus.radius_km)
    elif nucleus.shape == "ellipsoid":
        s, normal = _ellipsoid_hits(nucleus, o, d)
    else:
        s, normal = _mesh_hits(nucleus, o, d)
    normal = np.where(np.isfinite(s)[:, None], normal, 0.0)
    return s, normal


def _ellipsoid_hits(
    nucleus: Nucleus, o_N: NDArray[np.float64], d_N: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map the ellipsoid onto the unit sphere (p' = p_P / a), solve there, map back."""
    dcm_PN = nucleus.dcm_PN
    a = np.asarray(nucleus.semi_axes_km, dtype=np.float64)
    o_u = (o_N @ dcm_PN.T) / a
    d_u = (d_N @ dcm_PN.T) / a
    stretch = np.linalg.norm(d_u, axis=1)
    s_u, p_u = _sphere_hits(o_u, d_u / stretch[:, None], 1.0)
    n_P = p_u / a  # ∇(Σ p_i² / a_i²) ∝ p_i / a_i² = p'_i / a_i
    n_P /= np.linalg.norm(n_P, axis=1, keepdims=True)
    return s_u / stretch, n_P @ dcm_PN


def _mesh_hits(
    nucleus: Nucleus, o_N: NDArray[np.float64], d_N: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    model = load_mesh(nucleus.mesh)
    dcm_PN = nucleus.dcm_PN
    o_P = o_N @ dcm_PN.T
    d_P = d_N @ dcm_PN.T
    n = len(d_P)
    s = np.full(n, np.inf)
    normal_P = np.zeros((n, 3))
    # Bounding-sphere pre-filter, padded so a vertex on it is not clipped by rounding.
    t0, _, b = _closest_approach(o_P, d_P)
    r_bound = model.bounding_radius_km * (1.0 + 1e-9) + 1e-9
    half = np.sqrt(np.clip((r_bound - b) * (r_bound + b), 0.0, None))
    candidate = (b <= r_bound) & (t0 + half >= 0.0)
    idx = np.flatnonzero(candidate)
    if idx.size == 0:
        return s, normal_P
    s_start = np.maximum(t0[idx] - half[idx], 0.0)
    start_P = o_P[idx] + s_start[:, None] * d_P[idx]
    z_mean = d_P[idx].sum(axis=0)
    z_key = tuple(float(c) for c in np.round(z_mean / np.linalg.norm(z_mean), _VIEW_DIR_DECIMALS))
    dcm_VP, intersector = _view_intersector(model.path, z_key)
    start_V = start_P @ dcm_VP.T
    d_V = d_P[idx] @ dcm_VP.T
    face, s_local = intersector.first_hits(start_V, d_V)
    ray = np.flatnonzero(face >= 0)
    if len(ray):
        s[idx[ray]] = s_start[ray] + s_local[ray]
        normal_P[idx[ray]] = np.asarray(model.mesh.face_normals)[face[ray]]
    return s, normal_P @ dcm_PN


# --------------------------------------------------------------------------- photometry


def i_over_f(
    nucleus: Nucleus,
    mu0: NDArray[np.float64],
    mu: NDArray[np.float64],
    alpha_rad: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Reflectance I/F of the nucleus surface (module docstring for the laws and the
    normalisation); 0 where μ0 ≤ 0 or μ ≤ 0."""
    mu0 = np.asarray(mu0, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    lit = (mu0 > 0.0) & (mu > 0.0)
    mu0_l = np.where(lit, mu0, 0.0)
    ls = 2.0 * mu0_l / np.where(lit, mu0_l + mu, 1.0)
    if nucleus.shading == "lunar-lambert":
        weight = nucleus.lunar_lambert_L
        law = weight * ls + (1.0 - weight) * 1.5 * mu0_l
    else:
        law = ls
    phase = 10.0 ** (-0.4 * nucleus.phase_coeff_mag_deg * np.degrees(alpha_rad))
    return np.where(lit, nucleus.albedo * law * phase, 0.0)


def _radiance_of_rays(
    scene: Scene, o_N: NDArray[np.float64], d_N: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Radiance [W m⁻² sr⁻¹ nm⁻¹] and hit distance [km] along unit rays from o_N."""
    nucleus = scene.comet.nucleus
    o_N = np.broadcast_to(o_N, d_N.shape)
    s, normal = intersect(nucleus, o_N, d_N)
    s_hat = scene.sun.s_hat
    mu0 = normal @ s_hat
    mu = -np.einsum("ij,ij->i", normal, d_N)
    alpha = np.arccos(np.clip(-(d_N @ s_hat), -1.0, 1.0))
    lit = np.isfinite(s) & (mu0 > 0.0) & (mu > 0.0)
    if nucleus.shape == "mesh" and lit.any():
        li = np.flatnonzero(lit)
        # Hit points relative to the nucleus; o + s d keeps ~1e-11 km at 1e5 km range.
        points = o_N[li] + s[li, None] * d_N[li] + _SHADOW_OFFSET_KM * normal[li]
        s_shadow, _ = intersect(nucleus, points, np.broadcast_to(s_hat, points.shape))
        lit[li[np.isfinite(s_shadow)]] = False
    iof = np.where(lit, i_over_f(nucleus, mu0, mu, alpha), 0.0)
    return radiance_from_i_over_f(iof, scene.sun.r_h_au), s


# --------------------------------------------------------------------------- images


def _pixel_rays_C(scene: Scene, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray:
    """Unit camera-frame rays through pixel coordinates (u, v) (ray_directions_C's model)."""
    cam = scene.camera
    cx, cy = cam.principal_point_px
    d = np.stack([(u - cx) / cam.fx_px, (v - cy) / cam.fy_px, np.ones_like(u)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _empty(scene: Scene, resolved: bool) -> NucleusImage:
    h, w = scene.camera.height_px, scene.camera.width_px
    return NucleusImage(
        radiance=np.zeros((h, w)),
        depth_km=np.full((h, w), np.inf),
        mask=np.zeros((h, w), dtype=bool),
        resolved=resolved,
        flux_W_m2_nm=0.0,
        centroid_px=(math.nan, math.nan),
    )


def _finish(
    scene: Scene,
    radiance: NDArray[np.float64],
    depth: NDArray[np.float64],
    mask: NDArray[np.bool_],
    resolved: bool,
) -> NucleusImage:
    total = float(radiance.sum())
    if total > 0.0:
        rows, cols = np.indices(radiance.shape)
        centroid = (float((cols * radiance).sum() / total), float((rows * radiance).sum() / total))
    else:
        centroid = (math.nan, math.nan)
    return NucleusImage(
        radiance=radiance,
        depth_km=depth,
        mask=mask,
        resolved=resolved,
        flux_W_m2_nm=total * scene.camera.ifov_rad**2,
        centroid_px=centroid,
    )


def render_nucleus(
    scene: Scene, supersample: int = 4, unresolved_below_px: float = 1.5
) -> NucleusImage:
    """The nucleus's radiance image for ``scene`` (module docstring for the method).

    ``supersample``: the silhouette pixels' minimum ss (ss × ss samples).
    ``unresolved_below_px``: bounding-sphere angular diameter [px] below which the nucleus
    is drawn as its flux-equivalent disc (forced by ``effects.nucleus_mesh == False``).
    ``effects.nucleus == False`` gives an empty image.
    """
    if supersample < 1:
        raise ValueError(f"supersample must be a positive integer, got {supersample}")
    if not scene.effects.is_on("nucleus"):
        return _empty(scene, resolved=False)
    range_km = float(np.linalg.norm(scene.pose.r_C))
    theta_b, diameter_px = _bounding_angle(scene)
    forced_disc = scene.effects.nucleus_mesh is False
    if forced_disc or diameter_px < unresolved_below_px:
        return _render_unresolved(scene, range_km, theta_b)
    return _render_resolved(scene, supersample, diameter_px)


def _bounding_angle(scene: Scene) -> tuple[float, float]:
    """[rad] the bounding sphere's angular radius (π from inside it), and [px] its diameter."""
    range_km = float(np.linalg.norm(scene.pose.r_C))
    r_bound = bounding_radius_km(scene.comet.nucleus)
    theta_b = math.pi if range_km <= r_bound else math.asin(r_bound / range_km)
    return theta_b, 2.0 * theta_b / scene.camera.ifov_rad


def bounding_diameter_px(scene: Scene) -> float:
    """[px] the angular diameter of the nucleus's bounding sphere."""
    return _bounding_angle(scene)[1]


def edge_supersample(diameter_px: float, supersample: int = 4) -> int:
    """ss (ss × ss samples) of a silhouette pixel of a disc ``diameter_px`` across (its
    bounding sphere's): at least ``supersample``, and ≥ 128 samples across the disc."""
    return min(max(supersample, math.ceil(_MIN_SAMPLES_ACROSS / diameter_px)), _MAX_SUPERSAMPLE)


def small_disc(diameter_px: float) -> bool:
    """Below this every pixel near the bounding disc (:func:`near_bounding_disc`) is
    supersampled."""
    return diameter_px <= _SMALL_DISC_PX


def near_bounding_disc(scene: Scene, d_C: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which unit camera-frame pixel rays ``d_C`` (..., 3) pass within the bounding
    sphere's angular radius plus one pixel of the nucleus centre (ifov exceeds a pixel's
    half-diagonal angle everywhere): the only pixels that can see the nucleus; none when
    it is behind the camera and small."""
    theta_b, _ = _bounding_angle(scene)
    r_N = scene.pose.r_C
    centre_C = scene.pose.dcm_CN @ (-r_N / np.linalg.norm(r_N))
    cos_limit = math.cos(min(theta_b + scene.camera.ifov_rad, math.pi))
    return np.asarray(d_C @ centre_C >= cos_limit)


def edge_pixels(hit: NDArray[np.bool_], radiance: NDArray[np.float64]) -> NDArray[np.bool_]:
    """The pixels supersampled in a resolved disc larger than :func:`small_disc`, from the
    pixel-centre samples: the silhouette (within one pixel, 3 × 3, of a hit/miss boundary)
    and the cast-shadow edges and sharp terminators (3 × 3 neighbourhoods whose radiance
    spans more than 20 % of their maximum). The GL nucleus pass uses the same rule on its
    own centre samples (renderer/gl/nucleus_pass.py)."""
    block = np.ones((3, 3), dtype=bool)
    edge = ndimage.binary_dilation(hit, block) & ~ndimage.binary_erosion(hit, block)
    peak = ndimage.maximum_filter(radiance, size=3)
    edge |= (peak - ndimage.minimum_filter(radiance, size=3)) > _CONTRAST_EDGE * peak
    return np.asarray(edge)


def _render_resolved(scene: Scene, supersample: int, diameter_px: float) -> NucleusImage:
    cam = scene.camera
    h, w = cam.height_px, cam.width_px
    dcm_CN = scene.pose.dcm_CN
    r_N = scene.pose.r_C
    radiance = np.zeros(h * w)
    depth = np.full(h * w, np.inf)
    d_C = cam.ray_directions_C().reshape(-1, 3)
    candidate = near_bounding_disc(scene, d_C)
    idx = np.flatnonzero(candidate)
    if idx.size == 0:
        return _empty(scene, resolved=True)
    d_N = d_C[idx] @ dcm_CN  # rows: dcm_CN.T @ d_C
    radiance[idx], depth[idx] = _radiance_of_rays(scene, r_N, d_N)
    hit = np.isfinite(depth).reshape(h, w)
    if small_disc(diameter_px):
        edge = candidate.reshape(h, w)
    else:
        edge = edge_pixels(hit, radiance.reshape(h, w))
    mask = hit.copy()
    edge_idx = np.flatnonzero(edge)
    if edge_idx.size:
        ss = edge_supersample(diameter_px, supersample)
        offsets = (np.arange(ss) + 0.5) / ss - 0.5
        du, dv = np.meshgrid(offsets, offsets)
        rows, cols = np.divmod(edge_idx, w)
        u = cols[:, None] + du.ravel()[None, :]
        v = rows[:, None] + dv.ravel()[None, :]
        sub_N = _pixel_rays_C(scene, u.ravel(), v.ravel()) @ dcm_CN
        sub_L, sub_s = _radiance_of_rays(scene, r_N, sub_N)
        radiance[edge_idx] = sub_L.reshape(-1, ss * ss).mean(axis=1)
        mask.ravel()[edge_idx] = np.isfinite(sub_s).reshape(-1, ss * ss).any(axis=1)
    return _finish(scene, radiance.reshape(h, w), depth.reshape(h, w), mask, resolved=True)


def _render_unresolved(scene: Scene, range_km: float, theta_b: float) -> NucleusImage:
    cam = scene.camera
    dcm_CN = scene.pose.dcm_CN
    r_N = scene.pose.r_C
    centre_C = dcm_CN @ (-r_N / range_km)
    if centre_C[2] <= 1e-6:  # behind the camera or 90° off the boresight: not in view
        return _empty(scene, resolved=False)
    cx, cy = cam.principal_point_px
    u_c = cx + cam.fx_px * centre_C[0] / centre_C[2]
    v_c = cy + cam.fy_px * centre_C[1] / centre_C[2]
    # Half-width of the traced square: the bounding disc's radius in pixels, padded for
    # perspective and for the off-axis stretch of the projection.
    half_px = 1.1 * cam.fx_px * math.tan(min(theta_b, 1.0)) / centre_C[2] ** 2
    step_px = 2.0 * half_px / _UNRESOLVED_GRID
    grid = (np.arange(_UNRESOLVED_GRID) + 0.5) * step_px - half_px
    gu, gv = np.meshgrid(u_c + grid, v_c + grid)
    d_N = _pixel_rays_C(scene, gu.ravel(), gv.ravel()) @ dcm_CN
    sample_L, _ = _radiance_of_rays(scene, r_N, d_N)
    weight = float(sample_L.sum())
    if weight <= 0.0:
        return _empty(scene, resolved=False)
    omega_sample = (step_px * cam.ifov_rad) ** 2
    flux = weight * omega_sample
    x_c = float(gu.ravel() @ sample_L / weight)
    y_c = float(gv.ravel() @ sample_L / weight)
    r_eq = equivalent_radius_km(scene.comet.nucleus)
    diameter_eq_px = 2.0 * math.asin(min(r_eq / range_km, 1.0)) / cam.ifov_rad
    x0, y0, footprint = _footprint(x_c, y_c, diameter_eq_px)
    h, w = cam.height_px, cam.width_px
    radiance = np.zeros((h, w))
    rows = slice(max(y0, 0), min(y0 + footprint.shape[0], h))
    cols = slice(max(x0, 0), min(x0 + footprint.shape[1], w))
    if rows.start >= rows.stop or cols.start >= cols.stop:
        return _empty(scene, resolved=False)
    radiance[rows, cols] = (
        footprint[rows.start - y0 : rows.stop - y0, cols.start - x0 : cols.stop - x0]
        * flux
        / cam.ifov_rad**2
    )
    mask = radiance > 0.0
    depth = np.full((h, w), np.inf)
    pix = np.flatnonzero(mask)
    prow, pcol = np.divmod(pix, w)
    centre_N = _pixel_rays_C(scene, pcol.astype(float), prow.astype(float)) @ dcm_CN
    depth.ravel()[pix] = intersect(scene.comet.nucleus, r_N, centre_N)[0]
    image = _finish(scene, radiance, depth, mask, resolved=False)
    # The photocentre comes from the fine samples, not from the (exactly matching) splat.
    return NucleusImage(
        radiance=image.radiance,
        depth_km=image.depth_km,
        mask=image.mask,
        resolved=False,
        flux_W_m2_nm=image.flux_W_m2_nm,
        centroid_px=(x_c, y_c) if image.flux_W_m2_nm > 0.0 else image.centroid_px,
    )


def _box_weights_1d(centre: float, width: float) -> tuple[int, NDArray[np.float64]]:
    """Overlaps of the box [c − w/2, c + w/2] with pixels [k − ½, k + ½], over w."""
    first = math.floor(centre - width / 2 + 0.5)
    last = math.floor(centre + width / 2 + 0.5)
    k = np.arange(first, last + 1, dtype=np.float64)
    hi = np.minimum(k + 0.5, centre + width / 2)
    lo = np.maximum(k - 0.5, centre - width / 2)
    return first, np.clip(hi - lo, 0.0, None) / width


def _footprint(
    x_c: float, y_c: float, diameter_px: float
) -> tuple[int, int, NDArray[np.float64]]:
    """Pixel weights (summing to 1) of the flux-equivalent disc, with their (x0, y0) corner.

    Up to 2 px: a box of width max(1, D) (bilinear weights at 1 px: exact sub-pixel
    photocentre). Larger: a uniform disc of diameter D, its pixel coverage integrated on
    an 8 × 8 sub-grid per pixel and renormalised.
    """
    if diameter_px <= 2.0:
        width = max(1.0, diameter_px)
        x0, wx = _box_weights_1d(x_c, width)
        y0, wy = _box_weights_1d(y_c, width)
        return x0, y0, np.outer(wy, wx)
    radius = diameter_px / 2
    x0 = math.floor(x_c - radius + 0.5)
    y0 = math.floor(y_c - radius + 0.5)
    nx = math.floor(x_c + radius + 0.5) - x0 + 1
    ny = math.floor(y_c + radius + 0.5) - y0 + 1
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    xs = (x0 + np.arange(nx))[:, None] + sub[None, :]
    ys = (y0 + np.arange(ny))[:, None] + sub[None, :]
    dx2 = ((xs - x_c) ** 2)[None, :, None, :]
    dy2 = ((ys - y_c) ** 2)[:, None, :, None]
    coverage = (dx2 + dy2 <= radius * radius).mean(axis=(2, 3))
    return x0, y0, coverage / coverage.sum()
