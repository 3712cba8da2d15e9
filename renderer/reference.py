"""The float64 reference renderer: the truth every other backend is measured against.

A frame is the sum of three optically thin layers, each exact in its own terms:

- coma: the closed-form column integral along every pixel-centre ray, all bins
  (:mod:`renderer.coma`), ended at the nucleus surface (its depth) or, for a sphere, at
  the analytic entry point — or, with ``effects.coma_per_pixel`` off, the same integrals
  on an adaptive grid interpolated within a tolerance (:mod:`renderer.coma_adaptive`);
- nucleus: ray-traced shape with Lommel–Seeliger / Lunar–Lambert photometry, limb pixels
  supersampled, a flux-equivalent disc below about a pixel (:mod:`renderer.nucleus`);
- stars: Hipparcos with proper motion and aberration, pixel-integrated PSF splats, hidden
  behind the nucleus (:mod:`renderer.stars`, :mod:`renderer.psf`);
- tail (``effects.tail``): the Finson–Probstein layer added to the coma outside the join
  radius, the sum clamped at zero (:mod:`renderer.tail`);
- grains (``effects.grains``): resolved grains near the camera as motion-blurred streaks,
  seeded by the grain config (:mod:`renderer.grains`).

Radiance is W m⁻² sr⁻¹ nm⁻¹ at the band centre (550 nm). The coma is point-sampled at
pixel centres (it varies on the scale of the distance to the nucleus, ≫ a pixel, except in
the pixels next to the nucleus); the nucleus is area-averaged.

Assumptions and limitations: no extinction by the coma; no coma light scattered off the
nucleus; the image is the ideal pinhole image (distortion belongs to the camera model).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from renderer.coma import coma_radiance
from renderer.coma_adaptive import coma_radiance_adaptive
from renderer.grains import GrainConfig, GrainStreaks, grain_streaks, render_grains, sample_grains
from renderer.nucleus import NucleusImage, equivalent_radius_km, render_nucleus
from renderer.psf import render_stars
from renderer.scene import Scene
from renderer.stars import ProjectedStars
from renderer.tail import TailCache, TailConfig, tail_radiance

__all__ = ["RadianceImage", "render", "camera_rays_N"]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RadianceImage:
    """One rendered frame and its layers.

    ``radiance`` (h, w) total; ``coma`` (h, w) its coma layer; ``nucleus`` the nucleus
    layer with depth and mask (None if switched off); ``stars`` the stars drawn; ``tail``
    the (signed) tail layer and ``grains`` the grain streaks (None when switched off).
    """

    scene: Scene
    radiance: F64
    coma: F64
    nucleus: NucleusImage | None
    stars: ProjectedStars
    tail: F64 | None = None
    grains: GrainStreaks | None = None

    @property
    def peak(self) -> float:
        return float(np.max(self.radiance))


def camera_rays_N(scene: Scene) -> F64:
    """Unit pixel-centre rays in N components, shape (h·w, 3), row-major over pixels."""
    d_C = scene.camera.ray_directions_C().reshape(-1, 3)
    return d_C @ scene.pose.dcm_CN  # d_N = dcm_CNᵀ d_C, as row vectors


def render(
    scene: Scene,
    *,
    tail_config: TailConfig | None = None,
    tail_cache: TailCache | None = None,
    grain_config: GrainConfig | None = None,
    coma_tolerance: float | None = None,
) -> RadianceImage:
    """Render ``scene`` in float64.

    The tail and grains layers are drawn when their effect switches are on: the tail from
    ``tail_cache`` (reused across frames) or a fresh map with ``tail_config``; the grains
    sampled with ``grain_config`` (exposure, pixel noise, seed; default ``GrainConfig()``).
    With ``effects.coma_per_pixel`` False the coma comes from an adaptive grid within
    ``coma_tolerance`` [W m⁻² sr⁻¹ nm⁻¹] of the per-pixel integrals
    (:mod:`renderer.coma_adaptive`; None: its relative default), except with jets on,
    whose cone edges need every pixel.
    """
    cam = scene.camera
    shape = (cam.height_px, cam.width_px)
    fx = scene.effects
    nucleus = render_nucleus(scene) if fx.is_on("nucleus") else None
    # The body that ends coma rays (Nucleus.rays_end_at_surface), drawn even when its light
    # is off, as the GL renderer does.
    body = nucleus
    if body is None and scene.comet.nucleus.rays_end_at_surface:
        body = render_nucleus(dataclasses.replace(scene, effects=dataclasses.replace(
            fx, nucleus=True)))
    coma = np.zeros(shape)
    if fx.is_on("coma") and scene.comet.coma.bins:
        s_stop = None
        if scene.comet.nucleus.rays_end_at_surface and body is not None:
            s_stop = body.depth_km.reshape(-1)
        jets_on = fx.is_on("jets", default=False) and scene.comet.jets.strength > 0
        if not fx.is_on("coma_per_pixel") and not (jets_on and scene.comet.jets.sources):
            coma = coma_radiance_adaptive(
                scene, s_stop, fx.is_on("shadow", default=False), coma_tolerance
            ).image
        else:
            coma = coma_radiance(
                scene.comet.coma,
                scene.sun,
                scene.pose.r_C,
                camera_rays_N(scene),
                equivalent_radius_km(scene.comet.nucleus),
                s_stop_km=s_stop,
                shadow=fx.is_on("shadow", default=False),
                jets=scene.comet.jets if fx.is_on("jets", default=False) else None,
                dcm_PN=scene.comet.nucleus.dcm_PN,
            ).reshape(shape)
    image = coma.copy()
    tail = None
    if fx.is_on("tail", default=False) and scene.comet.coma.bins:
        cache = tail_cache if tail_cache is not None else TailCache(tail_config or TailConfig())
        tail = tail_radiance(scene, cache.get(scene))
        np.maximum(image + tail, 0.0, out=image)
    mask = None if body is None else body.mask
    if nucleus is not None:
        image += nucleus.radiance
    stars = render_stars(scene, image, occlusion_mask=mask)
    streaks = None
    if fx.is_on("grains", default=False) and scene.comet.coma.bins:
        cfg = grain_config or GrainConfig()
        grains = sample_grains(scene, cfg, np.random.default_rng(cfg.seed))
        streaks = grain_streaks(scene, grains, cfg)
        render_grains(scene, streaks, image)
    return RadianceImage(
        scene=scene, radiance=image, coma=coma, nucleus=nucleus, stars=stars, tail=tail,
        grains=streaks,
    )
