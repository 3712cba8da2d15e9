"""The geometric pre-warp on the GPU: a rendered float frame resampled through a remap map.

The map (display pixel → source pixel, the same arrays ``cv2.remap`` takes; built once per
calibration by ``harness.display.geometry.prewarp_maps``) is an RG32F texture of the
display's size. One full-screen triangle: each display pixel fetches its source position and
interpolates the four neighbouring source texels bilinearly with ``texelFetch`` and float32
weights (not the sampler's filtering, whose weights have 8 fractional bits on many GPUs and
on llvmpipe); outside the source the value is 0 (black, as ``cv2.BORDER_CONSTANT``).
The pass reads and writes GL textures, so a GPU frame is pre-warped where it is, before the
display's drive-level pass; :meth:`PrewarpPass.warp_array` uploads and reads back for CPU
callers and tests.

Like the other passes it leaves the context to its owner: call it with ``ctx`` current (the
GL renderer enters its context around a frame; a nested ``with ctx`` would leave none
current on exit).

Assumptions and limitations: single-channel float32 frames; the source keeps pixel centres
at integers (as OpenCV); float32 positions resolve 1/2¹⁴ px on a 1024-px frame
(tests/test_display_prewarp_gl.py compares the pass and ``cv2.remap`` with
``scipy.ndimage.map_coordinates``).
"""

from __future__ import annotations

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.gl.coma_pass import FULLSCREEN_VS

__all__ = ["PrewarpPass"]

_PREWARP_FS = """
#version 430
uniform sampler2D u_src;   // rendered frame, R32F (texelFetch only)
uniform sampler2D u_map;   // display pixel -> source pixel (x, y), RG32F
out float f_out;
float texel(ivec2 p, ivec2 size) {
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, size))) return 0.0;
    return texelFetch(u_src, p, 0).r;
}
void main() {
    ivec2 d = ivec2(gl_FragCoord.xy);
    vec2 s = texelFetch(u_map, d, 0).xy;
    ivec2 size = textureSize(u_src, 0);
    vec2 f0 = floor(s);
    vec2 w = s - f0;
    ivec2 p = ivec2(f0);
    float a = mix(texel(p, size), texel(p + ivec2(1, 0), size), w.x);
    float b = mix(texel(p + ivec2(0, 1), size), texel(p + ivec2(1, 1), size), w.x);
    f_out = mix(a, b, w.y);
}
"""


class PrewarpPass:
    """Resample a ``src_size`` float frame onto the map's (display) grid on the GPU."""

    def __init__(
        self,
        ctx: moderngl.Context,
        map_x: NDArray[np.floating],
        map_y: NDArray[np.floating],
        src_size: tuple[int, int],
    ) -> None:
        mx, my = np.asarray(map_x, np.float32), np.asarray(map_y, np.float32)
        if mx.shape != my.shape or mx.ndim != 2:
            raise ValueError(
                f"a pre-warp map is two arrays of one 2-D shape; got {mx.shape} and {my.shape}"
            )
        self.ctx = ctx
        self.size = (mx.shape[1], mx.shape[0])  # (width, height) of the display
        self.src_size = (int(src_size[0]), int(src_size[1]))
        self.prog = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=_PREWARP_FS)
        self.vao = ctx.vertex_array(self.prog, [])
        self.map = ctx.texture(self.size, 2, np.stack([mx, my], axis=-1).tobytes(), dtype="f4")
        self.out = ctx.texture(self.size, 1, dtype="f4")
        self.fbo = ctx.framebuffer([self.out])
        self.src = ctx.texture(self.src_size, 1, dtype="f4")
        for t in (self.map, self.out, self.src):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def run(self, src: moderngl.Texture) -> moderngl.Texture:
        """Pre-warp the R32F texture ``src`` (of ``src_size``); returns the display texture
        (owned by the pass, overwritten by the next call)."""
        # the caller's framebuffer (or the default one) is bound again after the draw:
        # moderngl rebinds the current one when it creates another, which fails with
        # GL_INVALID_OPERATION once this pass is released
        previous = self.ctx.fbo or self.ctx.detect_framebuffer(0)
        self.fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        src.use(location=0)
        self.map.use(location=1)
        self.prog["u_src"] = 0
        self.prog["u_map"] = 1
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        previous.use()
        return self.out

    def warp_array(self, image: NDArray[np.floating]) -> NDArray[np.float32]:
        """Upload ``image``, pre-warp it, read the display frame back."""
        img = np.ascontiguousarray(image, dtype=np.float32)
        if (img.shape[1], img.shape[0]) != self.src_size:
            raise ValueError(
                f"the pre-warp expected a frame of {self.src_size[0]}×{self.src_size[1]} px; "
                f"got shape {img.shape}"
            )
        self.src.write(img.tobytes())
        data = self.run(self.src).read()
        return np.frombuffer(data, dtype=np.float32).reshape(self.size[1], self.size[0]).copy()

    def release(self) -> None:
        for obj in (self.fbo, self.out, self.map, self.src, self.vao, self.prog):
            obj.release()
