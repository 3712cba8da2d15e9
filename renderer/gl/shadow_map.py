"""The nucleus's shadow on itself: a depth map of the mesh seen from the Sun.

The mesh is drawn orthographically along the Sun direction ŝ into a depth texture: in
the Sun frame (e1, e2, ŝ) a point p relative to the nucleus centre lands at
(p·e1, p·e2)/R_b in the map with depth ½ − (p·ŝ)/(2 R_b), so the stored depth is that of
the surface nearest the Sun. A surface point is lit where its own depth, moved a bias
towards the Sun, is not behind the stored one; the comparison is done by the sampler
(``sampler2DShadow`` with linear filtering: the four nearest texels' tests averaged,
Williams 1978 with percentage-closer filtering, Reeves et al. 1987), so shadow edges
come out partly lit like the reference's supersampled edge pixels.

The bias, R_b·2/S · (1 + 2 tan i) km (one map texel, plus the depth change across two
texels on a facet seen at incidence i), keeps a facet from shadowing itself.

Assumptions and limitations: the Sun is a point at infinity (no penumbra); a shadow
detail smaller than a map texel (2 R_b/S, S up to 4096) is lost; facets at grazing
incidence (tan i > 10) use tan i = 10, where their Lommel–Seeliger radiance is small.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np
from numpy.typing import NDArray

__all__ = ["SHADOW_GLSL", "SunShadowMap", "shadow_map_size", "sun_basis"]

MIN_SIZE, MAX_SIZE = 256, 2048

SHADOW_VS = """
#version 430
in vec3 in_rel;               // vertex relative to the nucleus centre, C [km]
uniform mat3 u_sun_basis;     // rows e1, e2, s (C components)
uniform float u_rb;           // bounding radius [km]
void main() {
    vec3 sp = u_sun_basis * in_rel;
    gl_Position = vec4(sp.xy / u_rb, -sp.z / u_rb, 1.0);
}
"""

SHADOW_FS = """
#version 430
void main() {}
"""

# Included by the nucleus pass's fragment shader.
SHADOW_GLSL = """
uniform sampler2DShadow u_shadow_map;
uniform mat3 u_sun_basis;
uniform float u_rb;
uniform float u_texel_km;
// Fraction of the four nearest map texels that see the Sun from surface point p.
float sun_visibility(vec3 p, float mu0) {
    vec3 sp = u_sun_basis * p;
    float tan_i = min(sqrt(max(1.0 - mu0 * mu0, 0.0)) / max(mu0, 1e-3), 10.0);
    float bias = u_texel_km * (1.0 + 2.0 * tan_i);
    vec2 uv = sp.xy / u_rb * 0.5 + 0.5;
    float depth = 0.5 - (sp.z + bias) / (2.0 * u_rb);
    return texture(u_shadow_map, vec3(uv, depth));
}
"""


def sun_basis(s_C: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows e1, e2, ŝ: a right-handed frame with its third axis towards the Sun."""
    s = np.asarray(s_C, dtype=np.float64) / np.linalg.norm(s_C)
    helper = np.array([1.0, 0.0, 0.0]) if abs(s[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, s)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(s, e1), s])


def shadow_map_size(radius_px: float) -> int:
    """Map side: a texel per image pixel across the nucleus, a power of two."""
    want = max(2.0 * radius_px, 1.0)
    return int(min(max(2 ** math.ceil(math.log2(want)), MIN_SIZE), MAX_SIZE))


class SunShadowMap:
    """Depth map of a mesh seen from the Sun, one texture per map size (kept)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=SHADOW_VS, fragment_shader=SHADOW_FS)
        self._targets: dict[int, tuple[moderngl.Texture, moderngl.Framebuffer]] = {}

    def vertex_array(self, vbo: moderngl.Buffer, ibo: moderngl.Buffer) -> moderngl.VertexArray:
        """A VAO over the nucleus pass's (x_px, y_px, z_C, rel_C) vertex buffer."""
        return self.ctx.vertex_array(self.prog, [(vbo, "12x 3f", "in_rel")], ibo)

    def render(
        self, vao: moderngl.VertexArray, basis: NDArray[np.float64], rb_km: float, size: int,
        cull_back: bool = False,
    ) -> moderngl.Texture:
        """Draw the map (restoring the bound framebuffer and viewport); returns its texture.

        ``cull_back``: the mesh is closed and consistently wound, so the surface nearest the
        Sun along any ray is a facet facing it and the others are culled (half the work)."""
        if size not in self._targets:
            tex = self.ctx.depth_texture((size, size))
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.compare_func = "<="
            tex.repeat_x = tex.repeat_y = False
            self._targets[size] = (tex, self.ctx.framebuffer(depth_attachment=tex))
        tex, fbo = self._targets[size]
        prev, viewport = self.ctx.fbo, self.ctx.viewport
        fbo.use()
        self.ctx.viewport = (0, 0, size, size)
        fbo.clear(depth=1.0)
        self.prog["u_sun_basis"].write(basis.T.astype("f4").tobytes())  # column-major
        self.prog["u_rb"].value = rb_km
        self.ctx.enable(moderngl.DEPTH_TEST)
        if cull_back:
            self.ctx.enable(moderngl.CULL_FACE)
            self.ctx.cull_face = "back"
        vao.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        prev.use()
        self.ctx.viewport = viewport
        return tex

    def release(self) -> None:
        for tex, fbo in self._targets.values():
            fbo.release()
            tex.release()
        self._targets.clear()
        self.prog.release()
