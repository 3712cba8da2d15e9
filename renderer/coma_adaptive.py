"""The coma layer from an adaptive grid of exact column integrals instead of one per pixel.

Away from the nucleus the coma's radiance varies on the scale of the angle to the nucleus
(≈ 1/ρ), ≫ a pixel: sampled on a quadtree and interpolated bilinearly where the measured
interpolation error is within a radiance tolerance (:mod:`renderer.adaptive_grid`), it
costs a few per cent of the per-pixel integrals at far range. Every sample is the exact
closed form of :func:`renderer.coma.coma_radiance` along that pixel's ray.

Where the layer is not smooth on the grid's scale every pixel is evaluated (the *exact*
zone, padded by two pixels and then by one more for the cell test):

- the nucleus: rays within its bounding sphere's angular radius (the silhouette, and the
  surface depth that ends the mesh's rays);
- the shadow: rays whose line passes within the shadow cylinder's radius of its axis (the
  cylinder's edge is a kink of the column) — with the shadow off too, so that switching the
  shadow changes the layer by the shadow alone, not by a different grid;
- the coma's outer limb, when the camera is outside R_max (the chord's √ edge).

Jets' cones have edges anywhere in the field, so with jets on the caller renders per
pixel (:func:`renderer.reference.render` does).

Assumptions and limitations: the samples past the image's last row and column (the grid is
extended to a multiple of its step) are integrated without the nucleus depth — they are
only corners of exact cells or of cells far from the nucleus, whose rays miss it; the
interpolation error is measured, not proven (see :mod:`renderer.adaptive_grid`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from renderer.adaptive_grid import RefinedImage, grid_extent, refine_bilinear
from renderer.coma import coma_radiance
from renderer.nucleus import bounding_radius_km, equivalent_radius_km
from renderer.scene import CameraIntrinsics, Scene, grid_rays_C

__all__ = ["coma_radiance_adaptive", "DEFAULT_RELATIVE_TOLERANCE", "TOP_STEP_PX"]

F64 = NDArray[np.float64]

TOP_STEP_PX = 32  # coarsest sample spacing; cells are tested from here down to 2 px
DEFAULT_RELATIVE_TOLERANCE = 1e-4  # of the largest top-grid sample, when none is given
_ZONE_PAD_PX = 2.0


@functools.lru_cache(maxsize=4)
def _extended_rays_C(cam: CameraIntrinsics, ny: int, nx: int) -> F64:
    """The extended grid's rays, flat (ny·nx, 3): static per camera, so cached."""
    return grid_rays_C(cam, ny, nx).reshape(-1, 3)


def _exact_zone(scene: Scene, ny: int, nx: int) -> NDArray[np.bool_]:
    """Per extended-grid point (ny, nx), whether its ray is in a zone where the layer has a
    kink. Tested on the unnormalised rays (x, y, 1) of the pinhole, |·|² = x² + y² + 1, as
    sums of a row term and a column term (no (n, 3) arrays: ~4× faster)."""
    cam = scene.camera
    o = scene.pose.r_C
    r = float(np.linalg.norm(o))
    r_bound = bounding_radius_km(scene.comet.nucleus)
    if r <= r_bound * (1.0 + 1e-9):
        return np.ones((ny, nx), dtype=bool)
    cx, cy = cam.principal_point_px
    x = ((np.arange(nx, dtype=np.float64) - cx) / cam.fx_px)[None, :]
    y = ((np.arange(ny, dtype=np.float64) - cy) / cam.fy_px)[:, None]
    norm2 = (x * x + 1.0) + y * y
    dcm_CN = scene.pose.dcm_CN

    def dot(v_N: F64) -> F64:  # (x, y, 1)·v_C per point
        v = dcm_CN @ v_N
        return (v[0] * x + v[2]) + v[1] * y

    pad = _ZONE_PAD_PX * cam.ifov_rad
    c_dot = dot(-o / r)  # |d|·cos(angle to the nucleus)
    cos_zone = math.cos(min(math.asin(r_bound / r) + pad, math.pi))
    zone = (c_dot >= 0.0) & (c_dot * c_dot >= cos_zone * cos_zone * norm2)
    R_max = scene.comet.coma.R_max_km
    if R_max is not None and r > R_max:
        limb = math.asin(R_max / r)
        ang = np.arccos(np.clip(c_dot / np.sqrt(norm2), -1.0, 1.0))
        zone |= np.abs(ang - limb) <= pad
    # |d·(ŝ × o)| ≤ R' |d × ŝ|: the ray's line within R' of the shadow axis (as
    # harness.effects.scene_bounds.shadow_radiance_bound), R' padded by two pixels at the
    # nucleus's distance.
    s_hat = scene.sun.s_hat
    R = equivalent_radius_km(scene.comet.nucleus) + pad * r
    dw = dot(np.cross(s_hat, o))
    ds = dot(s_hat)
    zone |= dw * dw <= R * R * np.clip(norm2 - ds * ds, 0.0, None)
    return zone


def coma_radiance_adaptive(
    scene: Scene,
    s_stop_km: F64 | None,
    shadow: bool,
    tolerance: float | None = None,
    top_step: int = TOP_STEP_PX,
) -> RefinedImage:
    """The coma layer [W m⁻² sr⁻¹ nm⁻¹] of ``scene`` (h, w) within ``tolerance`` (radiance;
    None: ``DEFAULT_RELATIVE_TOLERANCE`` of the largest top-grid sample) of the per-pixel
    integrals, with the same inputs as :func:`renderer.coma.coma_radiance`: ``s_stop_km``
    the nucleus depth per image pixel (h·w; None for a sphere), ``shadow`` the switch.
    Jets are not drawn (the caller renders per pixel when they are on)."""
    cam = scene.camera
    h, w = cam.height_px, cam.width_px
    ny, nx = grid_extent(h, top_step), grid_extent(w, top_step)
    d_C = _extended_rays_C(cam, ny, nx)
    dcm_CN = scene.pose.dcm_CN
    coma, sun, o = scene.comet.coma, scene.sun, scene.pose.r_C
    R_inner = equivalent_radius_km(scene.comet.nucleus)
    zone = _exact_zone(scene, ny, nx)
    zone = ndimage.binary_dilation(zone, np.ones((3, 3), dtype=bool))
    depth = None
    if s_stop_km is not None:
        # image pixels take the nucleus depth; the extension's samples none (module doc)
        depth = np.full((ny, nx), np.inf)
        depth[:h, :w] = np.asarray(s_stop_km, dtype=np.float64).reshape(h, w)
        depth = depth.ravel()

    def evaluate(idx: NDArray[np.int64]) -> F64:
        return coma_radiance(
            coma, sun, o, d_C[idx] @ dcm_CN, R_inner,
            s_stop_km=None if depth is None else depth[idx], shadow=shadow,
        )

    if tolerance is None:
        rows, cols = np.meshgrid(np.arange(0, ny, top_step), np.arange(0, nx, top_step))
        top = evaluate((rows * nx + cols).ravel())
        tolerance = DEFAULT_RELATIVE_TOLERANCE * float(np.max(top, initial=0.0))
    return refine_bilinear(evaluate, (h, w), tolerance, zone, top_step)
