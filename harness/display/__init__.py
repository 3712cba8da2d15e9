"""Display: radiance → (pre-warp) → calibrated, quantised drive levels → a window (HDMI) or the
sim camera."""

from harness.display.calibration import (
    DisplayCalibration,
    fit_calibration,
    load_calibration,
    nominal_calibration,
    save_calibration,
)
from harness.display.driver import DisplayDriver
from harness.display.geometry import CollimatorGeometry
from harness.display.geometry_calibration import (
    GeometryCalibration,
    Prewarp,
    load_geometry,
    save_geometry,
)
from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink

__all__ = [
    "CollimatorGeometry",
    "DisplayCalibration",
    "DisplayDriver",
    "DisplayError",
    "DisplayModel",
    "GeometryCalibration",
    "Prewarp",
    "VirtualDisplaySink",
    "fit_calibration",
    "load_calibration",
    "load_geometry",
    "nominal_calibration",
    "save_calibration",
    "save_geometry",
]
