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
pixel-centre samples the pass picks the pixels the reference picks — one rule,
:func:`renderer.nucleus.edge_pixels` (within a pixel of the silhouette, or a 3 × 3 radiance
span over 20 % of its maximum: cast-shadow edges, sharp terminators), or for a disc ≤ 4 px
every pixel near the bounding disc (:func:`renderer.nucleus.near_bounding_disc`) — and gives
them the mean of ss × ss samples at j + (k + ½)/ss − ½, the reference's grid (ss from
:func:`renderer.nucleus.edge_supersample`). The hit geometry stays the pixel centre's: it
ends the coma's rays as the reference's centre depth does, so a silhouette pixel is the
centre ray's coma plus the mean nucleus radiance, exactly the reference's definition.

The mask is computed on the GPU (:mod:`renderer.gl.edge_passes`, the same bits as
``edge_pixels``) and only it, a byte a pixel, is read back to plan the tiles. The edge
pixels are drawn again on that grid in tiles of 32² sub-pixels (at least a pixel) holding
edge pixels, each with only the faces whose projected box reaches it, packed in one fixed
2048 × 512 atlas in one multi-draw-indirect call per atlas (a command per tile and face run;
the tile, its slot and grid origin an instanced attribute picked by the command's base
instance; clip distances keep each tile in its slot). The atlas keeps each sub-sample's
facet point and normal; a pass with one fragment per edge pixel (a compact list of them,
so that llvmpipe's SIMD lanes are full: edge pixels are sparse) then shades its sub-samples
with the frame's own shading code, sums them in float64 and writes the mean into the
target's radiance channel in place (image load/store): nothing else crosses to the CPU. (The
tiles used to be drawn one or two draw calls each and the atlas read back and averaged on
the CPU: ~1650 draw calls and two read-backs a frame on the rugged 67P-like mesh.)

Culling: on a closed, consistently wound mesh (:func:`closed_outward`; the loaders check
it outward) the first facet a ray meets faces the ray, so the frame, the Sun's depth map
and the atlas cull the facets turned away (and the tile lists leave them out on the CPU:
llvmpipe sets up and clips every listed triangle in one thread). The frames are the same
bits but for ties: a sample exactly on a silhouette edge (or a depth-map texel on the
Sun's) that the rasteriser gives to the culled facet.

Bounded cost (:func:`plan_supersample`): at most ``_MAX_TILES`` tiles (coarser tiles
beyond), at most :func:`subsample_budget` sub-pixels — 4 × the frame's pixels plus 2²⁰ —
(ss lowered beyond: the only approximation, reached by no shipped geometry), face lists of
at most faces × ``_MAX_FACE_TILES`` entries (a larger face, or one behind the camera, is
listed once and drawn in every tile), one fixed atlas (two RGBA32F targets and a depth
buffer, 36 MiB; tiles beyond its slots are drawn in turns). :class:`SupersamplePlan`,
``last_draws`` (indirect draw commands, up to two a tile) and ``last_draw_calls`` record
what a frame drew. (The first atlas had no such bound: a resolved nucleus behind a 512²
star tracker counted every pixel as "near a small disc", 262 144 tiles each drawing the
whole mesh — minutes per frame.)

Assumptions and limitations: the nucleus mask (and the stars' occlusion) is the pixel
centre's, where the reference's counts any sub-sample hit; shadow details under a
shadow-map texel are lost; a sphere or ellipsoid's sub-samples see the inscribed mesh's
silhouette (≤ 0.05 px inside the quadric's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numpy as np

from renderer.gl.coma_pass import set_frame_uniforms
from renderer.gl.edge_passes import FULLSCREEN_VS, EdgePasses
from renderer.gl.glsl import COMMON, RAY
from renderer.gl.nucleus_mesh import NucleusMesh
from renderer.gl.shadow_map import SHADOW_GLSL, SunShadowMap, shadow_map_size, sun_basis
from renderer.gl.view import FrameGeometry
from renderer.nucleus import (
    bounding_diameter_px,
    edge_supersample,
    near_bounding_disc,
    small_disc,
)
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Scene

__all__ = [
    "NucleusPass",
    "PixelBox",
    "SupersamplePlan",
    "covered_box",
    "faces_by_tile",
    "plan_supersample",
    "subsample_budget",
]

PixelBox = tuple[int, int, int, int]  # x0, y0, x1, y1: pixels x0 ≤ x < x1, y0 ≤ y < y1
_TILE_SUBPX = 32  # [sub-px] a tile's side (at least one pixel): the unit drawn at ss × ss
_ATLAS_SUBPX = (2048, 512)  # [sub-px] the one atlas (2 × RGBA32F + depth): 1024 tiles at 32²
_MAX_TILES = 1024  # tiles drawn per frame, at most (each one or two draws): coarser beyond
_SUBSAMPLES_PER_PIXEL = 4  # sub-pixels drawn per frame pixel at most, plus a floor of:
_SUBSAMPLES_FLOOR = 1 << 20  # [sub-px] (a small frame's small disc at ss up to 64)
_MAX_FACE_TILES = 16  # a face whose box reaches more tiles is drawn in every tile instead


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


@dataclass(frozen=True)
class SupersamplePlan:
    """What one frame's silhouette supersampling draws: ``edge_pixels`` pixels at ``ss`` ×
    ``ss`` sub-samples, in ``tiles`` (x, y of each tile's first pixel, from the box corner)
    of ``side_px`` pixels; ``sub_samples`` the sub-pixels those tiles cover."""

    ss: int
    side_px: int
    edge_pixels: int
    tiles: tuple[tuple[int, int], ...]

    @property
    def sub_samples(self) -> int:
        return len(self.tiles) * (self.side_px * self.ss) ** 2


def subsample_budget(frame_px: int) -> int:
    """[sub-px] the most one frame's supersampling draws: a constant factor of the frame."""
    return _SUBSAMPLES_PER_PIXEL * frame_px + _SUBSAMPLES_FLOOR


def plan_supersample(edge: np.ndarray, ss: int, frame_px: int) -> SupersamplePlan:
    """The tiles that cover the edge pixels ``edge`` (a mask) at ``ss`` × ``ss``: tiles of
    ``_TILE_SUBPX``/ss pixels (at least one), doubled while there are more than
    ``_MAX_TILES``, and ss lowered while their sub-pixels exceed
    :func:`subsample_budget` — the bounds the pass keeps whatever the geometry (ss 1: no
    tile, the centre samples stand). No edge pixel: no tile."""
    rows, cols = np.nonzero(edge)
    budget = subsample_budget(frame_px)
    while rows.size and ss > 1:
        side = max(1, _TILE_SUBPX // ss)
        tx, ty = _unique_tiles(cols // side, rows // side)
        while tx.size > _MAX_TILES:  # coarser: from the tiles, not the pixels, again
            side *= 2
            tx, ty = _unique_tiles(tx // 2, ty // 2)
        tiles = tuple(zip((tx * side).tolist(), (ty * side).tolist(), strict=True))
        plan = SupersamplePlan(ss, side, int(rows.size), tiles)
        if plan.sub_samples <= budget:
            return plan
        # sub-pixels go as ss² at a fixed tiling: jump close to the ss that fits
        ss = min(ss - 1, int(ss * math.sqrt(budget / plan.sub_samples)))
    return SupersamplePlan(max(ss, 1), 1, int(rows.size), ())


def _unique_tiles(tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct (tx, ty) pairs, sorted by row then column."""
    key = np.unique(ty.astype(np.int64) * (int(tx.max()) + 1) + tx)
    return key % (int(tx.max()) + 1), key // (int(tx.max()) + 1)


def faces_by_tile(
    proj: np.ndarray, faces: np.ndarray, origin: tuple[int, int] | np.ndarray, side: int,
    tiles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, int]:
    """The faces each tile (``tiles``: (n, 2) first pixels x, y of ``side`` px tiles, from
    pixel ``origin``) can touch: (int32 (k, 3) faces — first the ``n_every`` that every tile
    draws, then the others sorted by tile; start of tile t's run there, and the end, (n + 1,);
    ``n_every``). A face is in every tile that its projected box, widened by a pixel,
    overlaps (a sub-pixel sample lies within ½ px of its pixel's centre). A face with a
    vertex at or behind the camera plane (unbounded projection), or whose box reaches more
    than ``_MAX_FACE_TILES`` tiles of the grid, is one of the ``n_every``, listed once: the
    lists hold at most faces × ``_MAX_FACE_TILES`` entries."""
    tiles = np.asarray(tiles, dtype=np.int64).reshape(-1, 2)
    v = proj[faces]  # (n_faces, 3 vertices, xyz)
    # elementwise over the three vertices: numpy's reductions over an axis of 3 are slow
    mn = np.minimum(np.minimum(v[:, 0], v[:, 1]), v[:, 2])
    mx = np.maximum(np.maximum(v[:, 0], v[:, 1]), v[:, 2])
    behind = mn[:, 2] <= 0
    t_lo, t_hi = tiles.min(axis=0) // side, tiles.max(axis=0) // side
    with np.errstate(invalid="ignore"):
        lo = np.floor((mn[:, :2] - 1.0 - origin) / side)
        hi = np.floor((mx[:, :2] + 1.0 - origin) / side)
    inside = ~behind & (hi[:, 0] >= t_lo[0]) & (hi[:, 1] >= t_lo[1])
    inside &= (lo[:, 0] <= t_hi[0]) & (lo[:, 1] <= t_hi[1])
    # only the faces that reach the tiles' grid go on (most of a large disc's do not)
    near = np.flatnonzero(inside)
    lo = np.clip(lo[near], t_lo, t_hi).astype(np.int64)
    hi = np.clip(hi[near], t_lo, t_hi).astype(np.int64)
    wx, wy = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    big_near = wx * wy > _MAX_FACE_TILES
    every_mask = behind.copy()
    every_mask[near[big_near]] = True
    idx = near[~big_near]
    wx, wy, lo = wx[~big_near], wy[~big_near], lo[~big_near]
    count = wx * wy
    face = np.repeat(idx, count)
    # the k-th grid tile of a face's box: (k mod wx, k div wx) from its lower corner
    k = np.arange(face.size) - np.repeat(np.cumsum(count) - count, count)
    rep_wx = np.repeat(wx, count)
    gx = np.repeat(lo[:, 0], count) + k % rep_wx
    gy = np.repeat(lo[:, 1], count) + k // rep_wx
    # grid tile → its index in ``tiles`` (−1: not drawn)
    nx = int(t_hi[0] - t_lo[0] + 1)
    lookup = np.full(nx * int(t_hi[1] - t_lo[1] + 1), -1, dtype=np.int64)
    g = tiles // side - t_lo
    lookup[g[:, 1] * nx + g[:, 0]] = np.arange(len(tiles))
    slot = lookup[(gy - t_lo[1]) * nx + (gx - t_lo[0])]
    face, slot = face[slot >= 0], slot[slot >= 0]
    order = np.argsort(slot, kind="stable")
    every = faces[every_mask]
    starts = np.searchsorted(slot[order], np.arange(len(tiles) + 1)) + len(every)
    tri = np.concatenate([every, faces[face[order]]]).astype(np.int32)
    return tri, starts, len(every)


NUCLEUS_VS = """
#version 430
in vec3 in_proj;     // (x_px, y_px, z_C [km]) projected in float64 on the CPU
in vec3 in_rel;      // vertex relative to the nucleus centre, C [km]
uniform vec4 u_box;           // the drawn pixel rectangle: x0, y0, width, height [px]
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

# The supersampling atlas: every tile in one draw (multi-draw indirect, the tile's data an
# instanced attribute picked by the command's base instance), each tile's sub-pixel grid
# placed in its slot and clipped to it (clip distances: win·z is linear in clip space).
ATLAS_VS = """
#version 430
in vec3 in_proj;       // (x_px, y_px, z_C [km]) projected in float64 on the CPU
in vec3 in_rel;        // vertex relative to the nucleus centre, C [km]
in vec2 in_tile_px;    // per tile: its first camera pixel
in vec2 in_slot;       // per tile: its slot's first sub-pixel in the atlas
uniform vec2 u_view;   // [sub-px] the atlas viewport's size
uniform float u_ss;
uniform float u_pitch; // [sub-px] a slot's side
uniform vec2 u_depth_range;
out vec3 v_rel;
void main() {
    float z = in_proj.z;
    // pixel j's area [j - 1/2, j + 1/2] covers sub-pixels [ss (j - tile), ss (j - tile + 1))
    vec2 win = in_slot + (in_proj.xy - in_tile_px + 0.5) * u_ss;
    vec2 ndc = win / u_view * 2.0 - 1.0;
    float zn = (z - u_depth_range.x) / (u_depth_range.y - u_depth_range.x) * 2.0 - 1.0;
    gl_Position = vec4(ndc * z, zn * z, z);
    gl_ClipDistance[0] = (win.x - in_slot.x) * z;
    gl_ClipDistance[1] = (in_slot.x + u_pitch - win.x) * z;
    gl_ClipDistance[2] = (win.y - in_slot.y) * z;
    gl_ClipDistance[3] = (in_slot.y + u_pitch - win.y) * z;
    v_rel = in_rel;
}
"""

# The shading of one sample, shared by the frame's pass and the supersampling's means.
SHADE_GLSL = (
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
// The sample at pixel coordinates px whose ray meets the rasterised facet at rel (relative
// to the nucleus centre, C [km]), a mesh's facet normal nrm (either orientation; unused
// for the analytic shapes): (x_hit, s_hit, 1, radiance).
vec4 nucleus_sample(vec2 px, vec3 rel, vec3 nrm) {
    vec3 w = ray_uv1(px);
    vec3 d = w / sqrt(dot(w, w));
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
        // oriented to the camera (the first facet a ray hits on a closed, outward mesh
        // faces it)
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
    return vec4(dot(rel, d), sqrt(dot(p_cam, p_cam)), 1.0, i_f * u_e_over_pi);
}
"""
)

# A mesh's flat facet normal, as the reference's: v_rel is linear on the facet, so its
# screen derivatives span the facet's plane.
FACET_NORMAL_GLSL = """
vec3 facet_normal(vec3 rel) {
    return u_analytic == 1 ? vec3(0.0) : normalize(cross(dFdx(rel), dFdy(rel)));
}
"""

NUCLEUS_FS = SHADE_GLSL + FACET_NORMAL_GLSL + """
in vec3 v_rel;
out vec4 out_geom;   // (x_hit, s_hit, hit, radiance): one fetch for the coma pass
void main() {
    out_geom = nucleus_sample(pixel_coords(), v_rel, facet_normal(v_rel));
}
"""

# The atlas keeps each sub-sample's facet point and normal; the means shade them (only the
# edge pixels' sub-samples, densely: llvmpipe shades small triangles in mostly idle lanes).
ATLAS_FS = """
#version 430
uniform int u_analytic;
in vec3 v_rel;
layout(location = 0) out vec4 out_rel;  // (rel, 1): a hit
layout(location = 1) out vec4 out_nrm;
""" + FACET_NORMAL_GLSL + """
void main() {
    out_rel = vec4(v_rel, 1.0);
    out_nrm = vec4(facet_normal(v_rel), 0.0);
}
"""

# One fragment per edge pixel (a compact list, so that llvmpipe's lanes are full: edge
# pixels are sparse in the frame), its mean written in place into the frame's target.
MEAN_FS = SHADE_GLSL + """
uniform isampler2D u_list;      // (pixel x, y, its first atlas sub-pixel x, y), row-major
uniform int u_count;            // edge pixels in the list
uniform sampler2D u_atlas_rel;  // (rel, hit) of each sub-sample
uniform sampler2D u_atlas_nrm;  // its facet normal
layout(rgba32f) uniform image2D u_geom;  // the frame's (x_hit, s_hit, hit, radiance)
uniform int u_ssi;
uniform float u_ss;
void main() {
    ivec2 f = ivec2(gl_FragCoord.xy);
    if (f.y * textureSize(u_list, 0).x + f.x >= u_count) discard;
    ivec4 e = texelFetch(u_list, f, 0);
    // atlas sub-pixel s samples px = (pixel - s0 / ss) + (s + 1/2)/ss - 1/2, s0 = the pixel's
    // first: sub-pixel k of pixel j at j + (k + 1/2)/ss - 1/2, the reference's grid (the
    // tile draw's: its first pixel less its slot / ss, an integer)
    vec2 origin = vec2(e.xy - e.zw / u_ssi);
    double sum = 0.0lf;  // float64, as numpy's mean of the float32 samples
    for (int b = 0; b < u_ssi; ++b) {
        for (int a = 0; a < u_ssi; ++a) {
            ivec2 s = e.zw + ivec2(a, b);
            vec4 r = texelFetch(u_atlas_rel, s, 0);
            if (r.w > 0.5) {
                vec2 px = origin + (vec2(s) + 0.5) / u_ss - 0.5;
                vec3 nrm = texelFetch(u_atlas_nrm, s, 0).xyz;
                sum += double(nucleus_sample(px, r.xyz, nrm).w);
            }
        }
    }
    vec4 g = imageLoad(u_geom, e.xy);  // each pixel once: no other invocation writes it
    imageStore(u_geom, e.xy, vec4(g.xyz, float(sum / double(u_ssi * u_ssi))));
}
"""


_CULL_SLACK_PX2 = 1e-6  # [px²] twice the projected area below which a face is never culled
_GL_CLIP_DISTANCE0 = 0x3000  # glEnable(GL_CLIP_DISTANCEi): moderngl has no flag for it


def closed_outward(faces: np.ndarray) -> bool:
    """True when every directed edge (a, b) of ``faces`` appears once and its opposite (b, a)
    once too: a closed mesh with one consistent winding (the loaders check it outward), so
    the first facet any camera or Sun ray meets faces that ray and the others may be culled."""
    e = np.asarray(faces, dtype=np.int64)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = int(e.max()) + 1
    fwd = np.sort(e[:, 0] * n + e[:, 1])
    back = np.sort(e[:, 1] * n + e[:, 0])
    return bool(np.all(fwd[1:] != fwd[:-1]) and np.array_equal(fwd, back))


class NucleusPass:
    """Rasterises one :class:`NucleusMesh` into (radiance, geometry) colour attachments."""

    # False: the silhouette keeps its pixel-centre samples (benchmarks/gl_silhouette.py
    # measures the supersampling's cost against it)
    supersample_silhouette = True

    def __init__(
        self, ctx: moderngl.Context, mesh: NucleusMesh, shadows: SunShadowMap | None = None
    ) -> None:
        """``shadows``: the renderer's Sun depth map, shared (None: no self-shadowing)."""
        self.ctx = ctx
        self.mesh = mesh
        self.prog = ctx.program(vertex_shader=NUCLEUS_VS, fragment_shader=NUCLEUS_FS)
        self.atlas_prog = ctx.program(vertex_shader=ATLAS_VS, fragment_shader=ATLAS_FS)
        self.mean_prog = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=MEAN_FS)
        self._mean_vao = ctx.vertex_array(self.mean_prog, [])
        n = mesh.vertices_P_km.shape[0]
        self.vbo = ctx.buffer(reserve=n * 6 * 4)
        self.ibo = ctx.buffer(mesh.faces.astype("i4").tobytes())
        self.vao = ctx.vertex_array(
            self.prog, [(self.vbo, "3f 3f", "in_proj", "in_rel")], self.ibo
        )
        # A closed, consistently wound mesh: the facets turned away from the camera (from
        # the Sun, in its depth map) are never the nearest, and culling them halves the work
        self.cull_back = closed_outward(mesh.faces)
        self.shadows = shadows
        self.shadow_vao = shadows.vertex_array(self.vbo, self.ibo) if shadows else None
        self._shadow_tex: moderngl.Texture | None = None
        self._shadow_uniforms: tuple[np.ndarray, float, int] | None = None
        self._box: PixelBox = (0, 0, 0, 0)
        self._proj = np.zeros((0, 3))
        self._uniforms: dict[str, object] = {}
        self._edges: EdgePasses | None = None
        self._tile_fbo: moderngl.Framebuffer | None = None
        self._tile_ibo: moderngl.Buffer | None = None
        self._tile_inst: moderngl.Buffer | None = None
        self._tile_cmds: moderngl.Buffer | None = None
        self._tile_vao: moderngl.VertexArray | None = None
        self._list_tex: moderngl.Texture | None = None
        # the last frame's supersampling (None: not drawn lit), its draws (indirect
        # commands, up to two a tile) and API draw calls (one an atlas)
        self.last_plan: SupersamplePlan | None = None
        self.last_draws = 0
        self.last_draw_calls = 0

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
        self._shadow_tex = self.shadows.render(self.shadow_vao, basis, rb, size,
                                               cull_back=self.cull_back)
        self._shadow_uniforms = (basis, rb, size)

    def _set_uniforms(self, p: moderngl.Program) -> None:
        """This frame's shading uniforms (render's) on program ``p``."""
        for name, value in self._uniforms.items():
            if name not in p:
                continue
            if isinstance(value, bytes):
                p[name].write(value)
            else:
                p[name].value = value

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
        u: dict[str, object] = {
            "u_depth_range": (near, far),
            "u_albedo": nuc.albedo,
            "u_beta_ln": 0.4 * math.log(10.0) * nuc.phase_coeff_mag_deg,
            "u_lunar_lambert": int(nuc.shading == "lunar-lambert"),
            "u_L": nuc.lunar_lambert_L,
            "u_analytic": int(nuc.shape != "mesh"),
            "u_cast_shadows": int(self._shadow_tex is not None),
            "u_e_over_pi": (solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
                            if light else 0.0),
        }
        if self._shadow_tex is not None and self._shadow_uniforms is not None:
            basis, rb, size = self._shadow_uniforms
            self._shadow_tex.use(3)
            u["u_shadow_map"] = 3
            u["u_sun_basis"] = basis.T.astype("f4").tobytes()  # column-major
            u["u_rb"] = rb
            u["u_texel_km"] = 2.0 * rb / size
        if nuc.shape != "mesh":
            axes = (np.full(3, float(nuc.radius_km)) if nuc.shape == "sphere"
                    else np.asarray(nuc.semi_axes_km, dtype=np.float64))
            dcm_CP = scene.pose.dcm_CN @ nuc.dcm_PN.T
            m_C = dcm_CP @ np.diag(axes**-2.0) @ dcm_CP.T
            u["u_M"] = m_C.T.astype("f4").tobytes()  # GLSL matrices are column-major
        self._uniforms = u
        self._frame_geometry = g
        self._set_uniforms(p)
        p["u_box"].value = (0.0, 0.0, g.width_px, g.height_px)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self._cull(True)
        self.vao.render(moderngl.TRIANGLES)
        self.last_plan = None
        if light and self.supersample_silhouette:
            self._supersample_edges(scene, g)
        self._cull(False)
        self.ctx.disable(moderngl.DEPTH_TEST)

    def _cull(self, on: bool) -> None:
        if on and self.cull_back:
            self.ctx.enable(moderngl.CULL_FACE)
            # pixel y runs down the image (camera frame C: x right, y down, z forward) and
            # up NDC: a mirror, so the facets that face the camera wind clockwise on screen
            self.ctx.cull_face = "front"
        else:
            self.ctx.disable(moderngl.CULL_FACE)

    def _edge_mask(self, scene: Scene, target: moderngl.Framebuffer) -> np.ndarray:
        """The reference's supersampled pixels in the box (module docstring), from the
        pixel-centre samples in ``target`` (on the GPU, :mod:`renderer.gl.edge_passes`)."""
        assert self._edges is not None
        x0, y0, x1, y1 = self._box
        if small_disc(bounding_diameter_px(scene)):
            # the box's pixel rays, by the reference's formula (renderer.scene.grid_rays_C,
            # elementwise: the same bits), without the whole frame's
            cam = scene.camera
            cx, cy = cam.principal_point_px
            u, v = np.meshgrid((np.arange(x0, x1, dtype=np.float64) - cx) / cam.fx_px,
                               (np.arange(y0, y1, dtype=np.float64) - cy) / cam.fy_px)
            d_C = np.stack([u, v, np.ones_like(u)], axis=-1)
            d_C /= np.linalg.norm(d_C, axis=-1, keepdims=True)
            return near_bounding_disc(scene, d_C)
        return self._edges.edge_mask(target.color_attachments[0], self._box)

    def _supersample_edges(self, scene: Scene, g: FrameGeometry) -> None:
        """The edge pixels' radiance channel rewritten with their ss × ss means, all on the
        GPU: the edge mask (read back, one byte a pixel, to plan the tiles), the tiles of
        :func:`plan_supersample`, each with only the faces that reach it
        (:func:`faces_by_tile`), drawn at ss × the resolution into an atlas of our own in
        one multi-draw per atlas full, and the means written into the bound target's
        radiance channel; its hit geometry is left as drawn."""
        x0, y0, x1, y1 = self._box
        if x1 <= x0 or y1 <= y0:
            return
        ctx = self.ctx
        target, viewport = ctx.fbo, ctx.viewport
        if self._edges is None:
            self._edges = EdgePasses(ctx)
        self.last_draws = self.last_draw_calls = 0
        edge = self._edge_mask(scene, target)
        plan = plan_supersample(edge, edge_supersample(bounding_diameter_px(scene)),
                                g.width_px * g.height_px)
        self.last_plan = plan
        if plan.tiles:
            side, ss = plan.side_px, plan.ss
            tiles = np.asarray(plan.tiles, dtype=np.int64)
            tri, starts, n_every = faces_by_tile(self._proj, self._drawn_faces(), (x0, y0),
                                                 side, tiles)
            per_row = _ATLAS_SUBPX[0] // (side * ss)
            per_atlas = per_row * (_ATLAS_SUBPX[1] // (side * ss))
            self._upload_tiles(tri, tiles, x0, y0, side, ss, per_row, per_atlas)
            # each edge pixel's tile (index into tiles), through the box's tile grid
            grid = np.full((-(-(y1 - y0) // side), -(-(x1 - x0) // side)), -1, np.int64)
            grid[tiles[:, 1] // side, tiles[:, 0] // side] = np.arange(len(tiles))
            rows, cols = np.nonzero(edge)
            owner = grid[rows // side, cols // side]
            for b in range(0, len(tiles), per_atlas):
                n = min(per_atlas, len(tiles) - b)
                self._draw_atlas(b, n, starts, n_every, side, ss, per_row)
                mine = (owner >= b) & (owner < b + n)
                slot = owner[mine] - b
                sy, sx = np.divmod(slot, per_row)
                ty, tx = tiles[owner[mine], 1], tiles[owner[mine], 0]
                r, c = rows[mine], cols[mine]
                # (pixel, its first sub-pixel in the atlas: slot corner + ss × offset in tile)
                entries = np.column_stack([x0 + c, y0 + r, sx * side * ss + (c - tx) * ss,
                                           sy * side * ss + (r - ty) * ss])
                self._write_means(target, entries, ss)
        target.use()
        ctx.viewport = viewport

    def _drawn_faces(self) -> np.ndarray:
        """The faces the atlas may need: all, or on a closed mesh (culled) only those not
        clearly turned away from the camera — the GPU culls those anyway, but after
        clipping them to their tiles' slots, which costs llvmpipe more than drawing does.
        A face with a vertex at or behind the camera plane, or of a projected area within
        ``_CULL_SLACK_PX2`` of zero (where float32 could decide either way), stays."""
        faces = self.mesh.faces
        if not self.cull_back:
            return faces
        v = self._proj[faces]
        a = v[:, 1, :2] - v[:, 0, :2]
        b = v[:, 2, :2] - v[:, 0, :2]
        area2 = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        behind = np.min(v[:, :, 2], axis=1) <= 0
        # in pixel coordinates (y down) the faces turned to the camera wind clockwise: area2 < 0
        return faces[behind | (area2 < _CULL_SLACK_PX2)]

    def _upload_tiles(
        self, tri: np.ndarray, tiles: np.ndarray, x0: int, y0: int, side: int, ss: int,
        per_row: int, per_atlas: int,
    ) -> None:
        """The tiles' face lists, and each tile's (first pixel, first atlas sub-pixel) as
        an instanced attribute (tile n in slot n mod ``per_atlas`` of its atlas)."""
        slot = np.arange(len(tiles)) % per_atlas
        sy, sx = np.divmod(slot, per_row)
        px = tiles + (x0, y0)
        inst = np.column_stack([px, sx * side * ss, sy * side * ss]).astype("f4")
        ctx = self.ctx
        data = {"ibo": tri.tobytes(), "inst": inst.tobytes()}
        grow = (self._tile_ibo is None or self._tile_inst is None
                or self._tile_ibo.size < len(data["ibo"])
                or self._tile_inst.size < len(data["inst"]))
        if grow:
            for obj in (self._tile_vao, self._tile_ibo, self._tile_inst):
                if obj is not None:
                    obj.release()
            self._tile_ibo = ctx.buffer(reserve=max(len(data["ibo"]), 12) * 2)
            self._tile_inst = ctx.buffer(reserve=max(len(data["inst"]), 24) * 2)
            self._tile_vao = ctx.vertex_array(
                self.atlas_prog,
                [(self.vbo, "3f 3f", "in_proj", "in_rel"),
                 (self._tile_inst, "2f 2f/i", "in_tile_px", "in_slot")],
                self._tile_ibo,
            )
        assert self._tile_ibo is not None and self._tile_inst is not None
        self._tile_ibo.write(data["ibo"])
        self._tile_inst.write(data["inst"])

    def _draw_atlas(
        self, first_tile: int, n: int, starts: np.ndarray, n_every: int, side: int, ss: int,
        per_row: int,
    ) -> None:
        """Draw tiles first_tile … first_tile + n − 1 (faces: the ``n_every`` drawn in every
        tile, then tile t's run starts[t] … starts[t + 1] of the index buffer) at ss × ss
        sub-pixels into their slots of the atlas, in one multi-draw-indirect call: up to two
        commands a tile (count, instances 1, first index, base vertex 0, base instance =
        the tile, which picks its instanced attribute)."""
        ctx = self.ctx
        if self._tile_fbo is None:
            m = _ATLAS_SUBPX
            self._tile_fbo = ctx.framebuffer(
                [ctx.texture(m, 4, dtype="f4"), ctx.texture(m, 4, dtype="f4")],
                ctx.depth_renderbuffer(m),
            )
        t = np.arange(first_tile, first_tile + n)
        lo, hi = starts[t], starts[t + 1]
        cmds = np.zeros((n, 2, 5), dtype=np.uint32)
        cmds[:, 0, 0] = 3 * n_every
        cmds[:, 1, 0] = 3 * (hi - lo)
        cmds[:, 1, 2] = 3 * lo
        cmds[:, :, 1] = 1
        cmds[:, :, 4] = t[:, None]
        cmds = cmds.reshape(-1, 5)
        cmds = cmds[cmds[:, 0] > 0]
        if self._tile_cmds is None or self._tile_cmds.size < cmds.nbytes:
            if self._tile_cmds is not None:
                self._tile_cmds.release()
            self._tile_cmds = ctx.buffer(reserve=max(cmds.nbytes, 20) * 2)
        self._tile_cmds.write(cmds.tobytes())
        pitch = side * ss
        rows = (n - 1) // per_row + 1
        used = (0, 0, per_row * pitch, rows * pitch)
        fbo = self._tile_fbo
        fbo.use()
        ctx.viewport = used
        ctx.enable(moderngl.DEPTH_TEST)
        self._cull(True)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=used)
        p = self.atlas_prog
        self._set_uniforms(p)
        p["u_ss"].value = float(ss)
        p["u_pitch"].value = float(pitch)
        p["u_view"].value = (float(used[2]), float(used[3]))
        assert self._tile_vao is not None
        for i in range(4):
            ctx.enable_direct(_GL_CLIP_DISTANCE0 + i)
        if len(cmds):
            self._tile_vao.render_indirect(self._tile_cmds, moderngl.TRIANGLES, count=len(cmds))
            self.last_draw_calls += 1
        for i in range(4):
            ctx.disable_direct(_GL_CLIP_DISTANCE0 + i)
        self.last_draws += len(cmds)

    def _write_means(self, target: moderngl.Framebuffer, entries: np.ndarray, ss: int) -> None:
        """Each edge pixel of ``entries`` ((n, 4): pixel x, y and its first sub-pixel x, y in
        the atlas) gets the mean of its ss × ss sub-samples, each shaded here as the frame's
        pass shades a pixel, summed in float64 and divided by ss² (numpy's float64 ``mean``
        of float32 samples), in ``target``'s radiance channel only (image load/store, each
        pixel by one fragment); its other channels and pixels stay as drawn."""
        assert self._edges is not None and self._tile_fbo is not None
        n = len(entries)
        if n == 0:
            return
        w, h = target.size
        rows = -(-n // w)
        data = np.zeros((rows * w, 4), np.int32)
        data[:n] = entries
        tex = self._list_tex
        if tex is None or tex.width != w or tex.height < rows:  # grown as needed (a texture)
            if tex is not None:
                tex.release()
            tex = self._list_tex = self.ctx.texture((w, rows), 4, dtype="i4")
        tex.write(data.tobytes(), viewport=(0, 0, w, rows))
        tex.use(6)
        rel, nrm = self._tile_fbo.color_attachments
        rel.use(7)
        nrm.use(8)
        geom = target.color_attachments[0]
        geom.bind_to_image(1, read=True, write=True)
        p = self.mean_prog
        set_frame_uniforms(p, self._frame_geometry)
        self._set_uniforms(p)
        for name, value in (("u_list", 6), ("u_count", n), ("u_atlas_rel", 7),
                            ("u_atlas_nrm", 8), ("u_geom", 1), ("u_ssi", ss),
                            ("u_ss", float(ss))):
            p[name].value = value
        self._edges.plain_state()
        # any target at least the list's size serves: the fragments write only the image
        fbo = self._edges.scratch(target.size)
        fbo.color_mask = (False, False, False, False)
        fbo.use()
        self.ctx.viewport = (0, 0, w, rows)
        self._mean_vao.render(moderngl.TRIANGLES, vertices=3)
        fbo.color_mask = (True, True, True, True)
        self.ctx.memory_barrier()  # the coma pass samples the target next
        target.use()

    def release(self) -> None:
        for obj in (self._tile_vao, self._tile_ibo, self._tile_inst, self._tile_cmds,
                    self._list_tex, self._edges):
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
        for obj in (self.vao, self.vbo, self.ibo, self._mean_vao, self.prog, self.atlas_prog,
                    self.mean_prog):
            obj.release()
