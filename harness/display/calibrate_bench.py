"""``comet-hil calibrate-display``: the geometric calibration of one camera's stimulator.

The scenario says which camera, display and collimator (its injected geometry in SIL);
the spots go through the loop's own display path (:func:`harness.orchestrator.chain.
display_for_camera`, the driver, the virtual display) to the simulated camera, whose raw
frames are centroided and fitted (:mod:`harness.display.calibrate_geometry`); the fit is
written as a display geometry file (:mod:`harness.display.geometry_calibration`) that the
scenario's ``display.geometry_calibration`` then names.

Assumptions and limitations: SIL only. On a bench the same procedure takes the HDMI window
sink and the lab camera's raw frames (a ``show_and_grab`` of its own); a DPU calibration
mode (the DPU centroids the spots and reports them) is future work (README).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.display.calibrate_geometry import (
    SpotSettings,
    calibrate_display_geometry,
    sil_show_and_grab,
)
from harness.display.geometry_calibration import GeometryCalibration, save_geometry
from harness.display.model import DisplayError

__all__ = ["calibrate_scenario_display"]


def calibrate_scenario_display(
    scenario: str | Path,
    out: str | Path,
    camera_name: str | None = None,
    spots: SpotSettings | None = None,
    seed: int = 0,
) -> GeometryCalibration:
    """Calibrate the display of ``camera_name`` (default: the first navigation camera) of
    ``scenario`` in SIL and write the file ``out``."""
    from harness.orchestrator.cameras import resolve_cameras
    from harness.orchestrator.chain import display_for_camera
    from harness.orchestrator.components import scene_for_scenario
    from harness.scenario import load_scenario

    sc = load_scenario(scenario)
    cams = resolve_cameras(sc, scene_for_scenario(sc).camera)
    names = [c.name for c in cams]
    if camera_name is None:
        cam = next(c for c in cams if c.navigates)
    elif camera_name in names:
        cam = cams[names.index(camera_name)]
    else:
        raise DisplayError(f"expected one of the scenario's cameras {names}; got {camera_name!r}")
    model = display_for_camera(cam.display, cam.intrinsics)
    camera = SimulatedCamera(
        CameraModel(intrinsics=cam.intrinsics, **dataclasses.asdict(cam.camera)), seed=seed
    )
    cal = calibrate_display_geometry(
        sil_show_and_grab(model, camera, seed=seed),
        model,
        cam.intrinsics.K,
        tuple(float(k) for k in cam.intrinsics.distortion),
        spots or SpotSettings(),
    )
    save_geometry(cal, out)
    return cal
