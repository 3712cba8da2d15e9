"""The star pass: instanced, pixel-integrated Gaussian PSF splats, added to the frame.

Each star is one instance: a quad over the pixels within ~4.5σ of its sub-pixel position,
given as its nearest pixel and the offset from it (float32 keeps the offset's precision,
not that of a position near 1000 px).
A pixel receives the star's irradiance E times the Gaussian's mass over the pixel's
square, a product of two 1-D normal masses (erfc differences, :mod:`renderer.gl.glsl`),
divided by the pixel's solid angle to give radiance:

    L_pix = E / Ω_pix · M((x − ½ − x₀)/σ, (x + ½ − x₀)/σ) · M((y − ½ − y₀)/σ, (y + ½ − y₀)/σ)

A star whose centre pixel the nucleus covers is hidden entirely (the point source is
behind the nucleus; the PSF is the optics' blur, which acts after occlusion). Resolved
grains' streak samples (:mod:`renderer.grains`) go through the same pass unoccluded: they
lie between the camera and the nucleus.

Assumptions and limitations: Ω_pix = ifov_x · ifov_y at the boresight for every pixel
(the cos³ fall-off of a pinhole's pixel solid angle is < 3e-3 over a 5° field and is the
camera model's business); the footprint is cut at 4.5σ (mass outside < 1e-5).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np
from numpy.typing import ArrayLike, NDArray

from renderer.gl.glsl import COMMON, ERF

__all__ = ["StarPass", "StarSplats"]

FOOTPRINT_SIGMA = 4.5

STAR_VS = """
#version 430
in vec2 in_corner;           // (-1,-1) .. (1,1)
in vec2 in_cell;             // the source's nearest pixel, floor(x + 1/2), integers
in vec3 in_star;             // x - cell, y - cell [px], irradiance [W m^-2 nm^-1]
uniform vec2 u_size;
uniform float u_half_px;     // footprint half-width [px]
uniform sampler2D u_geom;    // nucleus pass: (x_hit, s_hit, hit, radiance)
uniform ivec4 u_box;         // where u_geom holds this frame's nucleus pass
flat out vec3 v_star;
flat out vec2 v_cell;
void main() {
    v_star = in_star;
    v_cell = in_cell;
    vec2 xy = in_cell + in_star.xy;
    ivec2 c = clamp(ivec2(in_cell), ivec2(0), ivec2(u_size) - 1);
    bool inside = all(greaterThanEqual(xy, vec2(-0.5))) && all(lessThan(xy, u_size - 0.5));
    inside = inside && all(greaterThanEqual(c, u_box.xy)) && all(lessThan(c, u_box.zw));
    bool hidden = inside && texelFetch(u_geom, c, 0).z > 0.5;
    vec2 px = xy + in_corner * u_half_px;
    vec2 ndc = (px + 0.5) / u_size * 2.0 - 1.0;
    gl_Position = hidden ? vec4(2.0, 2.0, 2.0, 1.0) : vec4(ndc, 0.0, 1.0);
}
"""

STAR_FS = (
    "#version 430\n"
    + COMMON
    + ERF
    + """
uniform float u_sigma_px;
uniform float u_inv_omega;   // 1 / pixel solid angle [1/sr]
flat in vec3 v_star;
flat in vec2 v_cell;
out vec4 frag;
void main() {
    // (pixel - cell) is an exact small integer, so the offset keeps the sub-pixel position's
    // full float32 precision (x itself, near 1000 px, would be good to only 3e-5 px).
    vec2 off = (gl_FragCoord.xy - 0.5 - v_cell) - v_star.xy;
    vec2 lo = (off - 0.5) / u_sigma_px;
    vec2 hi = (off + 0.5) / u_sigma_px;
    float m = normal_mass(lo.x, hi.x) * normal_mass(lo.y, hi.y);
    frag = vec4(v_star.z * m * u_inv_omega, 0.0, 0.0, 0.0);
}
"""
)


@dataclass(frozen=True, slots=True)
class StarSplats:
    """Point sources to splat: pixel positions and irradiance at the aperture.

    Build it from ``renderer.stars.project_stars(scene)`` with :meth:`from_projected`.
    """

    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    irradiance_W_m2_nm: NDArray[np.float64]

    @staticmethod
    def of(x_px: ArrayLike, y_px: ArrayLike, irradiance_W_m2_nm: ArrayLike) -> StarSplats:
        x = np.atleast_1d(np.asarray(x_px, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y_px, dtype=np.float64))
        e = np.atleast_1d(np.asarray(irradiance_W_m2_nm, dtype=np.float64))
        if not (x.shape == y.shape == e.shape) or x.ndim != 1:
            raise ValueError(
                f"x_px, y_px and irradiance must be 1-D arrays of one length, got shapes "
                f"{x.shape}, {y.shape}, {e.shape}"
            )
        return StarSplats(x, y, e)

    @staticmethod
    def from_projected(projected: object) -> StarSplats:
        """From any object with ``x_px``, ``y_px``, ``irradiance_W_m2_nm`` arrays."""
        return StarSplats.of(
            projected.x_px,
            projected.y_px,
            projected.irradiance_W_m2_nm,
        )

    def __len__(self) -> int:
        return int(self.x_px.shape[0])


class StarPass:
    """Additively blends :class:`StarSplats` into the bound R32F radiance target."""

    def __init__(self, ctx: moderngl.Context, capacity: int = 4096) -> None:
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=STAR_VS, fragment_shader=STAR_FS)
        corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype="f4")
        self.corner_vbo = ctx.buffer(corners.tobytes())
        self.capacity = 0
        self._alloc(capacity)

    def _alloc(self, capacity: int) -> None:
        if self.capacity:
            self.vao.release()
            self.star_vbo.release()
        self.capacity = capacity
        self.star_vbo = self.ctx.buffer(reserve=capacity * 20)
        self.vao = self.ctx.vertex_array(
            self.prog,
            [(self.corner_vbo, "2f", "in_corner"),
             (self.star_vbo, "2f 3f/i", "in_cell", "in_star")],
        )

    def render(
        self,
        stars: StarSplats,
        size: tuple[int, int],
        sigma_px: float,
        pixel_solid_angle_sr: float,
        geom_tex: moderngl.Texture,
        box: tuple[int, int, int, int] | None = None,
        occlude: bool = True,
        half_width_px: float | None = None,
    ) -> None:
        """Splat ``stars``; ``box`` is where ``geom_tex`` is valid (None: everywhere).

        ``occlude`` False: nothing is hidden behind the nucleus (sources in front of it,
        such as grains near the camera). ``half_width_px``: the footprint's half-width
        (default ⌈4.5σ⌉ + ½); r + ½ draws exactly the pixels within r of the source's
        nearest pixel, the window of :func:`renderer.psf.splat_gaussian`.
        """
        n = len(stars)
        if n == 0:
            return
        if n > self.capacity:
            self._alloc(max(n, 2 * self.capacity))
        cx, cy = np.floor(stars.x_px + 0.5), np.floor(stars.y_px + 0.5)
        data = np.stack(
            [cx, cy, stars.x_px - cx, stars.y_px - cy, stars.irradiance_W_m2_nm], axis=1
        )
        self.star_vbo.write(data.astype("f4").tobytes())
        p = self.prog
        p["u_size"].value = size
        half = np.ceil(FOOTPRINT_SIGMA * sigma_px) + 0.5 if half_width_px is None else half_width_px
        p["u_half_px"].value = float(half)
        p["u_sigma_px"].value = sigma_px
        p["u_inv_omega"].value = 1.0 / pixel_solid_angle_sr
        geom_tex.use(1)
        p["u_geom"].value = 1
        full = box if box is not None else (0, 0, size[0], size[1])
        p["u_box"].value = full if occlude else (0, 0, 0, 0)  # an empty box hides nothing
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.ctx.blend_equation = moderngl.FUNC_ADD
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=n)
        self.ctx.disable(moderngl.BLEND)

    def release(self) -> None:
        for obj in (self.vao, self.star_vbo, self.corner_vbo, self.prog):
            obj.release()
