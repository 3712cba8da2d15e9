"""An open-loop frame: render → (display) → camera → comet centre of brightness.

Used by the ablation tests and by ``benchmarks/effects.py`` to run the same frame with the
planned effects and with everything on. Stages and the switches they obey:

- reference renderer (``renderer.reference.render``; or the GL one through
  ``renderer.gl.layers``, ``gl_renderer``): stars, aberration, nucleus_mesh,
  shadow, jets, tail, grains — read from ``scene.effects``;
  the grains sampled above the camera model's pixel noise at this exposure (the planner's
  threshold, :func:`harness.effects.budget.read_noise_radiance`), the tail from a
  :class:`renderer.tail.TailCache` passed in (warm across frames) or a fresh map;
- display (``display_quantisation``): the radiance goes through a virtual display whose full
  drive is the camera's saturation radiance at this exposure (the stimulator's brightness
  set so that the camera sees the scene's radiance, scene gain 1), drive levels quantised;
- camera (``dpu_interfaces.sim.camera``): ``smear`` (the rate during the exposure, else 0),
  ``psf`` and the noise sub-terms through :meth:`EffectPlan.camera_model`; the *expected*
  image [DN, float] is electrons/gain + bias without noise, ADC rounding or clipping, so
  that two runs can be compared to a fraction of a DN; with ``noise`` on the noisy frame is
  drawn too (its cost counts);
- the comet's centre of brightness: ``dpu_interfaces.sim.nso.detect_nsos`` on the expected
  image (brightest NSO).

Assumptions and limitations: open loop (the pose is given; dust impacts are not fed back
into the pointing here); the camera's hot-pixel map is seeded per pipeline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from dpu_interfaces.sim.nso import border_background, detect_nsos
from harness.display.calibration import DisplayCalibration
from harness.display.driver import DisplayDriver
from harness.display.model import DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink
from harness.effects.budget import read_noise_radiance
from renderer.grains import GrainConfig
from renderer.reference import render
from renderer.scene import Effects, Scene
from renderer.tail import TailCache

if TYPE_CHECKING:  # typing only: the GL renderer needs a context
    from renderer.gl.frame import GLRenderer

__all__ = [
    "FrameOutput",
    "centroid_shift_px",
    "display_for_exposure",
    "run_frame",
    "saturation_radiance",
]


@dataclass(frozen=True, slots=True)
class FrameOutput:
    expected_dn: NDArray[np.float64]  # (h, w) noise-free camera image [DN]
    cob_px: tuple[float, float]  # comet centre of brightness (nan if none found)
    timings_ms: dict[str, float] = field(default_factory=dict)
    # (h, w) the same through an ideal display (run_frame(ideal=True); None otherwise):
    # what the planner's bounds are on (harness.effects.models)
    ideal_dn: NDArray[np.float64] | None = None

    @property
    def total_ms(self) -> float:
        return float(sum(self.timings_ms.values()))


def saturation_radiance(model: CameraModel, exposure_s: float) -> float:
    """Radiance that fills the full well in ``exposure_s`` [W m⁻² sr⁻¹ nm⁻¹]."""
    return model.full_well_e / (model.electrons_per_radiance_s * exposure_s)


def display_for_exposure(
    model: CameraModel, exposure_s: float, bit_depth: int = 8, gamma: float = 2.2
) -> DisplayModel:
    """A virtual display of the camera's grid whose full drive saturates the camera."""
    cam = model.intrinsics
    top = saturation_radiance(model, exposure_s)
    return DisplayModel(
        width_px=cam.width_px,
        height_px=cam.height_px,
        pixel_pitch_um=cam.pixel_pitch_um,
        collimator_focal_mm=cam.focal_length_mm,
        max_radiance=top,
        black_radiance=top * 1e-6,
        gamma=gamma,
        bit_depth=bit_depth,  # type: ignore[arg-type]
    )


def _calibration(display: DisplayModel) -> DisplayCalibration:
    levels = np.arange(display.max_drive + 1)
    emitted = display.emitted_radiance(levels)
    return DisplayCalibration(display.bit_depth, tuple(int(v) for v in levels), tuple(emitted))


def run_frame(
    scene: Scene,
    camera_model: CameraModel,
    exposure_s: float,
    effects: Effects,
    omega_CN_C_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
    display: DisplayModel | None = None,
    seed: int = 0,
    tail_cache: TailCache | None = None,
    coma_tolerance: float | None = None,
    ideal: bool = False,
    gl_renderer: GLRenderer | None = None,
) -> FrameOutput:
    """Run one frame with resolved ``effects`` (every switch True/False) and the camera
    model the plan gives (:meth:`EffectPlan.camera_model`); ``coma_tolerance`` as
    :func:`renderer.reference.render` takes it (:attr:`EffectPlan.coma_tolerance_radiance`).
    ``ideal`` also computes ``ideal_dn`` (the expected image without the display's
    quantisation), outside the timings. ``gl_renderer`` (a
    :class:`renderer.gl.frame.GLRenderer`): render with it instead of the reference."""
    times: dict[str, float] = {}
    t = time.perf_counter()
    sigma = read_noise_radiance(camera_model, exposure_s)
    grains = GrainConfig(exposure_s=exposure_s, noise_radiance=sigma, seed=seed)
    cache = tail_cache if tail_cache is not None else TailCache()
    if gl_renderer is None:
        image = render(_with(scene, effects), tail_cache=cache, grain_config=grains,
                       coma_tolerance=coma_tolerance).radiance
    else:
        from renderer.gl.layers import render_gl_radiance

        image = render_gl_radiance(gl_renderer, _with(scene, effects), tail_cache=cache,
                                   grain_config=grains, coma_tolerance=coma_tolerance)
    times["render"] = (time.perf_counter() - t) * 1e3
    rendered = image
    t = time.perf_counter()
    if display is not None and effects.display_quantisation:
        driver = DisplayDriver(display, _calibration(display), seed=seed)
        image = VirtualDisplaySink(display, scene.camera).show(driver.drive_levels(image))
    times["display"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    camera = SimulatedCamera(camera_model, seed=seed)
    omega = np.asarray(omega_CN_C_rad_s if effects.smear else (0.0, 0.0, 0.0))
    expected = _expected_dn(camera, camera_model, image, exposure_s, omega)
    times["camera"] = (time.perf_counter() - t) * 1e3
    if effects.noise:
        t = time.perf_counter()
        camera.expose(image, exposure_s, omega_CN_C_rad_s=omega)
        times["noise"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    nsos, _ = detect_nsos(expected, gain_e_per_dn=camera_model.gain_e_per_dn)
    cob = (nsos[0].x_px, nsos[0].y_px) if nsos else (float("nan"), float("nan"))
    times["dpu"] = (time.perf_counter() - t) * 1e3
    ideal_dn = None
    if ideal:
        ideal_dn = (expected if image is rendered
                    else _expected_dn(camera, camera_model, rendered, exposure_s, omega))
    return FrameOutput(expected, cob, times, ideal_dn)


def _expected_dn(
    camera: SimulatedCamera,
    m: CameraModel,
    image: NDArray[np.float64],
    exposure_s: float,
    omega: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Electrons/gain + bias of the optical image, without noise, ADC rounding or clipping."""
    optical = camera.optical_image(image, exposure_s, omega).astype(np.float64)
    hot = camera.hot_pixel_mask * m.hot_pixel_dark_e_s
    mean_e = optical * (m.electrons_per_radiance_s * exposure_s)
    mean_e += (m.dark_current_e_s + hot) * exposure_s
    return mean_e / m.gain_e_per_dn + m.bias_dn


def _with(scene: Scene, effects: Effects) -> Scene:
    import dataclasses

    return dataclasses.replace(scene, effects=effects)


def centroid_shift_px(
    reference: NDArray[np.float64], other: NDArray[np.float64], k_sigma: float = 5.0
) -> float:
    """How far ``other``'s centre of brightness lies from ``reference``'s over the same
    pixels: ``reference``'s brightest component above its border background + k σ
    (the threshold of ``dpu_interfaces.sim.nso.detect_nsos``), both background-subtracted
    by ``reference``'s background.

    Why the same pixels: the DPU's threshold is a step function of each pixel, so a change
    of 0.01 DN toggles the pixels that lie within 0.01 DN of it, and on a noise-free image
    whose threshold region reaches into the faint outer coma each toggled pixel moves the
    CoB by its lever arm (~0.01 px per pixel at 100 px). That discontinuity belongs to the
    estimator (read noise toggles hundreds of them in every real frame); the budget is on
    what the image change does to the centroid, which this measures."""
    bg, sigma = border_background(reference)
    above = (reference > bg + k_sigma * sigma).astype(np.uint8)
    _, labels = cv2.connectedComponents(above, connectivity=8)
    peak = np.unravel_index(int(np.argmax(reference)), reference.shape)
    if labels[peak] == 0:
        return float("nan")
    rows, cols = np.nonzero(labels == labels[peak])

    def cob(img: NDArray[np.float64]) -> tuple[float, float]:
        w = img[rows, cols] - bg
        return float(cols @ w / w.sum()), float(rows @ w / w.sum())

    (xa, ya), (xb, yb) = cob(reference), cob(other)
    return float(np.hypot(xb - xa, yb - ya))
