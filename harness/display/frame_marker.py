"""The frame marker: the frame id coded in a corner patch of the displayed image, read back
from the camera's image, which ties an exposure to the displayed frame it saw.

A lab measures its display chain's latency with a photodiode on the panel or with a frame
marker in the picture; the marker also shows *which* frame an exposure caught, so a
frame that is late, dropped or shown twice by the panel is seen by the camera under test
itself. The patch is stamped on the drive levels after every other display step (pre-warp,
drive-level mapping, dither), so nothing changes its levels on the way to the panel.

Code (8 × 8 cells of ``cell_px`` display pixels, in one corner, ``margin_px`` from the edges)::

    G G G G G G G G      G  guard ring: drive 0 (the dark sky the corner shows anyway), so
    G B . . . . D G         the scene's light and the camera's blur stay out of the code
    G . . . . . . G      B  reference cells, always bright (drive ``bright_level``)
    G . . d a t a G      D  reference cells, always dark (drive 0)
    G . . . . . . G      .  32 data cells: the frame id mod 2¹⁶ (16 bits, most significant
    G . . . . . . G         first) then its CRC-16/CCITT (poly 0x1021, init 0xFFFF, the
    G D . . . . B G         protocol's CRC), row by row; bright = 1
    G G G G G G G G

Reading: each cell is the median of its inner pixels (a hot pixel or a noise spike does not
flip it); the threshold is half-way between the bright and dark references, so the panel's
gamma, the auto-gain and the camera's exposure and gain only scale the code; a reading is
accepted only when the references stand ``min_contrast_sigma`` noise σ apart (σ: the MAD
of the cells' inner pixels about their cell's value), every data cell lies clearly on one
side of the threshold (``min_margin`` of the contrast), and the CRC matches: a blank, noisy
or half-covered patch reads as nothing (a wrong reading needs 16 bits of CRC to agree:
2⁻¹⁶ for a random pattern that passes the other tests). A small misalignment of the camera
on the display (collimator, distortion in the corner) is searched for: ±``search_px`` px.

>>> import numpy as np
>>> lay = MarkerLayout.for_image(256, 256)
>>> drive = stamp(np.zeros((256, 256), np.uint16), 1234, lay, bright_level=512)
>>> read_marker(drive.astype(float), lay).frame_id16
1234
>>> read_marker(np.zeros((256, 256)), lay) is None
True

Assumptions and limitations: the display and camera grids are (nearly) the same in the
corner (one display pixel per camera pixel, as the harness's stimulator is built, up to
``search_px`` of shift); the id wraps every 65 536 frames (18 min at 60 Hz), unwrapped
against the frame the harness expects (:func:`unwrap_frame_id`); the patch hides the
scene's content under it (8·``cell_px`` square pixels of sky in a corner: 1.6 % of a 256²,
0.4 % of a 1024² frame), and its light must be kept from the DPU's processing (the
simulated DPU blanks the window, ``dpu_interfaces.sim.pipeline``; a bench DPU gets an
exclusion window).
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CODE_CELLS",
    "MarkerLayout",
    "MarkerReading",
    "PATCH_CELLS",
    "code_bits",
    "crc16",
    "read_marker",
    "stamp",
    "unwrap_frame_id",
]

CODE_CELLS = 6  # the code's side, in cells (4 references + 32 data cells)
PATCH_CELLS = CODE_CELLS + 2  # with the guard ring
ID_BITS = 16
CRC_BITS = 16
_ID_MASK = (1 << ID_BITS) - 1
_CRC_INIT = 0xFFFF  # CRC-16/CCITT-FALSE, the wire protocol's trailer (DESIGN.md §6)
_BRIGHT_REFS = ((0, 0), (CODE_CELLS - 1, CODE_CELLS - 1))
_DARK_REFS = ((0, CODE_CELLS - 1), (CODE_CELLS - 1, 0))
_REFS = frozenset(_BRIGHT_REFS + _DARK_REFS)
_DATA_CELLS = tuple(
    (r, c) for r in range(CODE_CELLS) for c in range(CODE_CELLS) if (r, c) not in _REFS
)
_MIN_CELL_PX = 3  # a cell of 3 px keeps its centre pixel through a PSF of σ ≈ 0.8 px
_DEFAULT_CELL_PX = 4  # ... and 4 px its inner 2 × 2 through σ ≈ 1.2 px (tests)
_MAD_TO_SIGMA = 1.4826  # σ of a normal distribution per median absolute deviation
_CELLS_PER_IMAGE_SIDE = 128  # cell = image side / 128: an 8-cell patch is 1/16 of the side

Corner = Literal["top_left", "top_right", "bottom_left", "bottom_right"]


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as the DPU protocol's trailer.

    >>> hex(crc16(b"123456789"))  # the catalogued check value (Williams, CRC RevEng)
    '0x29b1'
    """
    return binascii.crc_hqx(data, _CRC_INIT)


def code_bits(frame_id: int) -> NDArray[np.bool_]:
    """The 32 data bits of a frame id: id mod 2¹⁶ then its CRC-16, most significant first."""
    fid = int(frame_id) & _ID_MASK
    word = (fid << CRC_BITS) | crc16(fid.to_bytes(2, "big"))
    n = ID_BITS + CRC_BITS
    return np.array([(word >> (n - 1 - i)) & 1 for i in range(n)], dtype=bool)


@dataclass(frozen=True, slots=True)
class MarkerLayout:
    """Where the patch sits on a ``height_px`` × ``width_px`` display and how big it is."""

    height_px: int
    width_px: int
    cell_px: int = _MIN_CELL_PX  # [display px] side of one cell
    corner: Corner = "bottom_right"
    margin_px: int = 0  # [display px] from the image edges

    def __post_init__(self) -> None:
        if self.cell_px < _MIN_CELL_PX:
            raise ValueError(f"a marker cell must be >= {_MIN_CELL_PX} px; got {self.cell_px}")
        if self.margin_px < 0:
            raise ValueError(f"the marker margin must be >= 0 px; got {self.margin_px}")
        side = self.side_px + self.margin_px
        if side > self.height_px or side > self.width_px:
            raise ValueError(
                f"a {self.side_px} px marker {self.margin_px} px from the edge does not fit a "
                f"{self.height_px} x {self.width_px} image"
            )

    @classmethod
    def for_image(cls, height_px: int, width_px: int, corner: Corner = "bottom_right"):
        """The default layout: cells of 1/128 of the image's shorter side, at least 4 px (a
        camera PSF of σ 1.2 px), so the patch is 32×32 px up to 512² and 1/16 of the side
        beyond (64×64 px of a 1024²)."""
        cell = max(_DEFAULT_CELL_PX, round(min(height_px, width_px) / _CELLS_PER_IMAGE_SIDE))
        return cls(height_px, width_px, cell, corner, 0)

    @property
    def side_px(self) -> int:
        """[px] the patch's side, guard ring included."""
        return PATCH_CELLS * self.cell_px

    @property
    def origin_px(self) -> tuple[int, int]:
        """(row, column) of the patch's top-left pixel."""
        s, m = self.side_px, self.margin_px
        row = m if self.corner.startswith("top") else self.height_px - m - s
        col = m if self.corner.endswith("left") else self.width_px - m - s
        return row, col

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(x0, y0, width, height) of the patch in pixels: the window a DPU must ignore."""
        row, col = self.origin_px
        return col, row, self.side_px, self.side_px


@dataclass(frozen=True, slots=True)
class MarkerReading:
    """A marker read from a camera image."""

    frame_id16: int  # the frame id mod 2¹⁶
    contrast: float  # bright − dark reference [image units]
    contrast_sigma: float  # the contrast in noise σ
    offset_px: tuple[int, int]  # (rows, columns) the patch was found shifted by


def stamp(
    drive: NDArray[np.integer], frame_id: int, layout: MarkerLayout, bright_level: int
) -> NDArray[np.integer]:
    """A copy of the drive frame with frame ``frame_id``'s marker in its corner."""
    d = np.asarray(drive)
    if d.shape != (layout.height_px, layout.width_px):
        raise ValueError(
            f"the marker layout is for a {layout.height_px} x {layout.width_px} frame; got "
            f"shape {d.shape}"
        )
    out = d.copy()
    c = layout.cell_px
    row, col = layout.origin_px
    out[row : row + layout.side_px, col : col + layout.side_px] = 0
    bright = {(r, k): True for r, k in _BRIGHT_REFS}
    bright.update(zip(_DATA_CELLS, code_bits(frame_id).tolist(), strict=True))
    for (r, k), on in bright.items():
        if on:
            y, x = row + (r + 1) * c, col + (k + 1) * c
            out[y : y + c, x : x + c] = bright_level
    return out


def _cell_values(code: NDArray[np.floating], cell_px: int) -> tuple[NDArray[np.float64], float]:
    """(6, 6) medians of each cell's inner pixels — a rim of max(1, cell/4) px is left out,
    where the camera's blur mixes in the neighbouring cells (a 3 px cell: its centre) — and
    the pixel noise σ: the MAD of the inner pixels about their cell's median (0 when a cell
    has one inner pixel). The guard ring is no place to measure noise: a bright (saturated)
    scene next to the patch bleeds into its outer pixels, the code into its inner ones."""
    c = cell_px
    rim = max(1, c // 4)
    blocks = code.reshape(CODE_CELLS, c, CODE_CELLS, c)[:, rim : c - rim, :, rim : c - rim]
    inner = blocks.transpose(0, 2, 1, 3).reshape(CODE_CELLS, CODE_CELLS, -1)
    med = np.median(inner, axis=2)
    sigma = float(_MAD_TO_SIGMA * np.median(np.abs(inner - med[..., None])))
    return med, sigma


def read_marker(
    image: NDArray[np.number],
    layout: MarkerLayout,
    search_px: int | None = None,
    min_contrast_sigma: float = 8.0,
    min_margin: float = 0.2,
) -> MarkerReading | None:
    """The marker in a camera image (same grid as the display), or None if there is none.

    ``search_px`` (default: half a cell, so that a whole-cell shift is never tried) is how
    far the patch may have moved; shifts are tried nearest first (rings of growing
    Chebyshev radius), and of the first ring that reads, the shift whose worst data cell
    lies furthest from the threshold is taken (a cell's inner pixels read alike over a
    shift of a pixel or two, so the shift is found to about a pixel)."""
    img = np.asarray(image)  # converted cell by cell: a 1024² frame is not copied
    c, side = layout.cell_px, layout.side_px
    s = c // 2 if search_px is None else int(search_px)
    row0, col0 = layout.origin_px
    for ring in range(s + 1):  # the nearest shifts first: the unshifted patch costs one read
        found: list[tuple[float, MarkerReading]] = []
        for dy in range(-ring, ring + 1):
            for dx in range(-ring, ring + 1):
                r, k = row0 + dy, col0 + dx
                if max(abs(dy), abs(dx)) != ring or r < 0 or k < 0:
                    continue
                if r + side > img.shape[0] or k + side > img.shape[1]:
                    continue
                patch = img[r : r + side, k : k + side].astype(np.float64)
                got = _read_at(patch, c, min_contrast_sigma, min_margin)
                if got is not None:
                    gap, fid, contrast, n_sigma = got
                    found.append((gap, MarkerReading(fid, contrast, n_sigma, (dy, dx))))
        if found:
            return max(found, key=lambda f: f[0])[1]
    return None


def _read_at(
    patch: NDArray[np.float64], c: int, min_contrast_sigma: float, min_margin: float
) -> tuple[float, int, float, float] | None:
    """(gap, frame id mod 2¹⁶, contrast, contrast in σ) of the patch read at one shift — the
    gap is the worst data cell's distance from the threshold, in image units —, or
    None if its references, its cells or its CRC do not pass."""
    v, sigma = _cell_values(patch[c:-c, c:-c], c)
    bright = float(np.median([v[i] for i in _BRIGHT_REFS]))
    dark = float(np.median([v[i] for i in _DARK_REFS]))
    contrast = bright - dark
    if contrast <= 0:
        return None
    n_sigma = contrast / sigma if sigma > 0 else float("inf")
    if n_sigma < min_contrast_sigma:
        return None
    data = np.array([v[i] for i in _DATA_CELLS])
    mid = 0.5 * (bright + dark)
    gap = float(np.min(np.abs(data - mid)))  # [image units] the worst cell's distance
    if gap < min_margin * contrast:
        return None
    word = int("".join("1" if b else "0" for b in data > mid), 2)
    fid, crc = word >> CRC_BITS, word & 0xFFFF
    if crc16(fid.to_bytes(2, "big")) != crc:
        return None
    return gap, fid, contrast, n_sigma


def unwrap_frame_id(frame_id16: int, expected: int) -> int:
    """The full frame id nearest ``expected`` whose low 16 bits are ``frame_id16``.

    >>> unwrap_frame_id(3, 65_538), unwrap_frame_id(65_535, 65_537)
    (65539, 65535)
    """
    base = expected - (expected & _ID_MASK)
    cands = [base + frame_id16 + d for d in (-(1 << ID_BITS), 0, 1 << ID_BITS)]
    return min(cands, key=lambda f: abs(f - expected))
