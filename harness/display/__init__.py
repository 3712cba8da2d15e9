"""Display: radiance → calibrated, quantised drive levels → a window (HDMI) or the sim camera."""

from harness.display.calibration import (
    DisplayCalibration,
    fit_calibration,
    load_calibration,
    save_calibration,
)
from harness.display.driver import DisplayDriver
from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink

__all__ = [
    "DisplayCalibration",
    "DisplayDriver",
    "DisplayError",
    "DisplayModel",
    "VirtualDisplaySink",
    "fit_calibration",
    "load_calibration",
    "save_calibration",
]
