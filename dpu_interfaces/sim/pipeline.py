"""The simulated camera + DPU as one frame processor: displayed radiance in, Telemetry out.

This is what sits behind the stimulator's collimator on the bench: the camera exposes the
light the display emits (the harness hands over that light, resampled to the camera's pixel
grid, through the shared-memory frame buffer) for the exposure its DPU's automatic shutter
commanded, and the DPU turns the read-out frame into a telemetry record. The same object
runs in the simulated-DPU process (``--processor dpu_interfaces.sim.pipeline:from_config``)
or in the harness's own process for fast lock-step runs, so both paths compute the same
numbers.

A frame marker (harness.display.frame_marker) in a corner of the display is no scene content:
with ``marker`` configured (``window``: x0, y0, width, height in pixels) the camera's pixels
in that window are handed out as read (``last_readout``; over shared memory to the harness
when ``readout`` names a buffer it created) with the exposure's instant on the machine's
monotonic clock, then blanked to the background around the window before the DPU sees the
frame — the exclusion window a bench DPU is given, so the patch is neither a star nor the
comet nor part of the shutter's statistics.

Assumptions and limitations: motion smear is not applied here — on a bench the camera is
static and the harness draws the smear into the displayed frame; one NSO (the brightest)
is reported as the comet; the protocol's lock state combines the star tracker's lock
(attitude valid) with the nucleus tracker's mode and what the frame shows (PROTOCOL.md,
"Lock state").
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.protocol import DpuMode, LockState, Nso, Telemetry
from dpu_interfaces.protocol import LockedStar as WireStar
from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from dpu_interfaces.sim.dpu import DpuReport, NsoMode, SimulatedDpu, TargetView, make_processor
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer
from renderer.scene import CameraIntrinsics

__all__ = [
    "CameraDpuPipeline",
    "MarkerReadout",
    "PipelineConfig",
    "from_config",
    "lock_state_of",
    "report_to_telemetry",
]

_MAX_WIRE_STARS = 100
_MAX_WIRE_NSOS = 32
_RING_PX = 2  # [px] the ring around the marker window whose median blanks it


@dataclass(frozen=True, slots=True)
class PipelineConfig:
    """Everything the camera + DPU need; JSON-serialisable for the sim-DPU process.

    ``catalogue_npz`` holds the DPU's onboard catalogue (arrays ``u_N`` (M, 3), ``ids``,
    ``mags``): the harness writes it, because the onboard catalogue may differ from the
    rendered one, as on a spacecraft.
    """

    catalogue_npz: str
    intrinsics: dict[str, Any] = field(default_factory=dict)  # CameraIntrinsics fields
    camera: dict[str, Any] = field(default_factory=dict)  # CameraModel fields (scalars)
    dpu: dict[str, Any] = field(default_factory=dict)  # DpuConfig fields (scalars)
    seed: int = 0
    marker: dict[str, Any] = field(default_factory=dict)  # window [x0, y0, w, h], readout

    def to_json(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_text(
            json.dumps(
                {
                    "catalogue_npz": self.catalogue_npz,
                    "intrinsics": self.intrinsics,
                    "camera": self.camera,
                    "dpu": self.dpu,
                    "seed": self.seed,
                    **({"marker": self.marker} if self.marker else {}),
                },
                indent=2,
            )
        )
        return p

    @staticmethod
    def from_json(path: str | Path) -> PipelineConfig:
        data = json.loads(Path(path).read_text())
        return PipelineConfig(**data)


def _intrinsics(cfg: PipelineConfig) -> CameraIntrinsics:
    d = dict(cfg.intrinsics)
    if "distortion" in d:
        d["distortion"] = tuple(d["distortion"])
    return CameraIntrinsics(**d)


def report_to_telemetry(report: DpuReport, mode: DpuMode = DpuMode.TRACK) -> Telemetry:
    """Map the DPU's report onto the wire message (DESIGN.md §6, PROTOCOL.md "Lock state")."""
    lock = lock_state_of(report)
    return Telemetry(
        frame_id=report.frame_id,
        t_mid_ns=report.t_mid_ns,
        exposure_time_us=max(1, round(report.exposure_s * 1e6)),
        gain_e_per_dn=report.gain,
        mode=mode,
        lock_state=lock,
        q_CN=report.q_CN,
        q_valid=report.q_valid,
        stars=tuple(
            WireStar(s.catalogue_id, s.x_px, s.y_px, max(0.0, s.flux_dn))
            for s in report.stars[:_MAX_WIRE_STARS]
        ),
        nsos=tuple(
            Nso(n.x_px, n.y_px, max(0.0, n.flux_dn), max(0.0, n.size_px / 2), max(0.0, n.snr))
            for n in report.nsos[:_MAX_WIRE_NSOS]
        ),
    )


def lock_state_of(report: DpuReport) -> LockState:
    """The wire lock state: a tracked nucleus first, then what the frame shows.

    >>> from dpu_interfaces.sim.nso import BrightestPixel
    >>> r = DpuReport(0, 0, 0.1, 1.0, None, (0, 0, 0, 1), False, (), (), (),
    ...               BrightestPixel(0, 0, 0), TargetView.COMA_EDGE, NsoMode.LOST)
    >>> lock_state_of(r).name
    'COMA_ONLY'
    """
    if report.nso_mode is NsoMode.TRACK:
        return LockState.FULL_LOCK if report.q_valid else LockState.NSO_LOCKED
    if report.view is TargetView.COMA_EDGE:
        return LockState.COMA_ONLY
    if report.nso_mode is NsoMode.ACQUISITION:
        return LockState.NSO_ACQUIRING
    if report.nso_mode is NsoMode.LOST:
        return LockState.NSO_LOST
    return LockState.STARS_LOCKED if report.q_valid else LockState.NO_LOCK


class MarkerReadout:
    """The camera pixels of the frame marker's window, handed out before the DPU sees the
    frame (the DPU ignores the window): the last ones, and into a shared buffer if named."""

    def __init__(self, window: tuple[int, int, int, int], buffer_name: str | None) -> None:
        self.window = window
        self.last: tuple[int, int, NDArray[np.integer]] | None = None  # id, t_ns, pixels
        self._buffer = None if buffer_name is None else SharedFrameBuffer.attach(buffer_name)

    def __deepcopy__(self, memo: dict[int, Any]) -> MarkerReadout:
        # the sim-DPU's warm-up copy of the processor must not write the harness's buffer
        return MarkerReadout(self.window, None)

    def take(self, frame_id: int, t_exposure_ns: int, image_dn: NDArray[np.integer]) -> None:
        """Hand out the window's pixels, then blank them (in place) to the median of the
        ring of pixels just outside it (the sky the patch covers)."""
        x0, y0, w, h = self.window
        pixels = image_dn[y0 : y0 + h, x0 : x0 + w]
        self.last = (frame_id, t_exposure_ns, pixels.copy())
        if self._buffer is not None:
            self._buffer.write(frame_id, pixels, t_exposure_ns)
        ry, rx = max(y0 - _RING_PX, 0), max(x0 - _RING_PX, 0)
        around = image_dn[ry : y0 + h + _RING_PX, rx : x0 + w + _RING_PX]
        outside = np.ones(around.shape, dtype=bool)
        outside[y0 - ry : y0 - ry + h, x0 - rx : x0 - rx + w] = False
        pixels[...] = np.median(around[outside]) if outside.any() else 0

    def close(self) -> None:
        if self._buffer is not None:
            self._buffer.close()
            self._buffer = None


class CameraDpuPipeline:
    """A :class:`~dpu_interfaces.sim.dpu_process.FrameProcessor`: expose, then process."""

    def __init__(
        self, camera: SimulatedCamera, dpu: SimulatedDpu, marker: MarkerReadout | None = None
    ) -> None:
        self.camera = camera
        self.dpu = dpu
        self.marker = marker
        self.last_report: DpuReport | None = None
        self.last_saturated_px = 0
        self.last_camera_ms = 0.0
        self.last_dpu_ms = 0.0

    def reset(self) -> None:
        self.dpu.reset()

    def process(self, frame_id: int, image: NDArray[np.floating], t_mid_ns: int) -> Telemetry:
        """``image``: the displayed radiance on the camera's grid [W m⁻² sr⁻¹ nm⁻¹]."""
        exposure_s = self.dpu.next_exposure_s
        t_exposure_ns = time.monotonic_ns()  # the sim's exposure: the frame as read just now
        t0 = time.perf_counter()
        frame = self.camera.expose(np.asarray(image, dtype=np.float32), exposure_s, t_mid_ns)
        if self.marker is not None:
            self.marker.take(frame_id, t_exposure_ns, frame.image_dn)
        t1 = time.perf_counter()
        self.last_saturated_px = frame.saturated_px
        report = self.dpu.process(frame_id, frame.image_dn, t_mid_ns, exposure_s)
        self.last_camera_ms, self.last_dpu_ms = 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1)
        self.last_report = report
        return report_to_telemetry(report)


def build_pipeline(cfg: PipelineConfig) -> CameraDpuPipeline:
    """The pipeline a :class:`PipelineConfig` describes (seeded: same config, same frames)."""
    intr = _intrinsics(cfg)
    cat = np.load(cfg.catalogue_npz)
    dpu = make_processor(cat["u_N"], cat["ids"], cat["mags"], intrinsics=intr, **cfg.dpu)
    camera = SimulatedCamera(CameraModel(intrinsics=intr, **cfg.camera), seed=cfg.seed)
    marker = None
    if cfg.marker:
        x0, y0, w, h = (int(v) for v in cfg.marker["window"])
        marker = MarkerReadout((x0, y0, w, h), cfg.marker.get("readout"))
    return CameraDpuPipeline(camera, dpu, marker)


def from_config(config_path: str) -> CameraDpuPipeline:
    """Processor factory for ``comet-hil sim-dpu --processor-config PATH``."""
    return build_pipeline(PipelineConfig.from_json(config_path))
