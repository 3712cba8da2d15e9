"""The image chain of one tick: scene → radiance (renderer) → smear → display → camera's light.

On the bench the camera is static behind the collimator, so the attitude motion during the
exposure has to be drawn into the displayed frame: the harness smears the rendered
radiance over the exposure the DPU's shutter last commanded, maps it to the OLED's drive
levels through the display calibration (quantisation and dither included), and resamples
what the panel emits onto the camera's pixel grid (the virtual display). With ``auto_gain``
each frame is scaled to fill the panel, and the light is divided by the same gain before
the camera sees it — the bench's brightness control, which keeps the radiometry and
leaves the display's quantisation.

With the frame marker on (``display.frame_marker``, harness.orchestrator.marker_probe) the
frame id is stamped on the drive levels after every other display step, the display runs
even where the effect planner would skip it, and the instant the sink showed the frame is
noted. With ``display.sink: window`` the drive frame is also shown full-screen on X monitor
0 (harness.display.window_sink) and the camera sees what the screen holds (its read-back).

Several cameras: each has its own chain (display, calibration, dither seed); they may share
one GL renderer (one context, one framebuffer per image size). The chain draws the stars of
the catalogue it is given (the scenario's rendered catalogue), else the scene's own.

With a geometric calibration (``display.geometry_calibration``) every smeared frame is
pre-warped onto the display (harness.display.geometry_calibration) before its drive levels,
so that the collimator's distortion and misalignment put it back at the true field angles.

With the GL renderer the drive-level mapping runs as a GL pass in the renderer's context
(:mod:`renderer.gl.display_pass`): the same levels as the CPU driver, bit for bit, read
back once as uint16. On software GL (Mesa llvmpipe) it now costs about what the CPU driver
does (the pass maps four pixels a fragment; benchmarks/closed_loop.py --display-ab), so
``gpu_display=None`` takes it everywhere; ``False`` keeps the CPU driver. (The choice used
to be made on the context's renderer string, read outside the context, where it is empty.)
With an ideal display geometry the light the camera receives is one table look-up per pixel
(the emitted radiance of each level over the gain, in float32); otherwise the sink
resamples it.

Assumptions and limitations: the display has the camera's pixel grid and pixel scale (one
display pixel per camera pixel through the collimator, up to the injected geometry); the
scene's distortion-free image is displayed and the simulated camera adds its own distortion.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.display.calibration import nominal_calibration
from harness.display.driver import DisplayDriver
from harness.display.geometry_calibration import GeometryCalibration, Prewarp
from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink
from harness.effects.budget import read_noise_radiance
from harness.orchestrator.marker_probe import FrameMarkerProbe
from harness.scenario import DisplaySettings
from renderer.scene import CameraIntrinsics, Scene
from renderer.stars import StarCatalogue
from renderer.tail import TailCache

__all__ = ["ChainOutput", "ImageChain", "display_for_camera"]


@dataclass(frozen=True, slots=True)
class ChainOutput:
    """What one tick's chain produced (``shown`` is what the camera receives)."""

    radiance: NDArray[np.float64]  # rendered truth [W m⁻² sr⁻¹ nm⁻¹]
    shown: NDArray[np.float32]  # displayed light on the camera grid, gain removed
    display_gain: float
    clipped_fraction: float
    render_ms: float
    display_ms: float  # smear, display mapping, marker and sink, up to the sink's show


def display_for_camera(settings: DisplaySettings, cam: CameraIntrinsics) -> DisplayModel:
    """An OLED model with the camera's grid, one display pixel per camera pixel (and the
    injected collimator geometry, SIL)."""
    pitch_um = 6.3
    coll = settings.collimator
    model = DisplayModel(
        width_px=cam.width_px,
        height_px=cam.height_px,
        pixel_pitch_um=pitch_um,
        collimator_focal_mm=pitch_um * 1e-3 / cam.ifov_rad,
        max_radiance=settings.max_radiance,
        black_radiance=settings.black_radiance,
        gamma=settings.gamma,
        bit_depth=settings.bit_depth,
        dither=settings.dither,
        distortion=tuple(float(k) for k in coll.distortion),  # type: ignore[arg-type]
        rotation_arcsec=tuple(float(a) for a in coll.rotation_arcsec),  # type: ignore[arg-type]
        offset_px=tuple(float(o) for o in coll.offset_px),  # type: ignore[arg-type]
        scale=float(coll.scale),
    )
    if any(coll.distortion):
        corner_tan = float(np.hypot(cam.width_px, cam.height_px)) / 2 * cam.ifov_rad
        try:
            model.geometry.check_monotonic(corner_tan)
        except DisplayError as err:
            raise DisplayError(f"display.collimator.distortion: {err}") from err
    return model


class ImageChain:
    """Renderer + smear + display for one camera, seeded."""

    def __init__(
        self,
        camera: CameraIntrinsics,
        settings: DisplaySettings,
        backend: str = "gl",
        seed: int | np.random.Generator = 0,
        catalogue: StarCatalogue | None = None,
        gl_renderer: object | None = None,
        camera_model: CameraModel | None = None,
        geometry: GeometryCalibration | None = None,
        gpu_display: bool | None = None,
        marker: FrameMarkerProbe | None = None,
    ) -> None:
        """``gl_renderer``: a shared ``renderer.gl.frame.GLRenderer`` (its owner releases it);
        ``geometry``: the display's geometric calibration, to pre-warp every frame with;
        ``gpu_display``: map drive levels on the GPU (GL backend only; None: yes; the levels
        are the same either way);
        ``marker``: the camera's frame-marker probe (closed with the chain)."""
        self.camera = camera
        self.catalogue = catalogue
        self.settings = settings
        self.backend = backend
        self.display = display_for_camera(settings, camera)
        self.driver = DisplayDriver(self.display, nominal_calibration(self.display), seed=seed)
        self.sink = VirtualDisplaySink(self.display, camera)
        # the geometric pre-warp (render → pre-warp → drive levels → sink)
        self.prewarp = None if geometry is None else Prewarp(
            geometry, camera.K, (self.display.width_px, self.display.height_px)
        )
        self.marker = marker
        self.window = None
        if settings.sink == "window":
            from harness.display.window_sink import WindowSink

            self.window = WindowSink(self.display)
        self._camera_model = camera_model or CameraModel(intrinsics=camera)
        self._smearer = SimulatedCamera(CameraModel(intrinsics=camera), seed=0)
        self._tail_cache = TailCache()
        self._frames = 0
        self._gl = gl_renderer
        self._owns_gl = gl_renderer is None
        self._emitted = self.display.emitted_radiance(np.arange(self.display.max_drive + 1))
        self.gpu_display = gpu_display

    def _render(
        self, scene: Scene, exposure_s: float, coma_tolerance: float | None = None
    ) -> NDArray[np.float64]:
        from renderer.grains import GrainConfig

        # One tail cache for the run (the map is refreshed only when the geometry has moved
        # beyond its budget); grains drawn down to the camera's read noise, the effect
        # planner's threshold. Both backends get the same layers from the same inputs.
        grain_config = GrainConfig(
            exposure_s=exposure_s,
            noise_radiance=read_noise_radiance(self._camera_model, exposure_s),
            seed=self._frames,
        )
        if self.backend == "reference":
            from renderer.reference import render

            layers = {"tail_cache": self._tail_cache, "grain_config": grain_config,
                      "coma_tolerance": coma_tolerance}
            if self.catalogue is None or not scene.effects.is_on("stars"):
                return render(scene, **layers).radiance
            from renderer.psf import render_stars

            # the reference renderer draws the scene's own catalogue: draw ours instead
            bare = dataclasses.replace(
                scene, effects=dataclasses.replace(scene.effects, stars=False)
            )
            res = render(bare, **layers)
            image = np.array(res.radiance, dtype=np.float64)
            mask = None if res.nucleus is None else res.nucleus.mask
            render_stars(scene, image, occlusion_mask=mask, catalogue=self.catalogue)
            return image
        if self._gl is None:
            from renderer.gl.frame import GLRenderer

            self._gl = GLRenderer()
        from renderer.gl.layers import render_gl_radiance

        return render_gl_radiance(
            self._gl, scene, tail_cache=self._tail_cache, grain_config=grain_config,
            coma_tolerance=coma_tolerance, catalogue=self.catalogue,
        )

    def frame(
        self,
        scene: Scene,
        omega_CN_C_rad_s: NDArray[np.float64],
        exposure_s: float,
        smear: bool = True,
        quantise: bool = True,
        coma_tolerance: float | None = None,
        frame_id: int = 0,
    ) -> ChainOutput:
        """Render, smear over ``exposure_s`` at the body rate, display, and hand over.

        ``smear``/``quantise`` False skip the smear and the display (the effect planner's
        choice when they are below the frame's error budget); ``coma_tolerance`` is the
        adaptive coma's (``effects.coma_per_pixel`` off; the GL renderer's reduced rate);
        ``frame_id`` is what the frame marker codes."""
        if (scene.camera.width_px, scene.camera.height_px) != (
            self.camera.width_px,
            self.camera.height_px,
        ):
            scene = dataclasses.replace(scene, camera=self.camera)
        t0 = time.perf_counter()
        radiance = self._render(scene, exposure_s, coma_tolerance)
        self._frames += 1
        t1 = time.perf_counter()
        smeared = radiance.astype(np.float32)
        if smear:
            smeared = self._smearer.smear(smeared, exposure_s, omega_CN_C_rad_s)
        if self.prewarp is not None:
            smeared = self.prewarp.warp(smeared)  # on the CPU: the frame is here now
        # a pre-warped frame, or a display with an injected geometry, goes through the
        # display: its geometry is not an effect the planner may skip
        if (
            not quantise
            and self.prewarp is None
            and self.display.ideal_geometry
            and self.marker is None
            and self.window is None
        ):
            t2 = time.perf_counter()
            return ChainOutput(radiance, smeared, 1.0, 0.0, 1e3 * (t1 - t0), 1e3 * (t2 - t1))
        peak = float(np.max(smeared))
        s = self.settings
        gain = s.headroom * s.max_radiance / peak if (s.auto_gain and peak > 0) else 1.0
        self.driver.scene_gain = gain
        drive = self._drive_levels(smeared)
        if self.marker is not None:  # the last display step: stamped on the drive levels
            level = self.marker.bright_drive(
                self.driver.calibration, gain, exposure_s, self._camera_model
            )
            drive = self.marker.stamp(drive, frame_id, level)
        if self.window is not None:
            self.window.show(drive)
            drive = self.window.read_back()  # the camera sees the screen
        shown = self._shown(drive, gain)
        t2 = time.perf_counter()
        if self.marker is not None:
            self.marker.shown(frame_id, time.monotonic_ns())
        return ChainOutput(
            radiance=radiance,
            shown=shown,
            display_gain=gain,
            clipped_fraction=self.driver.clipped_fraction,
            render_ms=1e3 * (t1 - t0),
            display_ms=1e3 * (t2 - t1),
        )

    def _drive_levels(self, smeared: NDArray[np.float32]) -> NDArray[np.uint16]:
        """The display's drive levels: on the GPU with the GL renderer's context (the same
        levels as the CPU driver's), else on the CPU."""
        gl = self._gl
        if self.backend != "gl" or gl is None:
            return self.driver.drive_levels(smeared.astype(np.float64))
        if self.gpu_display is False:
            return self.driver.drive_levels(smeared.astype(np.float64))
        with gl.ctx:  # type: ignore[attr-defined]
            return self.driver.drive_levels(smeared, gpu=gl.display_pass())  # type: ignore[attr-defined]

    def _shown(self, drive: NDArray[np.uint16], gain: float) -> NDArray[np.float32]:
        """The light the camera receives, gain removed: (emitted[d] / gain) as float32."""
        m, cam = self.display, self.camera
        same_grid = (m.width_px, m.height_px) == (cam.width_px, cam.height_px)
        if not (m.ideal_geometry and same_grid and abs(m.ifov_rad / cam.ifov_rad - 1) < 1e-6):
            return (self.sink.show(drive) / gain).astype(np.float32)
        self.sink.last_drive = drive
        # the same float64 division per level as per pixel, then the same rounding
        return np.take((self._emitted / gain).astype(np.float32), drive)

    def warm_up(self, scene: Scene, exposure_s: float) -> None:
        """Render ``scene`` once and drop it (the real-time modes, before tick 0): the GL
        programs and meshes are built, and no state a frame depends on is touched (a tail
        cache of its own, the grain seed and the display's dither left as they were)."""
        if (scene.camera.width_px, scene.camera.height_px) != (
            self.camera.width_px,
            self.camera.height_px,
        ):
            scene = dataclasses.replace(scene, camera=self.camera)
        kept, self._tail_cache = self._tail_cache, TailCache()
        try:
            self._render(scene, exposure_s)
        finally:
            self._tail_cache = kept

    def use_renderer(self, gl_renderer: object) -> None:
        """Render with a shared GL renderer from now on (its owner releases it)."""
        if self._gl is not None and self._owns_gl:
            self._gl.release()
        self._gl, self._owns_gl = gl_renderer, False

    def close(self) -> None:
        if self._gl is not None and self._owns_gl:
            self._gl.release()
        self._gl = None
        if self.window is not None:
            self.window.close()
            self.window = None
        if self.marker is not None:
            self.marker.close()
