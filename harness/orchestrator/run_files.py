"""The run folder's summary files: ``status.json`` (state, written atomically so a reader never
sees half of it), ``scenario.json``, ``cameras.json`` and ``free_running.json``.

Assumptions and limitations: ``status.json`` is replaced whole (write + rename), which is
atomic on one POSIX file system.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from gnc.filter import FusedNavFilter
from harness.orchestrator.dpu_session import InProcessDpu, LinkedDpu
from harness.orchestrator.nav_errors import AttitudeKnowledge
from harness.orchestrator.units import CameraUnit
from harness.scenario import Scenario

__all__ = [
    "late_frames",
    "packets_lost",
    "write_cameras_summary",
    "write_free_running",
    "write_scenario",
    "write_status",
]


def write_status(
    out: Path,
    state: str,
    frames: int,
    error: str | None = None,
    extra: dict[str, Any] | None = None,
) -> None:
    data = {"state": state, "frames": frames, "error": error, **(extra or {})}
    tmp = out / "status.json.tmp"
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(out / "status.json")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def write_scenario(out: Path, sc: Scenario) -> None:
    """The resolved scenario the run ran (``scenario.json``)."""
    (out / "scenario.json").write_text(json.dumps(_jsonable(dataclasses.asdict(sc)), indent=2))


def packets_lost(dpu: InProcessDpu | LinkedDpu) -> int:
    """Packets a link dropped or found corrupt (0 in process)."""
    if isinstance(dpu, LinkedDpu):
        s = dpu.link_stats
        return int(s.dropped + s.corrupt)
    return 0


def late_frames(units: list[CameraUnit]) -> int:
    """Lockstep frames, all cameras, the DPU answered after its response time-out (late: the
    DPU was alive, the frame had no report; ``status.json``'s ``late_frames``)."""
    return sum(u.late_frames for u in units)


def write_cameras_summary(
    out: Path,
    tick_s: float,
    guide: str,
    units: list[CameraUnit],
    nav: FusedNavFilter,
    att: AttitudeKnowledge | None,
) -> None:
    """Per camera: its set-up and counts (``cameras.json``)."""
    counts = nav.counts

    def _count(name: str, what: str) -> int:
        return getattr(counts[name], what) if name in counts else 0

    cameras = [
        {
            "name": u.name,
            "role": u.cam.role,
            "rate_hz": u.cam.rate_hz,
            "fov_deg": math.degrees(u.cam.intrinsics.fov_x_rad),
            "size_px": u.cam.intrinsics.width_px,
            "dcm_CB": u.cam.dcm_CB.tolist(),
            "link": u.cam.dpu.link,
            "latency_ms": u.cam.dpu.latency_ms,
            "frames": u.frame,
            "frames_shown": u.frames_shown,
            "no_report": u.no_report,
            "accepted": _count(u.name, "accepted"),
            "rejected": _count(u.name, "rejected"),
            "stale": _count(u.name, "stale"),
            "attitude_updates": 0 if att is None else att.n_updates.get(u.name, 0),
            "attitude_rejected": 0 if att is None else att.n_rejected.get(u.name, 0),
        }
        for u in units
    ]
    data = {"tick_s": tick_s, "guide_camera": guide, "cameras": cameras}
    (out / "cameras.json").write_text(json.dumps(data, indent=2))


def write_free_running(out: Path, units: list[CameraUnit], multi: bool) -> None:
    """Free-running: frames shown, exposed, dropped and repeated (``free_running.json``)."""
    free = {
        u.name: {
            "frames_shown": u.frames_shown,
            "frames_exposed": len(u.pending.exposed),
            "frames_dropped": u.frames_shown - len(u.pending.exposed),
            "frames_repeated": sum(1 for c in u.pending.exposed.values() if c > 1),
        }
        for u in units
    }
    data = free[units[0].name] if not multi else free
    (out / "free_running.json").write_text(json.dumps(data, indent=2))
