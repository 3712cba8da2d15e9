"""A whole GL frame from a scene: the CPU-side layers (stars, tail map, grains) prepared and
handed to :class:`~renderer.gl.frame.GLRenderer`, each only when its effect is on.

The same inputs as :func:`renderer.reference.render` (a tail cache warm across frames, the
grains' config and seed, the adaptive coma's tolerance), so both backends draw the same
layers: the image chain of the loop and the open-loop frame pipeline both render through
here.

Assumptions and limitations: the radiance is clipped at ≥ 0 (float32 rounding of the
signed tail layer) and returned as float64.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Scene

if TYPE_CHECKING:  # typing only: renderer.tail imports astropy
    from renderer.gl.frame import GLRenderer
    from renderer.grains import GrainConfig
    from renderer.stars import StarCatalogue
    from renderer.tail import TailCache

__all__ = ["render_gl_radiance"]


def render_gl_radiance(
    renderer: GLRenderer,
    scene: Scene,
    *,
    tail_cache: TailCache,
    grain_config: GrainConfig,
    coma_tolerance: float | None = None,
    catalogue: StarCatalogue | None = None,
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
        StarSplats.from_projected(project_stars(scene, catalogue=catalogue))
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
    return np.clip(frame.radiance.astype(np.float64), 0.0, None)
