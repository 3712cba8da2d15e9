"""The seed paper's planes method as a GL backend: N emissive, transparent, textured planes.

N planes perpendicular to the camera → nucleus axis ê (camera-facing at bake time, then
fixed, as in the paper's UPBGE scene) sit at the centres of N equal slabs spanning
±10⁴ km along ê, each 10⁴ km square. Plane k carries a T×T texture of the coma column
integrated along ê over its slab (exact closed form, :func:`renderer.coma_integral.
column_integrals`, float64, weighted by the bins' W0..W2), the part behind the nucleus
removed; the GPU draws the planes additively blended, sampling the textures bilinearly and
multiplying by the phase function and 1/|d·ê| (the ray's path through a slab).

Its errors are the method's own: the coma beyond ±10⁴ km (axially) and ±5·10³ km
(laterally) is missing, and the 1/ρ column near the nucleus is sampled on the texel grid
(10⁴ km / T per texel) and linearly interpolated, which cannot follow a profile whose
scale near the nucleus is a few km.

Assumptions and limitations: sphere nucleus (the texture cut uses the inner sphere);
planes are baked for one camera position (:meth:`PlanesRenderer.bake`).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.coma_integral import column_integrals
from renderer.gl.coma_pass import set_phase_uniforms
from renderer.gl.context import create_context
from renderer.gl.glsl import COMMON, PHASE, RAY
from renderer.gl.view import frame_geometry
from renderer.scene import Scene

__all__ = ["PlanesRenderer", "PlaneStack", "bake_planes"]

AXIAL_HALF_KM = 1e4
PLANE_SIZE_KM = 1e4

PLANES_VS = """
#version 430
in vec2 in_corner;          // (-1,-1)..(1,1)
uniform vec3 u_centre;      // nucleus relative to the camera, C [km]
uniform vec3 u_axis;        // e_hat (camera -> nucleus), C
uniform vec3 u_e1;
uniform vec3 u_e2;
uniform float u_half_size;
uniform float u_z0;         // first plane's offset along e_hat [km]
uniform float u_dz;
uniform vec2 u_size;
uniform vec2 u_c;
uniform vec2 u_f;
out vec3 v_uvl;
void main() {
    float z = u_z0 + u_dz * float(gl_InstanceID);
    vec3 p = u_centre + z * u_axis + u_half_size * (in_corner.x * u_e1 + in_corner.y * u_e2);
    vec2 px = u_c + u_f * p.xy / p.z;
    vec2 ndc = (px + 0.5) / u_size * 2.0 - 1.0;
    gl_Position = vec4(ndc * p.z, 0.0, p.z);
    v_uvl = vec3(in_corner * 0.5 + 0.5, float(gl_InstanceID));
}
"""

PLANES_FS = (
    "#version 430\n"
    + COMMON
    + PHASE
    + RAY
    + """
uniform sampler2DArray u_tex;
uniform vec3 u_axis;
uniform vec3 u_s;
in vec3 v_uvl;
out vec4 frag;
void main() {
    vec3 w = ray_uv1(pixel_coords());
    vec3 d = w / sqrt(dot(w, w));
    float col = texture(u_tex, v_uvl).r;
    frag = vec4(col * phase_function(phase_angle(d, u_s)) / abs(dot(d, u_axis)), 0, 0, 0);
}
"""
)


@dataclass(frozen=True, slots=True)
class PlaneStack:
    """Baked planes: textures (N, T, T) of W·I along ê per slab, and their frame (C)."""

    columns: NDArray[np.float32]  # (N, T, T) [W m⁻² sr⁻¹ nm⁻¹ km⁰] × E/π folded in
    axis_C: NDArray[np.float64]
    e1_C: NDArray[np.float64]
    e2_C: NDArray[np.float64]
    z0_km: float
    dz_km: float


def bake_planes(scene: Scene, n_planes: int, texels: int = 256) -> PlaneStack:
    """Textures of the slab columns for the camera of ``scene`` (float64 closed form)."""
    if n_planes < 1 or texels < 2:
        raise ValueError(f"need ≥ 1 plane and ≥ 2 texels, got {n_planes} and {texels}")
    g = frame_geometry(scene)
    axis = g.n_C_km / np.linalg.norm(g.n_C_km)
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    dz = 2 * AXIAL_HALF_KM / n_planes
    z_c = -AXIAL_HALF_KM + dz * (np.arange(n_planes) + 0.5)
    # Texel centres (texture coordinate (i + 0.5)/T over the plane's [-1, 1] corners).
    t = ((np.arange(texels) + 0.5) / texels * 2.0 - 1.0) * PLANE_SIZE_KM / 2
    xi, eta = np.meshgrid(t, t)  # row = η (v), column = ξ (u)
    b = np.hypot(xi, eta).ravel()
    q = xi.ravel()[:, None] * e1 + eta.ravel()[:, None] * e2
    gamma = np.where(b > 0, (q @ g.s_C) / np.where(b > 0, b, 1.0), 0.0)
    delta = float(axis @ g.s_C)
    R = g.R_inner_km
    with np.errstate(invalid="ignore"):
        h = np.where(b < R, np.sqrt(np.clip((R - b) * (R + b), 0.0, None)), np.inf)
    cols = np.empty((n_planes, texels * texels))
    w = np.asarray(g.weights)
    for k, zc in enumerate(z_c):
        lo = np.full_like(b, zc - dz / 2)
        hi = np.where(np.isfinite(h), np.minimum(zc + dz / 2, -h), zc + dz / 2)
        i0, i1, i2 = column_integrals(b, lo, hi, gamma, np.full_like(b, delta))
        cols[k] = w[0] * i0 + w[1] * i1 + w[2] * i2
    return PlaneStack(
        cols.reshape(n_planes, texels, texels).astype(np.float32), axis, e1, e2,
        float(z_c[0]), float(dz),
    )


class PlanesRenderer:
    """Draws a :class:`PlaneStack` for a scene (coma only) and reads the image back."""

    def __init__(self, ctx: moderngl.Context | None = None) -> None:
        self.ctx = ctx if ctx is not None else create_context()
        self.prog = self.ctx.program(vertex_shader=PLANES_VS, fragment_shader=PLANES_FS)
        corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype="f4")
        self.vbo = self.ctx.buffer(corners.tobytes())
        self.vao = self.ctx.vertex_array(self.prog, [(self.vbo, "2f", "in_corner")])
        self._fbos: dict[tuple[int, int], moderngl.Framebuffer] = {}
        self._tex: moderngl.TextureArray | None = None
        self._stack: PlaneStack | None = None

    def bake(self, scene: Scene, n_planes: int, texels: int = 256) -> None:
        self.upload(bake_planes(scene, n_planes, texels))

    def upload(self, stack: PlaneStack) -> None:
        if self._tex is not None:
            self._tex.release()
        n, t, _ = stack.columns.shape
        self._tex = self.ctx.texture_array((t, t, n), 1, stack.columns.tobytes(), dtype="f4")
        self._tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._tex.repeat_x = self._tex.repeat_y = False
        self._stack = stack

    def render(self, scene: Scene) -> NDArray[np.float32]:
        if self._stack is None or self._tex is None:
            raise RuntimeError("PlanesRenderer.render needs baked planes: call bake() first")
        g = frame_geometry(scene)
        w, h = g.width_px, g.height_px
        if (w, h) not in self._fbos:
            self._fbos[(w, h)] = self.ctx.framebuffer([self.ctx.texture((w, h), 1, dtype="f4")])
        fbo = self._fbos[(w, h)]
        fbo.use()
        self.ctx.viewport = (0, 0, w, h)
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        st, p = self._stack, self.prog
        vals = {
            "u_centre": g.n_C_km, "u_axis": st.axis_C, "u_e1": st.e1_C, "u_e2": st.e2_C,
            "u_s": g.s_C,
        }
        for name, v in vals.items():
            if name in p:
                p[name].value = tuple(float(c) for c in v)
        p["u_half_size"].value = PLANE_SIZE_KM / 2
        p["u_z0"].value = st.z0_km
        p["u_dz"].value = st.dz_km
        p["u_size"].value = (w, h)
        p["u_c"].value = g.c_px
        p["u_f"].value = g.f_px
        p["u_inv_f"].value = (1.0 / g.f_px[0], 1.0 / g.f_px[1])
        set_phase_uniforms(p, scene.comet.coma.phase)
        self._tex.use(1)
        p["u_tex"].value = 1
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=st.columns.shape[0])
        self.ctx.disable(moderngl.BLEND)
        return np.frombuffer(fbo.read(components=1, dtype="f4"), "f4").reshape(h, w)

    def release(self) -> None:
        for obj in (self.vao, self.vbo, self.prog, *self._fbos.values()):
            obj.release()
        if self._tex is not None:
            self._tex.release()

