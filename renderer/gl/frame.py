"""The GL renderer's frame API: scene in, float32 radiance image (and depth) out.

Pipeline per frame: nucleus pass (a mesh's Sun depth map; mesh → hit geometry and
nucleus radiance in one RGBA32F target, cleared and drawn only inside the mesh's pixel
box) → coma pass (closed form per pixel, rays ended at the nucleus, plus the nucleus
radiance; the geometry is fetched only inside that box; with the dust tail map added
and clamped at ≥ 0) → star pass (additive PSF splats, hidden behind the nucleus) → grain
pass (the resolved grains' streak samples as the same splats, unoccluded) → readback
into preallocated numpy buffers.

Assumptions and limitations: a sphere nucleus ends the coma rays at the exact inner
sphere (as the float64 reference does with ``s_stop_km=None``) while its image is the
rasterised icosphere, snapped onto the exact sphere per fragment; ellipsoids end the rays
at their exact surface, meshes at the rasterised facets. A
nucleus smaller than ``UNRESOLVED_RADIUS_PX`` — or any nucleus with ``effects.nucleus_mesh``
off — is drawn as a flux-equivalent splat (its disc-integrated irradiance, summed over the
mesh's facets in float64) instead of a mesh; with the switch off the coma rays end at the
inner sphere (as for a sphere nucleus) and neither the mesh nor its Sun depth map is drawn.
Every other switch that is off costs no GL work either: no star or grain splats, no tail
texture, no shadow or jet code in the coma shader (its variants are compiled per case).
Jets (up to ``MAX_JETS`` cones) are rendered by the coma pass when the ``jets`` effect is
on, as in the float64 reference. The tail and grain layers are drawn from what the caller
computed with :mod:`renderer.tail` (its :class:`~renderer.tail.TailCache` lives with the
caller) and :mod:`renderer.grains`, when the ``tail`` / ``grains`` effects are on.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.gl.coma_pass import ComaPass
from renderer.gl.context import create_context
from renderer.gl.display_pass import DisplayPass
from renderer.gl.nucleus_mesh import NucleusMesh, nucleus_mesh
from renderer.gl.nucleus_pass import NucleusPass
from renderer.gl.shadow_map import SunShadowMap
from renderer.gl.star_pass import StarPass, StarSplats
from renderer.gl.tail_layer import TailLayer
from renderer.gl.view import FrameGeometry, frame_geometry
from renderer.nucleus import bounding_radius_km
from renderer.psf import default_radius_px
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Nucleus, Scene

if TYPE_CHECKING:  # typing only: renderer.tail imports astropy
    from renderer.grains import GrainStreaks
    from renderer.tail import TailMap

__all__ = [
    "GLFrame", "GLRenderer", "SAGITTA_PX", "UNRESOLVED_RADIUS_PX", "disc_irradiance_W_m2_nm"
]

UNRESOLVED_RADIUS_PX = 0.5
SAGITTA_PX = 0.05  # largest facet-to-surface gap of a sphere/ellipsoid mesh, in pixels
F32 = NDArray[np.float32]
_R = TypeVar("_R")


@dataclass(frozen=True, slots=True)
class GLFrame:
    """One rendered frame. Row y of each array is image row y (OpenCV convention)."""

    radiance: F32  # (h, w) [W m⁻² sr⁻¹ nm⁻¹]: coma (+ tail) + nucleus + stars (+ grains)
    depth_km: F32  # (h, w) distance camera → nucleus surface [km], inf where none
    x_hit_km: F32  # (h, w) surface hit in the ray's closest-approach coordinate [km]
    nucleus_mask: NDArray[np.bool_]  # (h, w) the nucleus covers the pixel centre


def disc_irradiance_W_m2_nm(scene: Scene, mesh: NucleusMesh) -> float:
    """Disc-integrated irradiance of the nucleus at the camera [W m⁻² nm⁻¹].

    Σ over facets of L(facet) · A μ / Δ² with the pass's own photometry, float64. The
    facets stay in the body frame P (their centres, outward normals and areas are kept per
    mesh): the camera and the Sun are turned into P instead, which gives the same dot
    products for two vectors' rotation instead of every vertex's (the flux-equivalent disc
    is what a skipped mesh costs: ~18 ms a frame at 20 480 facets otherwise).
    """
    nuc = scene.comet.nucleus
    centre, nrm, area2 = _facets_P(mesh)
    dcm_PN = nuc.dcm_PN
    to_cam = dcm_PN @ scene.pose.r_C - centre
    dist = np.sqrt(np.einsum("ij,ij->i", to_cam, to_cam))
    s = dcm_PN @ scene.sun.s_hat
    mu0 = nrm @ s
    mu = np.einsum("ij,ij->i", nrm, to_cam) / dist
    lit = (mu0 > 0) & (mu > 0)
    cos_alpha = (to_cam @ s) / dist
    alpha_deg = np.degrees(np.arccos(np.clip(cos_alpha, -1.0, 1.0)))
    f = 10.0 ** (-0.4 * nuc.phase_coeff_mag_deg * alpha_deg)
    ls = 2.0 * np.where(lit, mu0 / np.where(lit, mu0 + mu, 1.0), 0.0)
    if nuc.shading == "lunar-lambert":
        i_f = nuc.albedo * f * (nuc.lunar_lambert_L * ls + (1 - nuc.lunar_lambert_L) * 1.5 * mu0)
    else:
        i_f = nuc.albedo * f * ls
    rad = np.where(lit, i_f, 0.0) * solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
    solid = 0.5 * area2 * np.where(lit, mu, 0.0) / (dist * dist)
    return float(np.sum(rad * solid))


_FACETS: dict[int, tuple[NucleusMesh, tuple[NDArray[np.float64], ...]]] = {}


def _facets_P(mesh: NucleusMesh) -> tuple[NDArray[np.float64], ...]:
    """The mesh's facet centres, outward unit normals (star-shaped bodies) and doubled
    areas in its body frame, computed once per mesh object."""
    hit = _FACETS.get(id(mesh))
    if hit is not None and hit[0] is mesh:
        return hit[1]
    tri = np.asarray(mesh.vertices_P_km, dtype=np.float64)[mesh.faces]
    centre = tri.mean(axis=1)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    nrm = cross / area2[:, None]
    nrm *= np.sign(np.sum(nrm * centre, axis=1))[:, None]  # outward for star-shaped bodies
    if len(_FACETS) >= 8:
        _FACETS.pop(next(iter(_FACETS)))
    _FACETS[id(mesh)] = (mesh, (centre, nrm, area2))
    return centre, nrm, area2


@functools.lru_cache(maxsize=4)
def _finest_mesh(nucleus: Nucleus, subdivisions: int) -> NucleusMesh:
    return nucleus_mesh(nucleus, subdivisions)


class _PassClock:
    """Per-stage wall times for GLRenderer.render's ``pass_ms`` (no-op without it)."""

    def __init__(self, ctx: moderngl.Context, out: dict[str, float] | None) -> None:
        self.ctx, self.out = ctx, out
        self.t = time.perf_counter()

    def mark(self, name: str) -> None:
        if self.out is None:
            return
        self.ctx.finish()
        now = time.perf_counter()
        self.out[name] = self.out.get(name, 0.0) + 1e3 * (now - self.t)
        self.t = now


class _Targets:
    """Render targets for one image size."""

    def __init__(self, ctx: moderngl.Context, w: int, h: int) -> None:
        self.size = (w, h)
        self.geom = ctx.texture((w, h), 4, dtype="f4")  # (x_hit, s_hit, hit, radiance)
        self.geom.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.depth = ctx.depth_texture((w, h))
        self.nuc_fbo = ctx.framebuffer([self.geom], self.depth)
        self.out = ctx.texture((w, h), 1, dtype="f4")
        self.out_fbo = ctx.framebuffer([self.out])
        # Readback straight into preallocated host memory: no per-frame allocation.
        self.radiance = np.empty((h, w), np.float32)
        self.geom_host = np.empty((h, w, 4), np.float32)

    def release(self) -> None:
        for obj in (self.nuc_fbo, self.out_fbo, self.geom, self.depth, self.out):
            obj.release()


def _context_current(method: Callable[..., _R]) -> Callable[..., _R]:
    """Runs a GLRenderer method with the renderer's context current."""

    @functools.wraps(method)
    def run(self: GLRenderer, *args: object, **kwargs: object) -> _R:
        with self.ctx:
            return method(self, *args, **kwargs)

    return run


class GLRenderer:
    """moderngl renderer of a :class:`~renderer.scene.Scene`.

    >>> r = GLRenderer()                                             # doctest: +SKIP
    >>> stars = StarSplats.of([10.2], [20.7], [1e-13])              # doctest: +SKIP
    >>> frame = r.render(scene, stars=stars)                         # doctest: +SKIP
    """

    def __init__(
        self,
        ctx: moderngl.Context | None = None,
        subdivisions: int = 5,
        self_shadowing: bool = True,
    ) -> None:
        self._owns_ctx = ctx is None
        self.ctx = ctx if ctx is not None else create_context()
        self.self_shadowing = self_shadowing  # may be switched between frames
        self.subdivisions = subdivisions
        # Every GL call runs with this renderer's context current: a process may hold several
        # contexts (one per renderer), and after one is released none is current.
        with self.ctx:
            # A mesh's shadow on itself: one Sun depth map, kept (see _targets_for on Mesa).
            self.shadows = SunShadowMap(self.ctx)
            self.coma = ComaPass(self.ctx)
            self.stars = StarPass(self.ctx)
            self.tail = TailLayer(self.ctx)
        self._grains: StarPass | None = None  # own buffer: built on the first grains frame
        self._display: DisplayPass | None = None  # drive-level mapping, built on first use
        self._targets: dict[tuple[int, int], _Targets] = {}
        self._nucleus: dict[tuple[Nucleus, int], NucleusPass] = {}

    def _targets_for(self, w: int, h: int) -> _Targets:
        # Kept per size, not re-created: on Mesa, creating a framebuffer after releasing
        # another raises GL_INVALID_OPERATION inside moderngl's rebinding.
        if (w, h) not in self._targets:
            self._targets[(w, h)] = _Targets(self.ctx, w, h)
        return self._targets[(w, h)]

    def _level(self, nucleus: Nucleus, g: FrameGeometry) -> int:
        """The coarsest icosphere level whose sagitta is under ``SAGITTA_PX`` in this frame.

        A level-k icosphere's edges subtend θ_k ≈ 63.4°/2ᵏ, its facets lie within
        R θ_k²/8 of the sphere (R the largest semi-axis, which bounds an ellipsoid's
        too); rasterising 20 480 facets when a few hundred draw the same silhouette
        costs llvmpipe milliseconds a frame.
        """
        if nucleus.shape == "mesh":
            return self.subdivisions
        r_km = float(nucleus.radius_km) if nucleus.shape == "sphere" else max(
            nucleus.semi_axes_km
        )
        r_px = r_km / float(np.linalg.norm(g.n_C_km)) * max(g.f_px)
        for k in range(1, self.subdivisions):
            theta = math.radians(63.43494882) / 2**k
            if r_px * theta * theta / 8.0 <= SAGITTA_PX:
                return k
        return self.subdivisions

    def _nucleus_pass(self, nucleus: Nucleus, level: int) -> NucleusPass:
        if any(key[0] != nucleus for key in self._nucleus):
            for npass in self._nucleus.values():
                npass.release()
            self._nucleus.clear()
        if (nucleus, level) not in self._nucleus:
            mesh = nucleus_mesh(nucleus, level)
            self._nucleus[(nucleus, level)] = NucleusPass(self.ctx, mesh, self.shadows)
        return self._nucleus[(nucleus, level)]

    def _projected_radius_px(self, g: FrameGeometry, mesh: NucleusMesh) -> float:
        dist = float(np.linalg.norm(g.n_C_km))
        return mesh.bounding_radius_km / dist * max(g.f_px)

    @_context_current
    def render(
        self,
        scene: Scene,
        stars: StarSplats | None = None,
        read_geometry: bool = True,
        pass_ms: dict[str, float] | None = None,
        tail_map: TailMap | None = None,
        grains: GrainStreaks | None = None,
        coma_tolerance: float | None = None,
    ) -> GLFrame:
        """Render ``scene`` (plus ``stars`` if given and the stars effect is on), with this
        renderer's context current.

        ``coma_tolerance`` [W m⁻² sr⁻¹ nm⁻¹] with ``effects.coma_per_pixel`` off: the coma
        at a reduced rate, interpolated where the measured error is within it
        (:mod:`renderer.gl.coma_reduced`; per pixel with the tail; jets are added exactly
        over their footprints); without a tolerance every pixel is integrated.

        ``tail_map`` (from :func:`renderer.tail.tail_map` or a
        :class:`~renderer.tail.TailCache`): drawn when ``effects.tail`` is on, uploaded only
        when it is a different map from the last frame's. ``grains`` (from
        :func:`renderer.grains.grain_streaks`): drawn when ``effects.grains`` is on. Both
        are skipped, as in the reference, for a coma without bins.

        ``pass_ms``, if given, receives each stage's wall time [ms] (setup, nucleus, coma,
        stars, grains when drawn, readback), the GL queue drained after each (which costs a
        little overlap).
        """
        clock = _PassClock(self.ctx, pass_ms)
        g = frame_geometry(scene)
        w, h = g.width_px, g.height_px
        t = self._targets_for(w, h)
        ctx = self.ctx
        t.nuc_fbo.use()
        ctx.viewport = (0, 0, w, h)  # after use(): a framebuffer keeps its own viewport
        # The geometry target is valid inside `box` only (cleared there, drawn there); the
        # coma and star passes read it nowhere else. Read back, it must be valid everywhere.
        full = (0, 0, w, h)
        box = full if read_geometry else (0, 0, 0, 0)
        if read_geometry:
            t.nuc_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        clock.mark("setup")
        fx = scene.effects
        nucleus_on = fx.is_on("nucleus")
        splats = stars if (stars is not None and fx.is_on("stars")) else None
        nuc = scene.comet.nucleus
        # effects.nucleus_mesh off: the flux-equivalent disc, and the coma rays end at the
        # inner sphere as for a sphere nucleus (no mesh pass, no Sun depth map)
        as_disc = nucleus_on and fx.nucleus_mesh is False
        # otherwise where rays end has one definition with the reference (scene.py)
        use_stop = nuc.rays_end_at_surface and not as_disc
        if nucleus_on or use_stop:
            npass = None if as_disc else self._nucleus_pass(nuc, self._level(nuc, g))
            resolved = (npass is not None
                        and self._projected_radius_px(g, npass.mesh) >= UNRESOLVED_RADIUS_PX)
            if npass is not None and (resolved or not nucleus_on):
                # the Sun depth map only shades the nucleus's light: not drawn when it is off
                drawn = npass.upload(scene, g, self.self_shadowing and nucleus_on)
                if not read_geometry and drawn[2] > drawn[0]:
                    box = drawn
                    x0, y0, x1, y1 = box
                    t.nuc_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0,
                                    viewport=(x0, y0, x1 - x0, y1 - y0))
                # Off: its geometry still ends the rays; its light is off.
                npass.render(scene, g, light=nucleus_on)
            elif g.in_front:  # behind the camera its projection is the mirror point
                # The flux of the finest mesh, whatever level would have been drawn.
                disc = disc_irradiance_W_m2_nm(scene, _finest_mesh(nuc, self.subdivisions))
                px = g.px_n_int[0] + g.px_n_frac[0], g.px_n_int[1] + g.px_n_frac[1]
                nucleus_splat = StarSplats.of([px[0]], [px[1]], [disc])
                splats = nucleus_splat if splats is None else StarSplats.of(
                    np.r_[splats.x_px, px[0]], np.r_[splats.y_px, px[1]],
                    np.r_[splats.irradiance_W_m2_nm, disc],
                )
        clock.mark("nucleus")
        has_bins = bool(scene.comet.coma.bins)
        tail = None
        if tail_map is not None and fx.is_on("tail", False) and has_bins:
            tail = self.tail.prepare(scene, tail_map)
        t.out_fbo.use()
        ctx.viewport = (0, 0, w, h)
        self.coma.render(
            g, scene.comet.coma.phase, t.geom, use_stop,
            fx.is_on("shadow", False), fx.is_on("coma"), box, tail=tail,
            tolerance=None if fx.is_on("coma_per_pixel") else coma_tolerance,
            r_bound_km=bounding_radius_km(nuc),
        )
        clock.mark("coma")
        if splats is not None:
            cam = scene.camera
            self.stars.render(
                splats, (w, h), scene.stars.psf_sigma_px, cam.ifov_rad * cam.ifov_rad, t.geom,
                box,
            )
        clock.mark("stars")
        if (grains is not None and fx.is_on("grains", False) and has_bins
                and grains.sample_x_px.size):
            if self._grains is None:
                self._grains = StarPass(ctx)
            cam = scene.camera
            samples = StarSplats.of(
                grains.sample_x_px, grains.sample_y_px, grains.sample_irradiance_W_m2_nm
            )
            # radiance = sample irradiance / ifov², on renderer.grains.render_grains's window:
            # at the stars' 4.5σ a diagonal streak's fringe pixels would lose ~1e-3 of
            # themselves (its samples beyond the axis-aligned square are cut)
            sigma = scene.stars.psf_sigma_px
            self._grains.render(
                samples, (w, h), sigma, cam.ifov_rad * cam.ifov_rad, t.geom, box,
                occlude=False, half_width_px=default_radius_px(sigma) + 0.5,
            )
            clock.mark("grains")
        t.out_fbo.read_into(t.radiance, components=1, dtype="f4")
        radiance = t.radiance.copy()
        clock.mark("readback")
        if not read_geometry:
            empty = np.empty((0, 0), np.float32)
            return GLFrame(radiance, empty, empty, np.empty((0, 0), bool))
        t.geom.read_into(t.geom_host)
        geom = t.geom_host
        mask = geom[..., 2] > 0.5
        depth = np.where(mask, geom[..., 1], np.float32(np.inf)).astype(np.float32)
        return GLFrame(radiance, depth, geom[..., 0].copy(), mask)

    def display_pass(self) -> DisplayPass:
        """This context's drive-level pass (:mod:`renderer.gl.display_pass`), kept for the
        renderer's life (framebuffers are never released mid-session on Mesa, see
        _targets_for); call with the context current."""
        if self._display is None:
            self._display = DisplayPass(self.ctx)
        return self._display

    def release(self) -> None:
        """Free the GL objects (the context too, if this renderer created it)."""
        with self.ctx:
            self._release_objects()
        if self._owns_ctx:
            self.ctx.release()

    def _release_objects(self) -> None:
        self.coma.release()
        self.stars.release()
        self.tail.release()
        if self._grains is not None:
            self._grains.release()
            self._grains = None
        if self._display is not None:
            self._display.release()
            self._display = None
        for t in self._targets.values():
            t.release()
        self._targets.clear()
        for npass in self._nucleus.values():
            npass.release()
        self._nucleus.clear()
        self.shadows.release()
