"""Tests of the ROI type."""

import numpy as np
import pytest

from dpu_interfaces.sim.roi import Roi, RoiError


def test_roi_outside_sensor_is_a_clear_error() -> None:
    """Validation Test Description: an ROI reaching past the sensor edge, or with no pixels,
    must raise RoiError quoting the ROI and the sensor size."""
    with pytest.raises(RoiError, match=r"x0=1000, y0=0, 64 x 64 px lies outside the 1024 x 1024"):
        Roi(1000, 0, 64, 64).check_inside(1024, 1024)
    with pytest.raises(RoiError, match="positive size"):
        Roi(0, 0, 0, 10)
    with pytest.raises(RoiError, match="cannot fit"):
        Roi.centred(5, 5, 2048, 10, 1024, 1024)


def test_roi_centred_and_crop_against_slicing() -> None:
    """Validation Test Description: a centred ROI near a corner must be shifted onto the
    sensor and its crop must equal the numpy slice of the same bounds exactly."""
    roi = Roi.centred(3.0, 1020.0, 64, 32, 1024, 1024)
    assert (roi.x0, roi.y0) == (0, 1024 - 32)
    img = np.arange(1024 * 1024).reshape(1024, 1024)
    np.testing.assert_array_equal(roi.crop(img), img[992:1024, 0:64])
