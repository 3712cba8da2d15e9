"""One camera's live state in the loop: its image chain, DPU session, latency line, counters.

A :class:`CameraUnit` is built by the configure phase (harness.orchestrator.components),
gets its DPU session at start-up (``Orchestrator.run``) and is handed to the exposure stage
(harness.orchestrator.expose) on the ticks the schedule says it is due.

Assumptions and limitations: a camera is down (no frame or no report) while a scripted
failure covers the tick or from the instant a sampled grain hit its aperture on; it never
comes back from a grain hit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dpu_interfaces.sim.camera import CameraModel
from dpu_interfaces.sim.pipeline import PipelineConfig
from gnc.sensors import LatencyLine
from gnc.timebase import NS_PER_S
from harness.orchestrator.cameras import ResolvedCamera, failure_at
from harness.orchestrator.chain import ImageChain
from harness.orchestrator.dpu_session import InProcessDpu, LinkedDpu
from harness.orchestrator.telemetry import RowWriter
from renderer.scene import Scene

__all__ = ["CameraUnit", "FreeRunTruth"]


@dataclass
class FreeRunTruth:
    """Truth kept per shown frame until its telemetry arrives (free-running mode)."""

    truth: dict[int, dict[str, Any]] = field(default_factory=dict)
    exposed: dict[int, int] = field(default_factory=dict)  # frame id → times reported


@dataclass
class CameraUnit:
    """One camera's live state in the loop."""

    cam: ResolvedCamera
    chain: ImageChain
    model: CameraModel
    config: PipelineConfig
    scene: Scene  # the base scene with this camera's intrinsics
    latency: LatencyLine[Any]
    config_path: Path
    log_dir: Path
    exposure_s: float = 0.01  # [s] the exposure of the next frame (the DPU's last decision)
    frame: int = 0  # the next frame id
    dpu: InProcessDpu | LinkedDpu | None = None  # opened at start-up
    writer: RowWriter | None = None  # cameras/<name>.csv (several cameras only)
    pending: FreeRunTruth = field(default_factory=FreeRunTruth)
    hit_ns: int | None = None  # [ns] when a sampled grain hit the aperture
    was_down: bool = False
    await_reacquisition: bool = False
    no_report: int = 0
    frames_shown: int = 0

    @property
    def name(self) -> str:
        return self.cam.name

    @property
    def session(self) -> InProcessDpu | LinkedDpu:
        """The DPU session; an error before start-up has opened it."""
        if self.dpu is None:
            raise RuntimeError(f"camera {self.name!r}: its DPU session is not open (start-up)")
        return self.dpu

    def down(self, t_ns: int) -> str | None:
        """``camera`` or ``link`` while failed (scripted or hit by a grain), else None."""
        what = failure_at(self.cam.failures, t_ns / NS_PER_S)
        if self.hit_ns is not None and t_ns >= self.hit_ns:
            return "camera"
        return what
