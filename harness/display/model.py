"""The stimulator's OLED micro-display behind its collimator: geometry and photometric response.

Geometry: display pixel (u, v) sits at field angle atan((u − c_u)·p / f_coll) (a collimator
of focal length f_coll images the panel at infinity; pixel centres at integers as in OpenCV).
Response: drive level d of a ``bit_depth``-bit panel emits, as seen through the collimator in
the camera's band,

    L(d) = L_black + (L_max − L_black) · g(d / d_max)

with g the power law x^γ (the sRGB-like default) or a measured LUT (linear interpolation in
drive, g monotonic from 0 to 1).

Assumptions and limitations: a grey (monochrome) response, the same for every pixel (no
mura / non-uniformity map); the collimator is distortion-free; luminance does not depend on
the picture content (no OLED power limiting).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["DisplayError", "DisplayModel"]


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
