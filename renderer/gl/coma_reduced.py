"""The coma at a reduced rate: exact integrals on a lattice, bilinear where that is proven
within a tolerance by measurement, exact per pixel elsewhere — the GL analogue of
:mod:`renderer.coma_adaptive` (one level instead of a quadtree).

Three draws, all of the same closed form:

1. **lattice**: the coma pass's shader at every ``HALF_STEP``-th pixel centre (pixel
   coordinates (4i, 4j), past the last row/column where the image is not a multiple) into
   a small R32F target — 1/16 of the pixels;
2. **cells**: one fragment per ``CELL_PX``² cell tests its 3 × 3 lattice samples as
   :func:`renderer.adaptive_grid.refine_bilinear` does: the five mid-points (edge centres
   and centre) against the bilinear interpolation of the four corners. A cell passes when
   the largest difference is within the tolerance and the cell is outside the *exact zone*
   (:mod:`renderer.coma_adaptive`'s: the nucleus's bounding sphere, the shadow cylinder's
   edge — shadow on or off — and the coma's outer limb, each widened by the cell's
   half-diagonal and two pixels); a non-finite sample fails it;
3. **pixels**: the coma pass proper, in its ``REDUCED`` variant: a pixel of a passing cell
   is the bilinear interpolation of the cell's half-step samples (its error, for a field
   quadratic over the cell, is a quarter of the measured one: ≤ tol/4), every other pixel
   the exact per-pixel integral. Cells are 8 × 8 pixels, aligned to llvmpipe's
   fragment blocks, so the branch is coherent.

Assumptions and limitations: as for the float64 adaptive grid the test is a posteriori,
not a proof (tests/test_gl_coma_reduced.py measures the real error against the per-pixel
pass); used only without jets (their cone edges need every pixel) and without the tail
layer (its map has its own grid); the lattice samples carry no nucleus depth, so every
cell the nucleus can touch is in the exact zone.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from renderer.gl.glsl import COMMON, NUCLEUS_RAY, RAY
from renderer.gl.view import FrameGeometry

__all__ = [
    "CELLS_VS",
    "CELL_PX",
    "HALF_STEP",
    "ReducedTargets",
    "cells_fragment_shader",
    "interp_fragment_shader",
    "worth_it",
    "zone_uniforms",
]

CELL_PX = 8
HALF_STEP = CELL_PX // 2
_ZONE_PAD_PX = 2.0

CELLS_FS = """
uniform sampler2D u_lattice;
uniform float u_tol;          // [W m-2 sr-1 nm-1]
uniform float u_b_nucleus;    // b below which a ray (ahead) is in the nucleus zone [km]
uniform float u_R_shadow;     // shadow-axis distance of the zone [km]
uniform float u_R_max;        // outer limb (< 0: none)
uniform float u_limb_pad;     // |b - R_max| of the limb zone [km]
out vec4 frag;

float at(ivec2 p) { return texelFetch(u_lattice, p, 0).r; }

void main() {
    ivec2 c = ivec2(gl_FragCoord.xy);
    ivec2 o = 2 * c;
    float s00 = at(o), s10 = at(o + ivec2(1, 0)), s20 = at(o + ivec2(2, 0));
    float s01 = at(o + ivec2(0, 1)), s11 = at(o + ivec2(1, 1)), s21 = at(o + ivec2(2, 1));
    float s02 = at(o + ivec2(0, 2)), s12 = at(o + ivec2(1, 2)), s22 = at(o + ivec2(2, 2));
    float err = abs(s10 - 0.5 * (s00 + s20));
    err = max(err, abs(s01 - 0.5 * (s00 + s02)));
    err = max(err, abs(s21 - 0.5 * (s20 + s22)));
    err = max(err, abs(s12 - 0.5 * (s02 + s22)));
    err = max(err, abs(s11 - 0.25 * ((s00 + s20) + (s02 + s22))));
    bool fail = !(err <= u_tol);   // NaN fails too
    float sum = s00 + s10 + s20 + s01 + s11 + s21 + s02 + s12 + s22;
    fail = fail || isinf(sum) || isnan(sum);
    // The zone, from the cell centre's ray (b and c = n x d in the shader's stable form).
    vec2 px = vec2(c * CELL) + 0.5 * float(CELL - 1);
    vec3 w = ray_uv1(px);
    float inv_norm = inversesqrt(dot(w, w));
    vec3 d = w * inv_norm;
    vec3 cr;
    float t0;
    nucleus_ray(px, w, inv_norm, d, cr, t0);
    float b = sqrt(dot(cr, cr));
    fail = fail || (t0 < 0.0 && b <= u_b_nucleus) || u_b_nucleus < 0.0;
    float dl = dot(d, u_s);
    fail = fail || abs(dot(cr, u_s)) <= u_R_shadow * sqrt(max(1.0 - dl * dl, 0.0));
    fail = fail || (u_R_max >= 0.0 && abs(b - u_R_max) <= u_limb_pad);
    frag = vec4(fail ? 1.0 : 0.0, 0.0, 0.0, 0.0);
}
"""


# The sampler's bilinear filter at node coordinates (pixel / HALF): one filtered fetch,
# which llvmpipe computes in float32 for an R32F texture (four texelFetch cost ~4x more).
INTERP_FS = """
#version 430
uniform sampler2D u_lattice;
out vec4 frag;
void main() {
    vec2 node = (gl_FragCoord.xy - 0.5) / float(HALF) + 0.5;
    frag = vec4(texture(u_lattice, node / vec2(textureSize(u_lattice, 0))).r, 0.0, 0.0, 0.0);
}
"""

# One instanced quad per cell; a cell that passed collapses to a point outside the clip
# volume, so the exact pass's fragments are rasterised only in the failed cells (llvmpipe
# runs both sides of a branch, so a branch in the fragment shader would save nothing).
CELLS_VS = f"""
#version 430
uniform sampler2D u_cells;
uniform ivec2 u_cells_size;
uniform vec2 u_image_size;  // [px] the target's
void main() {{
    ivec2 cell = ivec2(gl_InstanceID % u_cells_size.x, gl_InstanceID / u_cells_size.x);
    if (texelFetch(u_cells, cell, 0).r < 0.5) {{
        gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
        return;
    }}
    vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1));
    vec2 px = vec2(cell * {CELL_PX}) + corner * float({CELL_PX});
    gl_Position = vec4(px / u_image_size * 2.0 - 1.0, 0.0, 1.0);
}}
"""


def interp_fragment_shader() -> str:
    return INTERP_FS.replace("HALF", str(HALF_STEP))


def cells_fragment_shader() -> str:
    return ("#version 430\n" + f"#define CELL {CELL_PX}\n" + COMMON + RAY + NUCLEUS_RAY + CELLS_FS)


def zone_uniforms(g: FrameGeometry, r_bound_km: float) -> dict[str, float]:
    """The exact zone's thresholds for this frame (module docstring), widened by a cell's
    half-diagonal and two pixels (one pixel is ≤ 1/f rad anywhere in a pinhole image)."""
    r = float(np.linalg.norm(g.n_C_km))
    pad = (CELL_PX / math.sqrt(2.0) + _ZONE_PAD_PX) / min(g.f_px)
    theta = math.asin(r_bound_km / r) + pad if r > r_bound_km else math.pi
    # (a zone reaching 90° from the nucleus: every cell, as inside the bounding sphere)
    b_nuc = r * math.sin(theta) if theta < math.pi / 2 else -1.0
    r_shadow = g.R_inner_km + pad * r
    limb = -1.0
    limb_pad = 0.0
    if g.R_max_km is not None and r > g.R_max_km:
        limb, limb_pad = g.R_max_km, pad * r
    return {"u_b_nucleus": b_nuc, "u_R_shadow": r_shadow, "u_R_max": limb,
            "u_limb_pad": limb_pad}


def worth_it(g: FrameGeometry, r_bound_km: float, max_fraction: float = 0.3) -> bool:
    """Whether the reduced rate can pay: not when the nucleus's exact zone alone covers
    more than ``max_fraction`` of the image (a failed cell drawn as its own quad costs
    llvmpipe ~2.5× the full-screen pass per pixel)."""
    b_nuc = zone_uniforms(g, r_bound_km)["u_b_nucleus"]
    if b_nuc < 0:
        return False
    r = float(np.linalg.norm(g.n_C_km))
    radius_px = math.tan(math.asin(min(b_nuc / r, 1.0))) * max(g.f_px)
    return math.pi * radius_px**2 <= max_fraction * g.width_px * g.height_px


def lattice_size(w: int, h: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(lattice w, h) and (cells w, h) covering an image of w × h pixels."""
    cx, cy = -(-(w - 1) // CELL_PX), -(-(h - 1) // CELL_PX)
    cx, cy = max(cx, 1), max(cy, 1)
    return (2 * cx + 1, 2 * cy + 1), (cx, cy)


class ReducedTargets:
    """The lattice and cell targets for one image size, and the cells program."""

    def __init__(self, ctx: moderngl.Context, w: int, h: int,
                 cells_prog: moderngl.Program, interp_prog: moderngl.Program) -> None:
        (lw, lh), (cw, ch) = lattice_size(w, h)
        self.lattice_size, self.cells_size = (lw, lh), (cw, ch)
        self.lattice = ctx.texture((lw, lh), 1, dtype="f4")
        self.lattice.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.lattice.repeat_x = self.lattice.repeat_y = False
        self.lattice_fbo = ctx.framebuffer([self.lattice])
        self.cells = ctx.texture((cw, ch), 1, dtype="f4")
        self.cells.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.cells_fbo = ctx.framebuffer([self.cells])
        self.cells_vao = ctx.vertex_array(cells_prog, [])
        self.interp_vao = ctx.vertex_array(interp_prog, [])

    def release(self) -> None:
        for obj in (self.cells_vao, self.interp_vao, self.lattice_fbo, self.cells_fbo,
                    self.lattice, self.cells):
            obj.release()
