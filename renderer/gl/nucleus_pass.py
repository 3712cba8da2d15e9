"""The nucleus pass: the mesh rasterised with Lommel–Seeliger or Lunar–Lambert shading.

Vertices are projected on the CPU in float64 (pixel coordinates and camera-frame depth,
then float32), so the silhouette does not depend on float32 products of 10⁵ km
positions. The rasteriser interpolates (perspective-correct) each hit point's position
relative to the nucleus, which gives the ray coordinate of the hit x_hit = p·d without
cancellation; the coma pass ends its rays there.

Photometry (DESIGN.md §4; Hapke 1993 for Lommel–Seeliger, McEwen 1991 for Lunar–Lambert),
μ0 = n·ŝ, μ = −n·d, f(α) = 10^(−0.4 β α_deg):

    LS: I/F = 2 p μ0/(μ0 + μ) f(α)
    LL: I/F = p f(α) [2 L μ0/(μ0 + μ) + (1 − L) (3/2) μ0]

and L = I/F · E_sun(r_h)/π (:func:`renderer.radiometry.radiance_from_i_over_f`).

Surface and normal: spheres and ellipsoids are drawn as inscribed icospheres (the
renderer picks the level whose sagitta is under 0.05 px) and each fragment steps along its
ray from the facet onto the exact quadric, taking the analytic normal there; meshes take
the flat facet normal (the reference's), from the screen derivatives of the interpolated
position. Meshes shadow themselves through a depth map from the Sun
(:mod:`renderer.gl.shadow_map`); the convex shapes need none.

Assumptions and limitations: coverage is decided at pixel centres (the reference
supersamples edge pixels; fluxes agree, single limb pixels do not); shadow details under
a shadow-map texel are lost.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from renderer.gl.coma_pass import set_frame_uniforms
from renderer.gl.glsl import COMMON, RAY
from renderer.gl.nucleus_mesh import NucleusMesh
from renderer.gl.shadow_map import SHADOW_GLSL, SunShadowMap, shadow_map_size, sun_basis
from renderer.gl.view import FrameGeometry
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Scene

__all__ = ["NucleusPass", "PixelBox", "covered_box"]

PixelBox = tuple[int, int, int, int]  # x0, y0, x1, y1: pixels x0 ≤ x < x1, y0 ≤ y < y1


def covered_box(proj: np.ndarray, width_px: int, height_px: int) -> PixelBox:
    """The pixels whose centres the mesh with projected vertices ``proj`` (x, y, z) can cover.

    A rasterised triangle covers only pixel centres inside its vertices' hull, so the
    vertices' box (plus a pixel for rounding) bounds the mesh's; a vertex at or behind the
    camera plane (z ≤ 0) makes the projection unbounded and the box the whole frame.
    """
    if np.any(proj[:, 2] <= 0):
        return 0, 0, width_px, height_px
    x0 = int(np.clip(math.floor(proj[:, 0].min()) - 1, 0, width_px))
    x1 = int(np.clip(math.ceil(proj[:, 0].max()) + 2, 0, width_px))
    y0 = int(np.clip(math.floor(proj[:, 1].min()) - 1, 0, height_px))
    y1 = int(np.clip(math.ceil(proj[:, 1].max()) + 2, 0, height_px))
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else (0, 0, 0, 0)

NUCLEUS_VS = """
#version 430
in vec3 in_proj;     // (x_px, y_px, z_C [km]) projected in float64 on the CPU
in vec3 in_rel;      // vertex relative to the nucleus centre, C [km]
uniform vec2 u_size;
uniform vec2 u_depth_range;   // near, far [km] along z_C
out vec3 v_rel;
void main() {
    float z = in_proj.z;
    vec2 ndc = (in_proj.xy + 0.5) / u_size * 2.0 - 1.0;
    float zn = (z - u_depth_range.x) / (u_depth_range.y - u_depth_range.x) * 2.0 - 1.0;
    gl_Position = vec4(ndc * z, zn * z, z);
    v_rel = in_rel;
}
"""

NUCLEUS_FS = (
    "#version 430\n"
    + COMMON
    + RAY
    + SHADOW_GLSL
    + """
uniform vec3 u_n;
uniform vec3 u_s;
uniform int u_cast_shadows;  // 1: a mesh, shadowed by itself through the Sun's depth map
uniform float u_albedo;
uniform float u_beta_ln;     // 0.4 ln(10) beta [1/deg]
uniform int u_lunar_lambert;
uniform float u_L;
uniform float u_e_over_pi;
uniform int u_analytic;      // 1: sphere/ellipsoid, surface point and normal from u_M
uniform mat3 u_M;            // ellipsoid p^T M p = 1 in C, M = dcm_CP diag(a^-2) dcm_CP^T
in vec3 v_rel;
out vec4 out_geom;   // (x_hit, s_hit, hit, radiance): one fetch for the coma pass
void main() {
    vec3 w = ray_uv1(pixel_coords());
    vec3 d = w / sqrt(dot(w, w));
    vec3 rel = v_rel;
    vec3 nrm;
    if (u_analytic == 1) {
        // The facet point lies just inside the surface (an inscribed mesh); step along
        // the ray to the surface: f(t) = A t^2 + 2 B t + C = 0 with C = f(rel) <= 0, the
        // camera-side root in its cancellation-free form.
        vec3 Md = u_M * d;
        float A = dot(d, Md);
        float B = dot(rel, Md);
        float C = dot(rel, u_M * rel) - 1.0;
        float sq = sqrt(max(B * B - A * C, 0.0));
        float t = B <= 0.0 ? C / (sq - B) : -(sq + B) / A;
        rel += t * d;
        nrm = normalize(u_M * rel);
    } else {
        // A mesh's flat facet normal, as the reference's: v_rel is linear on the facet,
        // so its screen derivatives span the facet's plane; oriented to the camera (the
        // first facet a ray hits on a closed, outward mesh faces it).
        nrm = normalize(cross(dFdx(v_rel), dFdy(v_rel)));
        if (dot(nrm, d) > 0.0) nrm = -nrm;
    }
    float mu0 = dot(nrm, u_s);
    float mu = -dot(nrm, d);
    vec3 sc = cross(d, u_s);
    float alpha = atan2_c(sqrt(dot(sc, sc)), -dot(d, u_s));
    float f = exp(-u_beta_ln * alpha * (180.0 / PI));
    float i_f = 0.0;
    if (mu0 > 0.0 && mu > 0.0) {
        float ls = 2.0 * mu0 / (mu0 + mu);
        i_f = u_lunar_lambert == 1 ? u_albedo * f * (u_L * ls + (1.0 - u_L) * 1.5 * mu0)
                                   : u_albedo * f * ls;
        if (u_cast_shadows == 1) i_f *= sun_visibility(rel, mu0);
    }
    vec3 p_cam = u_n + rel;
    out_geom = vec4(dot(rel, d), sqrt(dot(p_cam, p_cam)), 1.0, i_f * u_e_over_pi);
}
"""
)


class NucleusPass:
    """Rasterises one :class:`NucleusMesh` into (radiance, geometry) colour attachments."""

    def __init__(
        self, ctx: moderngl.Context, mesh: NucleusMesh, shadows: SunShadowMap | None = None
    ) -> None:
        """``shadows``: the renderer's Sun depth map, shared (None: no self-shadowing)."""
        self.ctx = ctx
        self.mesh = mesh
        self.prog = ctx.program(vertex_shader=NUCLEUS_VS, fragment_shader=NUCLEUS_FS)
        n = mesh.vertices_P_km.shape[0]
        self.vbo = ctx.buffer(reserve=n * 6 * 4)
        self.ibo = ctx.buffer(mesh.faces.astype("i4").tobytes())
        self.vao = ctx.vertex_array(
            self.prog, [(self.vbo, "3f 3f", "in_proj", "in_rel")], self.ibo
        )
        self.shadows = shadows
        self.shadow_vao = shadows.vertex_array(self.vbo, self.ibo) if shadows else None
        self._shadow_tex: moderngl.Texture | None = None
        self._shadow_uniforms: tuple[np.ndarray, float, int] | None = None

    def vertex_data(self, scene: Scene, g: FrameGeometry) -> np.ndarray:
        """Per-vertex (x_px, y_px, z_C, rel_C), float64 → float32."""
        dcm_CP = scene.pose.dcm_CN @ scene.comet.nucleus.dcm_PN.T
        rel = self.mesh.vertices_P_km @ dcm_CP.T
        pos = rel + g.n_C_km
        z = pos[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x_px = g.c_px[0] + g.f_px[0] * pos[:, 0] / z
            y_px = g.c_px[1] + g.f_px[1] * pos[:, 1] / z
        proj = np.stack([x_px, y_px, z], axis=1)
        # Vertices at or behind the camera plane would project through infinity; the clip
        # stage removes them (w = z ≤ 0), so any finite placeholder serves.
        proj = np.where(np.isfinite(proj), proj, 0.0)
        return np.concatenate([proj, rel], axis=1).astype("f4")

    def upload(self, scene: Scene, g: FrameGeometry, self_shadowing: bool = True) -> PixelBox:
        """Write this frame's vertices (and a mesh's Sun depth map); returns the pixel box
        the mesh can cover."""
        data = self.vertex_data(scene, g)
        self.vbo.write(data.tobytes())
        self._shadow_tex = None
        # The convex shapes cast no shadow on themselves.
        if self_shadowing and self.shadows is not None and scene.comet.nucleus.shape == "mesh":
            self._render_shadow_map(g)
        return covered_box(data[:, :3].astype(np.float64), g.width_px, g.height_px)

    def _render_shadow_map(self, g: FrameGeometry) -> None:
        assert self.shadows is not None and self.shadow_vao is not None
        rb = self.mesh.bounding_radius_km * 1.01
        radius_px = rb / float(np.linalg.norm(g.n_C_km)) * max(g.f_px)
        size = shadow_map_size(radius_px)
        basis = sun_basis(g.s_C)
        self._shadow_tex = self.shadows.render(self.shadow_vao, basis, rb, size)
        self._shadow_uniforms = (basis, rb, size)

    def render(self, scene: Scene, g: FrameGeometry, light: bool = True) -> None:
        """Draw the uploaded vertices into the bound framebuffer (geometry target, depth).

        ``light`` False draws the geometry only (radiance 0): the surface still ends the
        coma rays while the nucleus's own light is switched off.
        """
        nuc = scene.comet.nucleus
        p = self.prog
        set_frame_uniforms(p, g)
        dist = float(np.linalg.norm(g.n_C_km))
        rb = self.mesh.bounding_radius_km * 1.01
        near = max(g.n_C_km[2] - rb, 1e-3 * rb, 1e-6)
        far = max(g.n_C_km[2] + rb, near * 2.0, dist + rb)
        p["u_size"].value = (g.width_px, g.height_px)
        p["u_depth_range"].value = (near, far)
        p["u_albedo"].value = nuc.albedo
        p["u_beta_ln"].value = 0.4 * math.log(10.0) * nuc.phase_coeff_mag_deg
        p["u_lunar_lambert"].value = int(nuc.shading == "lunar-lambert")
        p["u_L"].value = nuc.lunar_lambert_L
        p["u_analytic"].value = int(nuc.shape != "mesh")
        p["u_cast_shadows"].value = int(self._shadow_tex is not None)
        if self._shadow_tex is not None and self._shadow_uniforms is not None:
            basis, rb, size = self._shadow_uniforms
            self._shadow_tex.use(3)
            p["u_shadow_map"].value = 3
            p["u_sun_basis"].write(basis.T.astype("f4").tobytes())  # column-major
            p["u_rb"].value = rb
            p["u_texel_km"].value = 2.0 * rb / size
        if nuc.shape != "mesh":
            axes = (np.full(3, float(nuc.radius_km)) if nuc.shape == "sphere"
                    else np.asarray(nuc.semi_axes_km, dtype=np.float64))
            dcm_CP = scene.pose.dcm_CN @ nuc.dcm_PN.T
            m_C = dcm_CP @ np.diag(axes**-2.0) @ dcm_CP.T
            p["u_M"].write(m_C.T.astype("f4").tobytes())  # GLSL matrices are column-major
        p["u_e_over_pi"].value = (
            solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi if light else 0.0
        )
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        self.vao.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.DEPTH_TEST)

    def release(self) -> None:
        if self.shadow_vao is not None:
            self.shadow_vao.release()
        for obj in (self.vao, self.vbo, self.ibo, self.prog):
            obj.release()
