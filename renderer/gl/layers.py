"""A whole GL frame from a scene: the CPU-side layers (stars, tail map, grains) prepared and
handed to :class:`~renderer.gl.frame.GLRenderer`, each only when its effect is on.

The same inputs as :func:`renderer.reference.render` (a tail cache warm across frames, the
grains' config and seed, the adaptive coma's tolerance), so both backends draw the same
layers: the image chain of the loop and the open-loop frame pipeline both render through
here.

The stars are projected from a cone of the catalogue around the boresight (``_StarCone``)
rather than the whole catalogue each frame (aberrating ~40 000 stars to draw ~30 is most of
a far frame's CPU time): the cone holds every star that can reach the field (and its PSF
margin) while the boresight stays within ``STAR_CONE_PAD_RAD`` of the cone's axis, so the
splats are those of the whole catalogue, in the same order.

Assumptions and limitations: the radiance is clipped at ≥ 0 (float32 rounding of the
signed tail layer) and returned as float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from renderer.radiometry import C_LIGHT_KM_S
from renderer.scene import Scene

if TYPE_CHECKING:  # typing only: renderer.tail imports astropy
    from renderer.gl.frame import GLRenderer
    from renderer.grains import GrainConfig
    from renderer.stars import StarCatalogue
    from renderer.tail import TailCache

__all__ = ["STAR_CONE_PAD_RAD", "field_stars", "render_gl_radiance"]

STAR_CONE_PAD_RAD = math.radians(5.0)


@dataclass(frozen=True, slots=True)
class _StarCone:
    full: StarCatalogue  # the catalogue it was cut from (kept: its id is the key)
    stars: StarCatalogue  # the stars within radius_rad of axis_N at the epoch
    axis_N: NDArray[np.float64]
    radius_rad: float


_CONES: dict[tuple[int, float, float], _StarCone] = {}


def _reach_rad(scene: Scene) -> float:
    """Angle from the boresight within which a star's apparent direction can land in the
    field or its PSF margin (a pixel is ≤ 1/f rad anywhere in a pinhole image), plus what
    aberration moves it (|v|/c, 1 % spare)."""
    cam = scene.camera
    cx, cy = cam.principal_point_px
    t = math.hypot(max(cx + 0.5, cam.width_px - 0.5 - cx) / cam.fx_px,
                   max(cy + 0.5, cam.height_px - 0.5 - cy) / cam.fy_px)
    margin = (4.0 * scene.stars.psf_sigma_px + 1.0) / min(cam.fx_px, cam.fy_px)
    v = float(np.linalg.norm(scene.pose.v_CN_N_km_s)) if scene.effects.is_on("aberration") \
        else 0.0
    return math.atan(t) + margin + 1.01 * v / C_LIGHT_KM_S


def field_stars(scene: Scene, catalogue: StarCatalogue | None = None) -> StarCatalogue:
    """The stars of ``catalogue`` (None: the scene's own) brighter than the scene's limit
    that can reach its field: a cone kept while the boresight stays inside its pad."""
    from renderer.stars import catalogue_for, space_motion_directions_N

    full = catalogue_for(scene.stars) if catalogue is None else catalogue
    key = (id(full), float(scene.stars.mag_limit), float(scene.stars.epoch_jyear))
    axis = np.asarray(scene.pose.dcm_CN[2], dtype=np.float64)
    reach = _reach_rad(scene)
    cone = _CONES.get(key)
    if cone is not None and cone.full is full:
        off = math.acos(max(-1.0, min(1.0, float(axis @ cone.axis_N))))
        if off + reach <= cone.radius_rad:
            return cone.stars
    bright = full.brighter_than(scene.stars.mag_limit)
    radius = min(reach + STAR_CONE_PAD_RAD, math.pi)
    u = space_motion_directions_N(bright, scene.stars.epoch_jyear)
    stars = bright.subset(u @ axis >= math.cos(radius))
    if len(_CONES) >= 4:
        _CONES.pop(next(iter(_CONES)))
    _CONES[key] = _StarCone(full, stars, axis, radius)
    return stars


def render_gl_radiance(
    renderer: GLRenderer, scene: Scene, *, tail_cache: TailCache, grain_config: GrainConfig,
    coma_tolerance: float | None = None, catalogue: StarCatalogue | None = None,
) -> NDArray[np.float64]:
    """The radiance image of ``scene`` [W m⁻² sr⁻¹ nm⁻¹] (h, w) from the GL renderer.

    ``catalogue``: the stars to draw (None: the scene's own); ``grain_config`` seeds the
    grains as :func:`renderer.reference.render` does, so both backends get the same ones.
    """
    from renderer.gl.star_pass import StarSplats
    from renderer.grains import grain_streaks, sample_grains
    from renderer.stars import project_stars

    fx = scene.effects
    stars = (
        StarSplats.from_projected(project_stars(scene, catalogue=field_stars(scene, catalogue)))
        if fx.is_on("stars")
        else None
    )
    has_bins = bool(scene.comet.coma.bins)
    tail_map = tail_cache.get(scene) if fx.is_on("tail", False) and has_bins else None
    grains = None
    if fx.is_on("grains", False) and has_bins:
        sample = sample_grains(scene, grain_config, np.random.default_rng(grain_config.seed))
        grains = grain_streaks(scene, sample, grain_config)
    frame = renderer.render(
        scene, stars=stars, read_geometry=False, tail_map=tail_map, grains=grains,
        coma_tolerance=coma_tolerance,
    )
    # clipped in float32, then widened: the same values as clipping the float64 copy (the
    # widening is exact), one 8 MB temporary fewer at 1024²
    return np.clip(frame.radiance, 0.0, None).astype(np.float64)
