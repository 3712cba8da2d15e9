"""The display chain on the GPU: radiance → the OLED's integer drive levels, in one GL pass.

The same mapping as :class:`harness.display.driver.DisplayDriver` (its CPU form is the
reference): the target radiance x = L · gain becomes a fractional drive level through the
calibration's piecewise-linear inverse (``np.interp``: clipped to the table, exact at its
nodes), then an integer: ⌊d + u⌋ with temporal dither u ∈ [0, 1), rint(d + u) clipped to
0..d_max with the fixed spatial pattern u ∈ [−½, ½), rint(d) without dither.

**Bit-exact with the CPU path.** Each fragment maps in float32: a bucket of x's float bits
brackets np.interp's segment; where every bucket holds at most one node (8- and 10-bit
gamma tables) the bucket's texel carries the two linear pieces that meet there and the
level is their min or max (one fetch), otherwise a short bisection of the table follows
(12-bit). Its level can differ from the float64 one only
where d + u lies within ``eps`` of a rounding boundary (an integer for ⌊·⌋, a half-integer
for rint), ``eps`` bounding the float32 error for this table (:func:`float32_drive_error`):
those fragments — a few in a thousand — are flagged with ``NEAR_BIT`` (bit 15; levels have
≤ 12 bits) and the driver redoes them with its own numpy code
(:meth:`harness.display.driver.DisplayDriver.drive_levels`), so every level read back is
the CPU path's. In the texture itself a flagged level is the float32 one (bits 0–14,
within 1 LSB of the CPU's): what a window sink shows, masked with ``0x7fff``. The same
uniforms u are used: the driver draws them from its seeded stream and hands them over.
(Float64 in the shader was tried for those fragments: on llvmpipe it cost more than the
rest of the pass.)

**Cost on llvmpipe** (a CPU rasteriser: a texel fetch costs ~1 ms of CPU per 10⁶, the
per-pixel arithmetic the rest): a fragment maps 4 horizontally adjacent pixels (2 or 1
where the width is not a multiple of 4), its radiance and dither read as one RGBA32F texel
each — the host frame's bytes as they are, no repacking — and its levels written as one
RGBA16UI texel, read back as the (h, w) uint16 frame. With a hook set, one pixel a fragment
(R32F in, R16UI out).

Frame order (the hooks): render (a GL texture) → ``prewarp`` (helper calib's geometric
pre-warp, :mod:`renderer.gl.prewarp_pass`, a texture → texture callable) → drive-level
mapping (this pass) → ``marker`` (helper hilrt's frame marker, stamped into the drive-level
framebuffer) → the sink (a window shows the drive texture; the simulated camera reads the
levels back once, as uint16). ``prewarp`` fits ``PrewarpPass.run``; with it set the driver
also reads the warped frame back once (its flagged levels and clipped count need it).

Assumptions and limitations: a table of at most 8192 nodes (a texture row) with finite, strictly
increasing radiances (``DisplayCalibration`` checks this) and a float32 error bound under
¼ drive step; the clipped-pixel count is the driver's (on the host frame).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.gl.coma_pass import FULLSCREEN_VS

__all__ = ["NEAR_BIT", "DisplayPass", "DriveTable", "float32_drive_error"]

DITHER_MODES = ("none", "temporal", "spatial")
NEAR_BIT = 1 << 15  # flags a level within the float32 bound of a rounding boundary
MAX_NODES = 8192  # a table texture's width (GL 4.3 guarantees 16 384 texels a row)
_VECTORS = {1: ("float", "uint"), 2: ("vec2", "uvec2"), 4: ("vec4", "uvec4")}
_SAFETY = 4.0  # on the float32 error bound (rounding counted once per operation)

DISPLAY_FS = """
#version 430
// PACK horizontally adjacent pixels per fragment: the host frame's bytes read as a
// (w/PACK, h) texture of PACK channels, the levels written as PACK-channel R(G)(BA)16UI
// texels of the same byte layout (on llvmpipe a vec4 fetch of four pixels costs about what
// a float fetch of one did). VEC/UVEC are PACK's vector types.
// The table: (x_j, slope_j, d_j) float32 in an RGBA32F texture; the bucket texture
// brackets np.interp's search by the float bits of x: bucket k holds (lo, hi, bits of
// x_mid) with x_lo <= x < x_hi for every x in it and mid = (lo + hi) / 2, so its first
// bisection needs no fetch and STEPS - 1 more finish it.
#if !PIECES
uniform sampler2D u_tab;       // (x_j, slope_j, d_j, 0), N x 1
uniform isampler2D u_bucket;   // (lo, hi, floatBits(x_mid), 0), NB x 1
#endif
uniform int u_key0;            // float bits of the first bucket's start
#if DITHER == 1
uniform sampler2D u_u;         // temporal dither, [0, 1)
#elif DITHER == 2
uniform sampler2D u_ud;        // spatial dither, [-1/2, 1/2), rounded to float32
#endif
uniform sampler2D u_src;       // radiance [W m-2 sr-1 nm-1], PACK pixels a texel
uniform float u_gain_f;
uniform float u_eps;           // bound on |float32 - float64| of the level before rounding
uniform float u_max_drive;
uniform float u_x_first, u_x_last, u_d_first, u_d_last;
out UVEC frag;

#if PIECES
// A bucket holds at most one node: its texel has the two linear pieces d = a x + c that
// meet there (the same piece twice where none), and np.interp's value is the smaller of
// the two where the curve bends down at the node (a_hi < a_lo), the larger where it bends
// up: one fetch, no search.
uniform sampler2D u_piece;     // (a_lo, c_lo, a_hi, c_hi), NB x 1
float drive_f(float x) {
    int key = clamp((floatBitsToInt(x) - u_key0) >> SHIFT, 0, NB - 1);
    vec4 p = texelFetch(u_piece, ivec2(key, 0), 0);
    float f = p.x * x + p.y, g = p.z * x + p.w;
    float v = p.z < p.x ? min(f, g) : max(f, g);
    return x < u_x_first ? u_d_first : (x >= u_x_last ? u_d_last : v);
}
#else
// np.interp's index: the largest j < N - 1 with x_j <= x (x_0 <= x < x_{N-1}).
int search_f(float x) {
    int key = clamp((floatBitsToInt(x) - u_key0) >> SHIFT, 0, NB - 1);
    ivec4 b = texelFetch(u_bucket, ivec2(key, 0), 0);
    int lo = b.x, hi = b.y;
#if STEPS > 0
    bool le = intBitsToFloat(b.z) <= x;
    int mid = (lo + hi) >> 1;
    lo = le ? mid : lo; hi = le ? hi : mid;
    for (int s = 1; s < STEPS; ++s) {
        mid = (lo + hi) >> 1;
        le = texelFetch(u_tab, ivec2(mid, 0), 0).x <= x;
        lo = le ? mid : lo; hi = le ? hi : mid;
    }
#endif
    return lo;
}
float drive_f(float x) {
    vec3 t = texelFetch(u_tab, ivec2(search_f(x), 0), 0).xyz;
    float v = t.y * (x - t.x) + t.z;
    return x < u_x_first ? u_d_first : (x >= u_x_last ? u_d_last : v);
}
#endif
void main() {
    ivec2 ij = ivec2(gl_FragCoord.xy);
    VEC src = VEC(texelFetch(u_src, ij, 0));
#if DITHER == 1
    VEC u = VEC(texelFetch(u_u, ij, 0));
#elif DITHER == 2
    VEC u = VEC(texelFetch(u_ud, ij, 0));
#endif
    UVEC out_v;
    for (int c = 0; c < PACK; ++c) {
        float v = drive_f(SRC(c) * u_gain_f);
#if DITHER == 1
        v += U(c);
        float fl = floor(v);
        bool near = v - fl < u_eps || v - fl > 1.0 - u_eps;
        uint level = uint(max(fl, 0.0));
#else
#if DITHER == 2
        v += U(c);
#endif
        bool near = abs(v - floor(v) - 0.5) < u_eps;
        uint level = uint(clamp(roundEven(v), 0.0, u_max_drive));
#endif
        OUT(c) = level | (near ? NEAR_BIT : 0u);
    }
    frag = out_v;
}
"""


@dataclass(frozen=True, slots=True)
class DriveTable:
    """A calibration's inverse as numpy's ``interp`` evaluates it: nodes, slopes, levels."""

    radiance: NDArray[np.float64]  # x_j [W m⁻² sr⁻¹ nm⁻¹], strictly increasing
    drive: NDArray[np.float64]  # d_j, increasing
    slope: NDArray[np.float64]  # (d_{j+1} − d_j)/(x_{j+1} − x_j), numpy's own, 0 at the end

    @classmethod
    def of(cls, radiance: NDArray[np.floating], drive: NDArray[np.floating]) -> DriveTable:
        x = np.asarray(radiance, dtype=np.float64)
        d = np.asarray(drive, dtype=np.float64)
        if x.ndim != 1 or x.size < 2 or x.size != d.size or np.any(np.diff(x) <= 0):
            raise ValueError(
                "a drive table needs >= 2 strictly increasing radiances, one drive level each; "
                f"got {x.size} radiances and {d.size} levels"
            )
        slope = np.append((d[1:] - d[:-1]) / (x[1:] - x[:-1]), 0.0)
        return cls(x, d, slope)

    def buckets(self, max_buckets: int = 16384) -> tuple[int, int, NDArray[np.int32], int]:
        """(key0, shift, (lo, hi) per bucket, steps): the float32 search's brackets.

        A positive float32's bit pattern is monotonic in its value, so buckets of 2^shift
        consecutive patterns from x_0's cover the table in near-logarithmic steps; bucket k
        holds the float32 search's (lo, hi), x_lo ≤ x < x_hi for every x in it, and
        ``steps`` bisections finish any bucket."""
        xf = self.radiance.astype(np.float32)
        key0 = int(xf[0].view(np.int32)) if xf[0] > 0 else 0
        span = int(xf[-1].view(np.int32)) - key0 + 1
        shift = max(math.ceil(math.log2(max(span / max_buckets, 1.0))), 0)
        nb = -(-span // (1 << shift))
        starts = key0 + (np.arange(nb, dtype=np.int64) << shift)
        ends = np.minimum(starts + (1 << shift) - 1, int(xf[-1].view(np.int32)))
        a = starts.astype(np.int32).view(np.float32)
        b = ends.astype(np.int32).view(np.float32)
        n = xf.size
        lo = np.clip(np.searchsorted(xf, a, side="right") - 1, 0, n - 2)
        hi = np.clip(np.searchsorted(xf, b, side="right"), 1, n - 1)
        hi = np.maximum(hi, lo + 1)
        width = int(np.max(hi - lo))
        steps = math.ceil(math.log2(width)) if width > 1 else 0
        return key0, shift, np.stack([lo, hi], axis=1).astype(np.int32), steps


def float32_drive_error(table: DriveTable) -> float:
    """A bound on |float32 − float64| of d + u before rounding, for any x in the table.

    Each float32 operation rounds by ≤ 2⁻²⁴ of its result: x·gain (two roundings) moves
    x by ≤ 2⁻²³|x|, so the level by ≤ 2⁻²³·reach, reach = |slope_j|·|x| over the x the
    piece j is evaluated at (its segment, and with :func:`two_pieces` the neighbouring one
    inside a bucket). The search form s_j·(x − x_j) + d_j adds ≤ 2⁻²⁴·reach for x_j and as
    much for the product; the two-piece form a_j·x + c_j, with a_j and c_j rounded to
    float32 and |c_j| ≤ |d_j| + reach, ≤ 3·2⁻²⁴·reach (a_j, the product, c_j); the sums with
    d_j (or c_j) and u add ≤ 2⁻²⁴ of a value ≤ d_max + 1 each. So ≤ 2⁻²¹·reach + 4·2⁻²⁴·top
    either way, counted with a safety factor of 4.
    """
    x = np.abs(table.radiance)
    # a segment's piece may be evaluated up to the next segment's end (two_pieces)
    x_far = np.maximum(np.maximum(x[:-1], x[1:]), np.append(x[2:], x[-1]))
    reach = x_far * np.abs(table.slope[:-1])
    top = float(np.max(np.abs(table.drive))) + 1.0
    return _SAFETY * (float(np.max(reach)) * 2.0**-21 + 4.0 * top * 2.0**-24)


def two_pieces(table: DriveTable, brackets: NDArray[np.int32]) -> NDArray[np.float32]:
    """Per bucket of at most one inner node (``hi − lo ≤ 2``), float32 (a_lo, c_lo, a_hi,
    c_hi): the linear pieces d = a·x + c of segments lo and hi − 1 (the same one twice
    where hi = lo + 1), a the float32 slope and c = d_j − a·x_j rounded from float64."""
    lo, hi = brackets[:, 0], brackets[:, 1] - 1
    if np.any(hi - lo > 1):
        raise ValueError("two_pieces needs buckets of at most one inner node")
    a = table.slope.astype(np.float32)
    c = (table.drive - a.astype(np.float64) * table.radiance).astype(np.float32)
    return np.stack([a[lo], c[lo], a[hi], c[hi]], axis=1)


class DisplayPass:
    """Radiance texture → uint16 drive levels (R16UI), with the pre-warp and marker hooks.

    ``prewarp`` (texture → texture) runs before the mapping, ``marker`` (drive-level
    framebuffer → None) after it; both None by default (helpers calib and hilrt set them).
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.prewarp: Callable[[moderngl.Texture], moderngl.Texture] | None = None
        self.marker: Callable[[moderngl.Framebuffer], None] | None = None
        self._programs: dict[tuple, tuple[moderngl.Program, moderngl.VertexArray]] = {}
        self._table: DriveTable | None = None
        self._table_key: tuple | None = None
        self._textures: dict[tuple, moderngl.Texture] = {}
        self._bound: dict[str, moderngl.Texture] = {}
        self._targets: dict[
            tuple[int, int, int], tuple[moderngl.Texture, moderngl.Framebuffer]
        ] = {}
        # the spatial pattern last uploaded, held (an id() could be reused once it is freed)
        self._spatial: tuple[NDArray[np.floating], int] | None = None
        self._eps = 0.0
        self.last_source: moderngl.Texture | None = None  # what the last render mapped

    def _texture(
        self, name: str, size: tuple[int, int], comps: int, dtype: str, data: NDArray
    ) -> moderngl.Texture:
        """A NEAREST texture kept per (name, shape) and rewritten (cameras of several sizes
        may share the pass); ``self._bound[name]`` is the one last written."""
        key = (name, size, comps, dtype)
        tex = self._textures.get(key)
        if tex is None:
            tex = self.ctx.texture(size, comps, data, dtype=dtype)
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._textures[key] = tex
        else:
            tex.write(data)
        self._bound[name] = tex
        return tex

    def set_table(self, table: DriveTable) -> None:
        """Upload a calibration's inverse (kept until another table is set)."""
        if table is self._table:
            return
        eps = float32_drive_error(table)
        if eps >= 0.25:
            raise ValueError(
                f"this calibration's float32 error bound is {eps:.3g} drive steps; the "
                "GPU mapping needs < 0.25 (use the CPU DisplayDriver)"
            )
        n = table.radiance.size
        if n > MAX_NODES:
            raise ValueError(f"the GPU mapping takes up to {MAX_NODES} nodes, got {n}")
        self._table, self._eps = table, eps
        key0, shift, brackets, steps = table.buckets()
        self._table_key = (n, shift, brackets.shape[0], steps)
        self._uniforms = {
            "u_key0": key0,
            "u_x_first": float(np.float32(table.radiance[0])),
            "u_x_last": float(np.float32(table.radiance[-1])),
            "u_d_first": float(np.float32(table.drive[0])),
            "u_d_last": float(np.float32(table.drive[-1])),
        }
        xf = table.radiance.astype("f4")
        tab = np.zeros((n, 4), "f4")
        tab[:, 0], tab[:, 1], tab[:, 2] = xf, table.slope, table.drive
        self._texture("tab", (n, 1), 4, "f4", tab)
        # (lo, hi, float bits of x_mid): the first bisection's node comes with the bucket
        mid = (brackets[:, 0] + brackets[:, 1]) >> 1
        bucket = np.zeros((brackets.shape[0], 4), np.int32)
        bucket[:, :2], bucket[:, 2] = brackets, xf[mid].view(np.int32)
        self._texture("bucket", (brackets.shape[0], 1), 4, "i4", bucket)
        if steps <= 1:  # at most one node inside a bucket: its two pieces, one fetch
            self._texture("piece", (brackets.shape[0], 1), 4, "f4", two_pieces(table, brackets))

    def pack_for(self, width: int) -> int:
        """Pixels per fragment for a frame ``width`` wide: 4 (or 2) adjacent pixels in one
        texel where the width allows, 1 with a hook set (they take one pixel a texel)."""
        if self.prewarp is not None or self.marker is not None:
            return 1
        return 4 if width % 4 == 0 else 2 if width % 2 == 0 else 1

    def _program(self, mode: int, pack: int) -> tuple[moderngl.Program, moderngl.VertexArray]:
        assert self._table_key is not None
        n, shift, nb, steps = self._table_key
        key = (*self._table_key, mode, pack)
        if key not in self._programs:
            vec, uvec = _VECTORS[pack]
            pick = "{0}" if pack == 1 else "{0}[c]"
            defines = (
                f"#define N {n}\n#define SHIFT {shift}\n#define NB {nb}\n"
                f"#define STEPS {steps}\n#define PIECES {int(steps <= 1)}\n"
                f"#define DITHER {mode}\n#define PACK {pack}\n"
                f"#define VEC {vec}\n#define UVEC {uvec}\n#define NEAR_BIT {NEAR_BIT}u\n"
                f"#define SRC(c) {pick.format('src')}\n#define U(c) {pick.format('u')}\n"
                f"#define OUT(c) {pick.format('out_v')}\n"
            )
            fs = DISPLAY_FS.replace("#version 430\n", "#version 430\n" + defines, 1)
            prog = self.ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=fs)
            self._programs[key] = (prog, self.ctx.vertex_array(prog, []))
        return self._programs[key]

    def _target(self, w: int, h: int, pack: int) -> tuple[moderngl.Texture, moderngl.Framebuffer]:
        # Kept per size: on Mesa, creating a framebuffer after releasing another raises
        # GL_INVALID_OPERATION inside moderngl's rebinding (as renderer.gl.frame's targets).
        if (w, h, pack) not in self._targets:
            drive = self.ctx.texture((w // pack, h), pack, dtype="u2")
            self._targets[(w, h, pack)] = (drive, self.ctx.framebuffer([drive]))
        return self._targets[(w, h, pack)]

    def upload(self, radiance: NDArray[np.float32]) -> moderngl.Texture:
        """A host radiance frame (h, w) float32 into this pass's source texture: the same
        bytes as a (w/pack, h) texture of ``pack`` channels (:meth:`pack_for`)."""
        arr = np.ascontiguousarray(radiance, dtype=np.float32)
        h, w = arr.shape
        pack = self.pack_for(w)
        return self._texture("src", (w // pack, h), pack, "f4", arr)

    def render(
        self,
        src: moderngl.Texture,
        gain: float,
        max_drive: int,
        dither: str = "none",
        u: NDArray[np.floating] | None = None,
    ) -> moderngl.Framebuffer:
        """Map ``src`` (radiance, float32: R32F, or what :meth:`upload` packed) to drive
        levels; returns the drive framebuffer (read it with :meth:`read`).

        ``u``: the frame's dither, (h, w) float32 in [0, 1) for ``temporal``, float64 in
        [−½, ½) for ``spatial`` (uploaded once per pattern); None without dither.
        """
        if self._table is None:
            raise RuntimeError("DisplayPass.render needs a drive table (set_table) first")
        if dither not in DITHER_MODES:
            raise ValueError(f"dither must be one of {DITHER_MODES}, got {dither!r}")
        mode = DITHER_MODES.index(dither)
        if self.prewarp is not None:
            src = self.prewarp(src)
        pack = src.components
        w, h = src.width * pack, src.height
        if pack not in _VECTORS or (pack > 1 and self.marker is not None):
            raise ValueError(
                f"the source texture has {pack} channels: 1 (R32F), or 2/4 as upload packs "
                "them (with no marker hook)"
            )
        if mode and (u is None or u.shape != (h, w)):
            raise ValueError(
                f"{dither} dither needs a ({h}, {w}) pattern, got {None if u is None else u.shape}"
            )
        self.last_source = src
        _, fbo = self._target(w, h, pack)
        prog, vao = self._program(mode, pack)
        if self._table_key[3] <= 1:
            units = {"u_src": src, "u_piece": self._bound["piece"]}
        else:
            units = {"u_src": src, "u_tab": self._bound["tab"], "u_bucket": self._bound["bucket"]}
        size = (w // pack, h)
        if mode == 1:
            assert u is not None
            units["u_u"] = self._texture(
                "u", size, pack, "f4", np.ascontiguousarray(u, dtype=np.float32)
            )
        elif mode == 2:
            assert u is not None
            ud = self._bound.get("ud")
            held = self._spatial
            if held is None or held[0] is not u or held[1] != pack or ud is None:
                self._texture("ud", size, pack, "f4", np.ascontiguousarray(u, dtype=np.float32))
                self._spatial = (u, pack)
            units["u_ud"] = self._bound["ud"]
        for unit, (name, tex) in enumerate(units.items()):
            tex.use(unit)
            if name in prog:  # a variant may have compiled a table out
                prog[name].value = unit
        values = {
            **self._uniforms,
            "u_gain_f": float(np.float32(gain)),
            "u_eps": self._eps,
            "u_max_drive": float(max_drive),
        }
        for name, value in values.items():
            if name in prog:
                prog[name].value = value
        fbo.use()
        self.ctx.viewport = (0, 0, w // pack, h)
        vao.render(moderngl.TRIANGLES, vertices=3)
        if self.marker is not None:
            self.marker(fbo)
        return fbo

    def read_source(self) -> NDArray[np.float32]:
        """The frame the last render mapped (after the pre-warp), read back (h, w)."""
        if self.last_source is None:
            raise RuntimeError("DisplayPass.read_source before any render")
        src = self.last_source
        w = src.width * src.components
        return np.frombuffer(src.read(), dtype=np.float32).reshape(src.height, w)

    def read(
        self, fbo: moderngl.Framebuffer, out: NDArray[np.uint16] | None = None
    ) -> NDArray[np.uint16]:
        """The drive levels read back once, (h, w) uint16, row y = image row y."""
        tex = fbo.color_attachments[0]
        pack = tex.components
        w, h = tex.width * pack, tex.height
        if out is None:
            out = np.empty((h, w), np.uint16)
        fbo.read_into(out, components=pack, dtype="u2")
        return out

    def release(self) -> None:
        # vertex arrays before their programs, framebuffers before their textures
        owned = [obj for pair in self._programs.values() for obj in reversed(pair)]
        owned += [obj for pair in self._targets.values() for obj in reversed(pair)]
        for obj in [*owned, *self._textures.values()]:
            obj.release()
        for table in (self._programs, self._targets, self._textures, self._bound):
            table.clear()
        self._table = self._spatial = None
