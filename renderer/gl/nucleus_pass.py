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

Silhouette and edge pixels, as the reference (renderer.nucleus._render_resolved): from the
pixel-centre samples the pass picks the pixels :func:`renderer.nucleus.edge_pixels` picks
(within a pixel of the silhouette, or a 3 × 3 radiance span over 20 % of its maximum:
cast-shadow edges, sharp terminators; every pixel near a disc ≤ 4 px) and gives them the mean
of ss × ss samples at j + (k + ½)/ss − ½ (ss from :func:`renderer.nucleus.edge_supersample`),
drawn in tiles of 32² sub-pixels holding such pixels (each with only the faces whose
projected box reaches it; the other pixels' sub-pixels return at once), packed in one
2048² atlas read back once. The hit geometry stays the pixel centre's: it ends the coma's
rays, as the reference's centre depth does, so a silhouette pixel is the centre ray's coma
plus the mean nucleus radiance, exactly the reference's definition.

Assumptions and limitations: the nucleus mask (and the stars' occlusion) is the pixel
centre's, where the reference's counts any sub-sample hit; shadow details under a
shadow-map texel are lost (close at 1024²: a few pixels in the concave neck lit in GL,
shadowed in the reference); the sub-pixel radiance is read back to the CPU and averaged
there (a frame whose limb crosses it, ``inside`` at 1024², pays about 0.2 s on llvmpipe).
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
from renderer.nucleus import bounding_diameter_px, edge_pixels, edge_supersample, small_disc
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Scene

__all__ = ["NucleusPass", "PixelBox", "covered_box"]

PixelBox = tuple[int, int, int, int]  # x0, y0, x1, y1: pixels x0 ≤ x < x1, y0 ≤ y < y1
_TILE_SUBPX = 32  # [sub-px] side of a supersampling tile: only tiles with edge pixels are drawn
_ATLAS_SUBPX = 2048  # [sub-px] side of the R32F target the tiles are packed in (16 MiB)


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

def faces_by_tile(
    proj: np.ndarray, faces: np.ndarray, origin: tuple[int, int], side: int,
    n_tiles: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray, int]:
    """The faces each tile of ``side`` px (a grid of ``n_tiles`` = (nx, ny) tiles from pixel
    ``origin``) can touch: (int32 (k, 3) faces — first the ``n_every`` that every tile
    draws, then the others sorted by tile; start of tile t's run there, for t = ty·nx + tx,
    and the end, (nx·ny + 1,); ``n_every``). A face is in every tile that its projected box,
    widened by a pixel, overlaps (a sub-pixel sample lies within ½ px of its pixel's
    centre); a face with a vertex at or behind the camera plane (unbounded projection) is
    one of the ``n_every``, listed once."""
    nx, ny = n_tiles
    p = proj[faces]  # (n_faces, 3 vertices, xyz)
    behind = np.any(p[..., 2] <= 0, axis=1)
    lo = np.floor((p[..., :2].min(axis=1) - 1.0 - np.asarray(origin)) / side)
    hi = np.floor((p[..., :2].max(axis=1) + 1.0 - np.asarray(origin)) / side)
    lim = np.array([nx - 1, ny - 1])
    keep = ~behind & np.all(hi >= 0, axis=1) & np.all(lo <= lim, axis=1)
    lo = np.clip(lo[keep], 0, lim).astype(np.int64)
    hi = np.clip(hi[keep], 0, lim).astype(np.int64)
    idx = np.flatnonzero(keep)
    wx, wy = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    count = wx * wy
    face = np.repeat(idx, count)
    # the k-th tile of a face's box: (k mod wx, k div wx) from its lower corner
    k = np.arange(face.size) - np.repeat(np.cumsum(count) - count, count)
    rep_wx = np.repeat(wx, count)
    tile = (np.repeat(lo[:, 1], count) + k // rep_wx) * nx + np.repeat(lo[:, 0], count) + (
        k % rep_wx
    )
    order = np.argsort(tile, kind="stable")
    every = faces[behind]
    starts = np.searchsorted(tile[order], np.arange(nx * ny + 1)) + len(every)
    tri = np.concatenate([every, faces[face[order]]]).astype(np.int32)
    return tri, starts, len(every)


NUCLEUS_VS = """
#version 430
in vec3 in_proj;     // (x_px, y_px, z_C [km]) projected in float64 on the CPU
in vec3 in_rel;      // vertex relative to the nucleus centre, C [km]
uniform vec4 u_box;           // the target's pixel box: x0, y0, width, height [px]
uniform vec2 u_depth_range;   // near, far [km] along z_C
out vec3 v_rel;
void main() {
    float z = in_proj.z;
    vec2 ndc = (in_proj.xy - u_box.xy + 0.5) / u_box.zw * 2.0 - 1.0;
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
uniform vec2 u_sub_origin;   // supersampling: the tile's first camera pixel
uniform float u_ss;          // supersampling: sub-pixels per pixel (0: the frame itself)
uniform sampler2D u_edge;    // supersampling: 1 on the pixels to supersample, from u_edge_origin
uniform ivec2 u_edge_origin;
in vec3 v_rel;
out vec4 out_geom;   // (x_hit, s_hit, hit, radiance): one fetch for the coma pass;
                     // supersampling: (radiance, 0, 0, 0)
void main() {
    // a sub-pixel k of pixel j samples j + (k + 0.5)/ss - 0.5, the reference's grid
    vec2 px = u_ss > 0.0 ? u_sub_origin + gl_FragCoord.xy / u_ss - 0.5 : pixel_coords();
    if (u_ss > 0.0) {
        ivec2 parent = ivec2(floor(px + 0.5)) - u_edge_origin;
        if (texelFetch(u_edge, parent, 0).r < 0.5) {
            out_geom = vec4(0.0);  // not an edge pixel: its centre sample stands
            return;
        }
    }
    vec3 w = ray_uv1(px);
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
    out_geom = u_ss > 0.0 ? vec4(i_f * u_e_over_pi, 0.0, 0.0, 0.0)
                          : vec4(dot(rel, d), sqrt(dot(p_cam, p_cam)), 1.0, i_f * u_e_over_pi);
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
        self._box: PixelBox = (0, 0, 0, 0)
        self._tile_fbo: moderngl.Framebuffer | None = None
        self._edge_tex: moderngl.Texture | None = None
        self._proj = np.zeros((0, 3))
        self._tile_ibo: moderngl.Buffer | None = None
        self._tile_vao: moderngl.VertexArray | None = None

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
        self._proj = data[:, :3].astype(np.float64)
        self._box = covered_box(self._proj, g.width_px, g.height_px)
        return self._box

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
        p["u_box"].value = (0.0, 0.0, g.width_px, g.height_px)
        p["u_sub_origin"].value = (0.0, 0.0)
        p["u_ss"].value = 0.0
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
        if light:
            self._supersample_edges(scene)
        self.ctx.disable(moderngl.DEPTH_TEST)

    def _supersample_edges(self, scene: Scene) -> None:
        """The reference's silhouette treatment (renderer.nucleus._render_resolved): the
        pixels :func:`renderer.nucleus.edge_pixels` picks from the pixel-centre samples
        (every pixel of a disc ≤ 4 px) take the mean radiance of ss × ss sub-pixel samples
        on its grid. The tiles holding them are drawn again at ss × the resolution into a
        target of our own and block-averaged; the radiance channel of the bound target is
        rewritten inside the box (its hit geometry stays the pixel centre's, which ends the
        coma rays as the reference's centre depth does)."""
        x0, y0, x1, y1 = self._box
        if x1 <= x0 or y1 <= y0:
            return
        ctx = self.ctx
        target, viewport = ctx.fbo, ctx.viewport
        bw, bh = x1 - x0, y1 - y0
        crop = np.frombuffer(
            target.read(viewport=(x0, y0, bw, bh), components=4, dtype="f4"), np.float32
        ).reshape(bh, bw, 4).copy()
        diameter = bounding_diameter_px(scene)
        if small_disc(diameter):
            edge = np.ones((bh, bw), dtype=bool)
        else:
            edge = edge_pixels(crop[..., 2] > 0.5, crop[..., 3].astype(np.float64))
        if not edge.any():
            return
        ss = edge_supersample(diameter)
        self._upload_edges(edge, x0, y0)
        side = max(1, _TILE_SUBPX // ss)  # [px] a tile
        rows, cols = np.nonzero(edge)
        ex0, ey0 = int(cols.min()), int(rows.min())
        nx = (int(cols.max()) - ex0) // side + 1
        ny = (int(rows.max()) - ey0) // side + 1
        starts, n_every = self._bin_faces((x0 + ex0, y0 + ey0), side, (nx, ny))
        tiles = []
        for j in range(ny):
            for i in range(nx):
                ty, tx = ey0 + j * side, ex0 + i * side
                first, end = int(starts[j * nx + i]), int(starts[j * nx + i + 1])
                if (end > first or n_every) and edge[ty : ty + side, tx : tx + side].any():
                    tiles.append((tx, ty, first, end - first))
        # no face, or no edge pixel in a tile: its centre samples stand
        pitch = side * ss  # [sub-px] a slot of the atlas
        per_row = _ATLAS_SUBPX // pitch
        per_atlas = per_row * per_row
        for b in range(0, len(tiles), per_atlas):
            batch = tiles[b : b + per_atlas]
            atlas = self._draw_atlas(x0, y0, batch, side, ss, per_row, n_every)
            for n, (tx, ty, _, _) in enumerate(batch):
                tile = edge[ty : ty + side, tx : tx + side]
                th, tw = tile.shape
                sy, sx = divmod(n, per_row)
                sub = atlas[sy * pitch : sy * pitch + th * ss, sx * pitch : sx * pitch + tw * ss]
                mean = sub.reshape(th, ss, tw, ss).mean(axis=(1, 3))
                view = crop[ty : ty + th, tx : tx + tw, 3]
                view[tile] = mean[tile]
        target.use()
        ctx.viewport = viewport
        target.color_attachments[0].write(crop.tobytes(), viewport=(x0, y0, bw, bh))

    def _bin_faces(
        self, origin: tuple[int, int], side: int, n_tiles: tuple[int, int]
    ) -> tuple[np.ndarray, int]:
        """The faces sorted by tile into the tile index buffer (:func:`faces_by_tile`); each
        tile's start there, and how many faces every tile draws (from the first)."""
        tri, starts, n_every = faces_by_tile(self._proj, self.mesh.faces, origin, side, n_tiles)
        data = tri.tobytes()
        if self._tile_ibo is None or self._tile_ibo.size < max(len(data), 12):
            for obj in (self._tile_vao, self._tile_ibo):
                if obj is not None:
                    obj.release()
            self._tile_ibo = self.ctx.buffer(reserve=max(len(data), 12) * 2)
            self._tile_vao = self.ctx.vertex_array(
                self.prog, [(self.vbo, "3f 3f", "in_proj", "in_rel")], self._tile_ibo
            )
        self._tile_ibo.write(data)
        return starts, n_every

    def _upload_edges(self, edge: np.ndarray, x0: int, y0: int) -> None:
        """The edge mask of the box from (x0, y0), on texture unit 5: the other pixels'
        sub-pixels return at once."""
        h, w = edge.shape
        if self._edge_tex is None or self._edge_tex.size != (w, h):
            if self._edge_tex is not None:
                self._edge_tex.release()
            self._edge_tex = self.ctx.texture((w, h), 1, dtype="f1")
            self._edge_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._edge_tex.write((edge.astype(np.uint8) * 255).tobytes())
        self._edge_tex.use(5)
        self.prog["u_edge"].value = 5
        self.prog["u_edge_origin"].value = (x0, y0)

    def _draw_atlas(
        self, x0: int, y0: int, tiles: list[tuple[int, int, int, int]], side: int, ss: int,
        per_row: int, n_every: int,
    ) -> np.ndarray:
        """Draw each tile (tx, ty, first face, faces) of ``side`` px from the box corner
        (x0, y0) at ss × ss sub-pixels into its slot of the atlas (slot n at row n //
        ``per_row``, column n % ``per_row``, ``side``·ss sub-px apart), with the first
        ``n_every`` faces of the buffer in every tile; one read back:
        [W m⁻² sr⁻¹ nm⁻¹] the atlas rows used, float64 of the float32 samples."""
        ctx = self.ctx
        if self._tile_fbo is None:
            n = _ATLAS_SUBPX
            self._tile_fbo = ctx.framebuffer(
                [ctx.texture((n, n), 1, dtype="f4")], ctx.depth_renderbuffer((n, n))
            )
        fbo = self._tile_fbo
        pitch = side * ss
        rows = (len(tiles) - 1) // per_row + 1
        used = (0, 0, per_row * pitch, rows * pitch)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=used)
        assert self._tile_vao is not None
        p = self.prog
        p["u_ss"].value = float(ss)
        for n, (tx, ty, first, n_faces) in enumerate(tiles):
            sy, sx = divmod(n, per_row)
            px0, py0 = x0 + tx, y0 + ty
            ctx.viewport = (sx * pitch, sy * pitch, pitch, pitch)
            p["u_box"].value = (float(px0), float(py0), float(side), float(side))
            # gl_FragCoord counts from the atlas corner: the slot's offset is side px
            p["u_sub_origin"].value = (float(px0 - sx * side), float(py0 - sy * side))
            if n_every:
                self._tile_vao.render(moderngl.TRIANGLES, vertices=3 * n_every, first=0)
            if n_faces:
                self._tile_vao.render(moderngl.TRIANGLES, vertices=3 * n_faces, first=3 * first)
        data = np.frombuffer(fbo.read(viewport=used, components=1, dtype="f4"), np.float32)
        return data.reshape(used[3], used[2]).astype(np.float64)

    def release(self) -> None:
        for obj in (self._edge_tex, self._tile_vao, self._tile_ibo):
            if obj is not None:
                obj.release()
        if self._tile_fbo is not None:
            for att in self._tile_fbo.color_attachments:
                att.release()
            if self._tile_fbo.depth_attachment is not None:
                self._tile_fbo.depth_attachment.release()
            self._tile_fbo.release()
        if self.shadow_vao is not None:
            self.shadow_vao.release()
        for obj in (self.vao, self.vbo, self.ibo, self.prog):
            obj.release()
