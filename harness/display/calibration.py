"""Display calibration: the measured drive → radiance curve, its inverse, and its file.

The procedure the camera under test runs on the bench (and the simulated camera in SIL):
show uniform frames at known drive levels, measure the mean signal of each with the camera
(dark-subtracted, divided by the exposure and the camera's responsivity, i.e. radiance),
and keep the table. The inverse (radiance → fractional drive) is the piecewise-linear
interpolation of that table, which is exact at the measured levels and needs the curve to
be strictly increasing — a non-monotonic measurement is refused, never smoothed silently.

File format: JSON ``{"format": "comet-hil display calibration", "version": 1,
"bit_depth": n, "drive_levels": [...], "radiance_W_m2_sr_nm": [...]}``.

Assumptions and limitations: a grey response, the same for every pixel; the measurement
noise is below a drive step (average enough frames when measuring).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from harness.display.model import DisplayError, DisplayModel

__all__ = [
    "DisplayCalibration",
    "fit_calibration",
    "load_calibration",
    "nominal_calibration",
    "save_calibration",
]

_FORMAT = "comet-hil display calibration"


@dataclass(frozen=True, slots=True)
class DisplayCalibration:
    """Measured radiance [W m⁻² sr⁻¹ nm⁻¹] at each drive level (both strictly increasing)."""

    bit_depth: int
    drive_levels: tuple[int, ...]
    radiance: tuple[float, ...]

    def __post_init__(self) -> None:
        d = np.asarray(self.drive_levels)
        r = np.asarray(self.radiance, dtype=np.float64)
        if d.size < 2 or d.size != r.size:
            raise DisplayError(
                f"a calibration needs >= 2 drive levels and one radiance each; got {d.size} "
                f"levels and {r.size} radiances"
            )
        if np.any(np.diff(d) <= 0):
            raise DisplayError(f"calibration drive levels must increase; got {list(d)}")
        bad = np.flatnonzero(np.diff(r) <= 0)
        if bad.size:
            i = int(bad[0])
            raise DisplayError(
                "a display calibration must be strictly increasing (monotonic); radiance "
                f"{r[i]:.6g} at drive {d[i]} is followed by {r[i + 1]:.6g} at drive {d[i + 1]}"
            )
        if d[0] < 0 or d[-1] > 2**self.bit_depth - 1:
            raise DisplayError(
                f"drive levels must lie in 0..{2**self.bit_depth - 1}; got {d[0]}..{d[-1]}"
            )

    def drive_for(self, radiance: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fractional drive level that emits ``radiance`` (clipped to the measured range)."""
        return np.interp(
            radiance, np.asarray(self.radiance), np.asarray(self.drive_levels, dtype=np.float64)
        )


def fit_calibration(
    measure_radiance: Callable[[int], float], bit_depth: int, levels: Sequence[int] | None = None
) -> DisplayCalibration:
    """Run the show-and-measure procedure: ``measure_radiance(d)`` shows drive ``d`` and
    returns the measured radiance. Default levels: all of them for 8 bits, 257 evenly
    spaced otherwise."""
    top = 2**bit_depth - 1
    if levels is None:
        levels = range(top + 1) if bit_depth <= 8 else np.unique(np.linspace(0, top, 257).round())
    lv = tuple(int(v) for v in levels)
    return DisplayCalibration(bit_depth, lv, tuple(float(measure_radiance(v)) for v in lv))


def nominal_calibration(model: DisplayModel) -> DisplayCalibration:
    """The calibration of a display that behaves as its model says (the configured case)."""
    levels = np.arange(model.max_drive + 1)
    radiance = model.emitted_radiance(levels)
    return DisplayCalibration(
        model.bit_depth, tuple(int(v) for v in levels), tuple(radiance.tolist())
    )


def save_calibration(cal: DisplayCalibration, path: str | Path) -> None:
    doc = {
        "format": _FORMAT,
        "version": 1,
        "bit_depth": cal.bit_depth,
        "drive_levels": list(cal.drive_levels),
        "radiance_W_m2_sr_nm": list(cal.radiance),
    }
    Path(path).write_text(json.dumps(doc, indent=1))


def load_calibration(path: str | Path) -> DisplayCalibration:
    """Read and validate a calibration file (monotonic, known format and version)."""
    doc = json.loads(Path(path).read_text())
    if doc.get("format") != _FORMAT or doc.get("version") != 1:
        raise DisplayError(
            f"{path}: expected format {_FORMAT!r} version 1; got {doc.get('format')!r} "
            f"version {doc.get('version')!r}"
        )
    try:
        return DisplayCalibration(
            int(doc["bit_depth"]),
            tuple(int(v) for v in doc["drive_levels"]),
            tuple(float(v) for v in doc["radiance_W_m2_sr_nm"]),
        )
    except DisplayError as err:
        raise DisplayError(f"{path}: {err}") from err
    except KeyError as err:
        raise DisplayError(f"{path}: missing key {err.args[0]!r}") from err
