"""One entry point over the three backends: ``reference`` (float64 numpy), ``gl`` (moderngl,
the exact coma in a fragment shader) and ``planes`` (the seed paper's emissive planes,
coma only, kept as the baseline).

Assumptions and limitations: one GL context per process, created on first use and kept
(creating contexts per frame costs more than rendering one).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Scene

if TYPE_CHECKING:
    from renderer.gl.frame import GLRenderer

__all__ = ["Backend", "render_with_backend"]

Backend = Literal["reference", "gl", "planes"]


@lru_cache(maxsize=1)
def _gl_renderer() -> GLRenderer:
    from renderer.gl.frame import GLRenderer

    return GLRenderer()


def render_with_backend(scene: Scene, backend: Backend, n_planes: int = 64) -> NDArray[np.float64]:
    """The scene's radiance image [W m⁻² sr⁻¹ nm⁻¹] from ``backend``."""
    if backend == "reference":
        from renderer.reference import render

        return render(scene).radiance
    if backend == "gl":
        from renderer.gl.star_pass import StarSplats
        from renderer.stars import project_stars

        renderer = _gl_renderer()
        fx = scene.effects
        stars = None
        if fx.is_on("stars"):
            stars = StarSplats.from_projected(project_stars(scene))
        tail_map, grains = None, None
        if scene.comet.coma.bins and fx.is_on("tail", False):
            from renderer.tail import TailCache, TailConfig

            tail_map = TailCache(TailConfig()).get(scene)  # as renderer.reference.render
        if scene.comet.coma.bins and fx.is_on("grains", False):
            from renderer.grains import GrainConfig, grain_streaks, sample_grains

            cfg = GrainConfig()  # as renderer.reference.render draws them by default
            grains = grain_streaks(
                scene, sample_grains(scene, cfg, np.random.default_rng(cfg.seed)), cfg
            )
        frame = renderer.render(
            scene, stars=stars, read_geometry=False, tail_map=tail_map, grains=grains
        )
        return frame.radiance.astype(np.float64)
    if backend == "planes":
        from renderer.planes import PlanesRenderer

        ctx = _gl_renderer().ctx
        with ctx:  # the planes' GL objects live in the GL renderer's context
            planes = PlanesRenderer(ctx)
            planes.bake(scene, n_planes)
            return planes.render(scene).astype(np.float64)
    raise ValueError(f"unknown backend {backend!r}: expected 'reference', 'gl' or 'planes'")
