"""The nucleus pass's edge mask on the GPU.

A full-screen pass before the supersampling atlas of :mod:`renderer.gl.nucleus_pass`, so
that nothing but the one-byte-per-pixel edge mask crosses to the CPU (which plans the
tiles from it): :func:`renderer.nucleus.edge_pixels`'s rule evaluated on the pixel-centre
target over the nucleus's box — within one pixel (3 × 3) of a hit/miss boundary, with the
box's outside counted as a miss (scipy's binary morphology, border 0), or a 3 × 3
radiance span over ``_CONTRAST_EDGE`` of its maximum, the window clamped to the box
(scipy's size-3 ``reflect``). The span test is done in float64 (GLSL ``double``) on the
float32 samples, as numpy does, so the two masks are the same bits
(tests/test_gl_nucleus.py checks them equal).

Assumptions and limitations: the radiance of the box's pixels is finite (the pass writes
finite values); the box is the only place the mask is valid.
"""

from __future__ import annotations

import moderngl
import numpy as np

from renderer.nucleus import _CONTRAST_EDGE

__all__ = ["EdgePasses"]

FULLSCREEN_VS = """
#version 430
void main() {  // one triangle over the viewport
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

EDGE_FS = f"""
#version 430
uniform sampler2D u_geom;  // (x_hit, s_hit, hit, radiance): the pixel-centre samples
uniform ivec2 u_origin;    // the box's first pixel
uniform ivec2 u_size;      // the box's size [px]
out float out_edge;
void main() {{
    ivec2 q = ivec2(gl_FragCoord.xy);  // from the box's corner
    float lo = texelFetch(u_geom, u_origin + q, 0).w;
    float hi = lo;
    bool any_hit = false;
    bool all_hit = true;
    for (int dy = -1; dy <= 1; ++dy) {{
        for (int dx = -1; dx <= 1; ++dx) {{
            ivec2 n = q + ivec2(dx, dy);
            bool inside = all(greaterThanEqual(n, ivec2(0))) && all(lessThan(n, u_size));
            vec4 s = texelFetch(u_geom, u_origin + clamp(n, ivec2(0), u_size - 1), 0);
            bool h = inside && s.z > 0.5;  // outside the box: a miss (border 0)
            any_hit = any_hit || h;
            all_hit = all_hit && h;
            lo = min(lo, s.w);  // clamped: size-3 reflect is the nearest in-box pixel
            hi = max(hi, s.w);
        }}
    }}
    precise double span = double(hi) - double(lo);
    precise double bound = {_CONTRAST_EDGE!r}lf * double(hi);
    out_edge = ((any_hit && !all_hit) || span > bound) ? 1.0 : 0.0;
}}
"""

class EdgePasses:
    """The edge-mask pass, with its frame-sized mask target (kept per frame size: on Mesa
    a framebuffer is never released mid-session), which the means pass also draws into
    (colour writes masked: it writes only an image)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.edge_prog = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=EDGE_FS)
        self._edge_vao = ctx.vertex_array(self.edge_prog, [])
        self._masks: dict[tuple[int, int], tuple[moderngl.Texture, moderngl.Framebuffer]] = {}

    def scratch(self, frame: tuple[int, int]) -> moderngl.Framebuffer:
        """A frame-sized framebuffer to draw passes that write only images into (the mask's;
        mask its colour writes)."""
        return self._mask(frame)[1]

    def _mask(self, frame: tuple[int, int]) -> tuple[moderngl.Texture, moderngl.Framebuffer]:
        if frame not in self._masks:
            tex = self.ctx.texture(frame, 1, dtype="f1")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._masks[frame] = (tex, self.ctx.framebuffer([tex]))
        return self._masks[frame]

    def edge_mask(
        self, geom: moderngl.Texture, box: tuple[int, int, int, int]
    ) -> np.ndarray:
        """The edge mask of ``box`` (x0, y0, x1, y1) from the pixel-centre target ``geom``,
        drawn into the mask texture (from its corner) and read back: (h, w) bool."""
        x0, y0, x1, y1 = box
        bw, bh = x1 - x0, y1 - y0
        tex, fbo = self._mask(geom.size)
        self.plain_state()
        fbo.use()
        self.ctx.viewport = (0, 0, bw, bh)
        geom.use(6)
        p = self.edge_prog
        p["u_geom"].value = 6
        p["u_origin"].value = (x0, y0)
        p["u_size"].value = (bw, bh)
        self._edge_vao.render(moderngl.TRIANGLES, vertices=3)
        data = fbo.read(viewport=(0, 0, bw, bh), components=1, dtype="f1")
        return np.frombuffer(data, np.uint8).reshape(bh, bw) > 127

    def plain_state(self) -> None:
        # full-screen passes: every fragment of the viewport, no depth test, no culling
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)

    def release(self) -> None:
        for tex, fbo in self._masks.values():
            fbo.release()
            tex.release()
        for obj in (self._edge_vao, self.edge_prog):
            obj.release()
