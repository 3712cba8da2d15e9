"""The stimulator's OLED micro-display behind its collimator: geometry and photometric response.

Geometry: display pixel (u, v) sits at field angle atan((u − c_u)·p / f_coll) (a collimator
of focal length f_coll images the panel at infinity; pixel centres at integers as in OpenCV).
Response: drive level d of a ``bit_depth``-bit panel emits, as seen through the collimator in
the camera's band,

    L(d) = L_black + (L_max − L_black) · g(d / d_max)

with g the power law x^γ (the sRGB-like default) or a measured LUT (linear interpolation in
drive, g monotonic from 0 to 1).

Geometric errors (SIL; identity by default): the collimator's Brown–Conrady distortion
(``distortion``, OpenCV's (k1, k2, p1, p2, k3)), a small rotation of the display/collimator
frame with respect to the camera (``rotation_arcsec``, a rotation vector), and a panel offset
(``offset_px``) and scale (``scale``: a focal-length or pitch error) — the model of
:mod:`harness.display.geometry`, which the virtual display applies and
``comet-hil calibrate-display`` measures.

Assumptions and limitations: a grey (monochrome) response, the same for every pixel (no
mura / non-uniformity map); luminance does not depend on the picture content (no OLED power
limiting).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from harness.display.geometry import CollimatorGeometry

__all__ = ["DisplayError", "DisplayModel"]

_RAD_PER_ARCSEC = np.pi / (180 * 3600)


class DisplayError(ValueError):
    """A display configuration, calibration or frame the display cannot take."""


@dataclass(frozen=True, slots=True)
class DisplayModel:
    width_px: int = 1024
    height_px: int = 1024
    pixel_pitch_um: float = 6.3  # [µm] OLED micro-display pitch
    collimator_focal_mm: float = 73.9  # [mm] ≈ one NAVCAM pixel (17.6″) per display pixel
    max_radiance: float = 1.0  # [W m⁻² sr⁻¹ nm⁻¹] at full drive, through the collimator
    black_radiance: float = 1e-5  # [W m⁻² sr⁻¹ nm⁻¹] at drive 0
    gamma: float = 2.2
    lut: tuple[float, ...] | None = None  # g(d) for every drive level 0..d_max, measured
    bit_depth: Literal[8, 10, 12] = 8
    dither: Literal["none", "temporal", "spatial"] = "none"
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    rotation_arcsec: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [″] C → display frame
    offset_px: tuple[float, float] = (0.0, 0.0)  # [display px] collimator axis off centre
    scale: float = 1.0  # [-] display px per nominal display px (focal / pitch error)

    def __post_init__(self) -> None:
        if self.bit_depth not in (8, 10, 12):
            raise DisplayError(f"bit_depth must be 8, 10 or 12; got {self.bit_depth}")
        if not 0 <= self.black_radiance < self.max_radiance:
            raise DisplayError(
                "the display expected 0 <= black_radiance < max_radiance; got "
                f"{self.black_radiance} and {self.max_radiance}"
            )
        if self.lut is not None:
            lut = np.asarray(self.lut)
            if lut.size != self.max_drive + 1 or np.any(np.diff(lut) < 0):
                raise DisplayError(
                    f"a display LUT must hold {self.max_drive + 1} non-decreasing values; got "
                    f"{lut.size} values, first decrease at index "
                    f"{int(np.argmax(np.diff(lut) < 0)) if lut.size > 1 else 0}"
                )

    @property
    def ideal_geometry(self) -> bool:
        """No injected distortion or misalignment: the nominal collimator."""
        return (
            not any(self.distortion)
            and not any(self.rotation_arcsec)
            and not any(self.offset_px)
            and self.scale == 1.0
        )

    @property
    def geometry(self) -> CollimatorGeometry:
        """The collimator's field direction → display pixel map (harness.display.geometry)."""
        from harness.display.geometry import CollimatorGeometry

        return CollimatorGeometry(
            focal_px=self.scale / self.ifov_rad,
            cu_px=(self.width_px - 1) / 2 + self.offset_px[0],
            cv_px=(self.height_px - 1) / 2 + self.offset_px[1],
            rotvec_rad=tuple(float(a) * _RAD_PER_ARCSEC for a in self.rotation_arcsec),
            distortion=tuple(float(k) for k in self.distortion),
        )

    @property
    def max_drive(self) -> int:
        return 2**self.bit_depth - 1

    @property
    def ifov_rad(self) -> float:
        """Field angle of one display pixel at the centre [rad]."""
        return self.pixel_pitch_um * 1e-3 / self.collimator_focal_mm

    def field_angles_rad(
        self, u_px: NDArray[np.float64], v_px: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Field angles (x right, y down) of display pixel positions [rad]."""
        if not self.ideal_geometry:
            from harness.display.geometry import field_directions

            x, y = field_directions(self.geometry, u_px, v_px)
            return np.arctan(x), np.arctan(y)
        cu, cv = (self.width_px - 1) / 2, (self.height_px - 1) / 2
        f_um = self.collimator_focal_mm * 1e3
        return (
            np.arctan((np.asarray(u_px) - cu) * self.pixel_pitch_um / f_um),
            np.arctan((np.asarray(v_px) - cv) * self.pixel_pitch_um / f_um),
        )

    def emitted_radiance(self, drive: NDArray[np.integer]) -> NDArray[np.float64]:
        """Radiance the panel emits for integer drive levels [W m⁻² sr⁻¹ nm⁻¹]."""
        d = np.asarray(drive)
        if d.dtype.kind not in "ui" or (d.size and (d.min() < 0 or d.max() > self.max_drive)):
            raise DisplayError(
                f"drive levels must be integers in 0..{self.max_drive}; got dtype {d.dtype}, "
                f"range {d.min() if d.size else None}..{d.max() if d.size else None}"
            )
        if self.lut is not None:
            g = np.asarray(self.lut, dtype=np.float64)[d]
        else:
            g = (d.astype(np.float64) / self.max_drive) ** self.gamma
        return self.black_radiance + (self.max_radiance - self.black_radiance) * g
