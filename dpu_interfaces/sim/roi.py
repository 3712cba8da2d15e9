"""Region of interest on the sensor: a validated pixel rectangle.

Assumptions and limitations: axis-aligned, integer pixel bounds; ``x0, y0`` is the top-left
pixel (OpenCV convention: x right, y down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Roi", "RoiError"]


class RoiError(ValueError):
    """An ROI that does not fit the sensor (or has no pixels)."""


@dataclass(frozen=True, slots=True)
class Roi:
    x0: int  # [px] first column
    y0: int  # [px] first row
    width: int  # [px]
    height: int  # [px]

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise RoiError(f"an ROI needs a positive size; got {self.width} x {self.height} px")

    def check_inside(self, sensor_width_px: int, sensor_height_px: int) -> Roi:
        """This ROI, after checking it lies wholly on a sensor of the given size."""
        if (
            self.x0 < 0
            or self.y0 < 0
            or self.x0 + self.width > sensor_width_px
            or self.y0 + self.height > sensor_height_px
        ):
            raise RoiError(
                f"ROI x0={self.x0}, y0={self.y0}, {self.width} x {self.height} px lies outside "
                f"the {sensor_width_px} x {sensor_height_px} px sensor (columns 0..."
                f"{sensor_width_px - 1}, rows 0...{sensor_height_px - 1})"
            )
        return self

    @staticmethod
    def centred(
        x_px: float,
        y_px: float,
        width: int,
        height: int,
        sensor_width_px: int,
        sensor_height_px: int,
    ) -> Roi:
        """An ROI of the given size centred on (x, y), shifted to stay on the sensor."""
        if width > sensor_width_px or height > sensor_height_px:
            raise RoiError(
                f"an ROI of {width} x {height} px cannot fit a {sensor_width_px} x "
                f"{sensor_height_px} px sensor"
            )
        x0 = int(np.clip(round(x_px - width / 2), 0, sensor_width_px - width))
        y0 = int(np.clip(round(y_px - height / 2), 0, sensor_height_px - height))
        return Roi(x0, y0, width, height)

    def crop(self, image: NDArray[np.generic]) -> NDArray[np.generic]:
        """The ROI's pixels of a full-sensor image (a view)."""
        self.check_inside(image.shape[1], image.shape[0])
        return image[self.y0 : self.y0 + self.height, self.x0 : self.x0 + self.width]
