"""Was the target ever there? Per camera: how many of its frames had the true nucleus centre
inside the field of view, how many had the comet bright enough to be detected, and how many
of the DPU's locks were on it (``target.json``, events, run warnings).

A DPU reports a lock on whatever its detector found: with the comet out of the field or far
too faint (a trajectory in metres read as kilometres, a camera pointed away), the displayed
frame's automatic gain lifts a star or the noise to full scale and the DPU "locks" on it —
the run's ``lock_fraction`` is then 1.0 with no comet. This module is the check on that.

Definitions, per frame of a camera that is up:

- **in field**: the true nucleus centre projects in front of the camera and inside the
  detector (the ShotRecord's ``in_fov``, pinhole);
- **detectable**: in field, and the rendered truth radiance summed over a window around the
  true centre (half-side: the nucleus's projected bounding radius, 2 × its equal-volume
  radius, + 2 px for the PSF) gives a signal of at least :data:`DETECT_SNR` σ in the frame's
  exposure, σ² = signal + N_px (read noise² + dark · t) — the shot- and read-noise limit of
  the camera model (dpu_interfaces.sim.camera). The coma counts: it is the target the DPU
  centroids too;
- **lock on target**: the DPU reports NSO or full lock and its centre of brightness lies
  within that window, widened by :data:`ON_TARGET_MARGIN_PX` (a coma's CoB sits off the
  nucleus centre by its asymmetry), of the true centre.

A navigation camera (navcam, wide) that never had the target in its field, never had it
detectable, or locked but never on it raises an event (``target_never_in_field`` /
``target_never_detectable`` / ``lock_never_on_target``) and a run warning; a star tracker is
meant to look away from the comet, so it only gets the fractions.

"Detectable" is the optimistic bound (a detector that integrates the whole footprint): an
unbounded 1/ρ coma (``coma.R_max_km`` unset) keeps its flux in a fixed angle falling only as
1/Δ, so the comet can stay "detectable" at 10⁹ km while the DPU's per-pixel detector locks on
a star — the lock-on-target check is what catches that false lock.

Assumptions and limitations: a star that falls inside the window counts as signal (the
window is a few pixels while the nucleus is unresolved, so this is rare); the window is the
nucleus's bounding radius, not its silhouette.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.orchestrator.events import EventLog
from harness.orchestrator.expose import Shot
from harness.orchestrator.units import CameraUnit
from renderer.nucleus import equivalent_radius_km

__all__ = [
    "DETECT_SNR",
    "ON_TARGET_MARGIN_PX",
    "TargetSight",
    "TargetVisibility",
    "target_signal_snr",
]

DETECT_SNR = 5.0  # [σ] the usual detection threshold of a point source
ON_TARGET_MARGIN_PX = 5.0  # [px] a lock's CoB this far outside the window is not on the comet
_PSF_MARGIN_PX = 2.0  # [px] the PSF's spread around the nucleus's bounding radius
_BOUNDING_OVER_EQUIVALENT = 2.0  # a bilobed or elongated nucleus reaches ~2 R_eq (67P: 1.0-2.0)
_LOCKED = ("NSO_LOCKED", "FULL_LOCK")


def _window_px(u: CameraUnit, range_km: float) -> float:
    """[px] half-side of the window around the true centre."""
    r_km = _BOUNDING_OVER_EQUIVALENT * equivalent_radius_km(u.scene.comet.nucleus)
    fx = float(u.cam.intrinsics.K[0, 0])
    return fx * math.atan2(r_km, max(range_km, 1e-9)) + _PSF_MARGIN_PX


def target_signal_snr(
    radiance: NDArray[np.floating],
    x: float,
    y: float,
    half_px: float,
    e_per_radiance: float,
    read_noise_e: float,
    dark_e: float,
) -> float:
    """SNR of the rendered radiance summed over the window of ``half_px`` about (x, y):
    ``e_per_radiance`` [e⁻ per W m⁻² sr⁻¹ nm⁻¹] for the frame's exposure, ``dark_e`` [e⁻]
    the dark charge of a pixel in it."""
    h, w = radiance.shape
    x0, x1 = max(0, math.floor(x - half_px)), min(w, math.ceil(x + half_px) + 1)
    y0, y1 = max(0, math.floor(y - half_px)), min(h, math.ceil(y + half_px) + 1)
    if x1 <= x0 or y1 <= y0:
        return 0.0
    signal_e = float(np.sum(radiance[y0:y1, x0:x1], dtype=np.float64)) * e_per_radiance
    n_px = (x1 - x0) * (y1 - y0)
    noise = math.sqrt(max(signal_e, 0.0) + n_px * (read_noise_e**2 + dark_e))
    return signal_e / noise


@dataclass
class TargetSight:
    """One camera's counts."""

    name: str
    role: str
    navigates: bool
    frames: int = 0  # frames exposed with the camera up
    in_field: int = 0
    detectable: int = 0
    locked: int = 0  # the DPU reported NSO or full lock
    locked_on_target: int = 0
    first_in_field_s: float | None = None
    first_detectable_s: float | None = None

    def fractions(self) -> dict[str, float]:
        n = max(self.frames, 1)
        return {
            "target_in_field_fraction": self.in_field / n if self.frames else math.nan,
            "target_detectable_fraction": self.detectable / n if self.frames else math.nan,
            "lock_on_target_fraction": self.locked_on_target / n if self.frames else math.nan,
            "lock_off_target_fraction": (self.locked - self.locked_on_target) / n
            if self.frames
            else math.nan,
        }


@dataclass
class TargetVisibility:
    """Every camera's :class:`TargetSight`, fed one shot at a time."""

    sights: dict[str, TargetSight] = field(default_factory=dict)

    def note(self, u: CameraUnit, shot: Shot, exposure_s: float) -> None:
        """Camera ``u``'s frame ``shot``, exposed for ``exposure_s`` (a frame with the
        camera down is not counted)."""
        rec = shot.record
        s = self.sights.setdefault(
            u.name, TargetSight(u.name, u.cam.role, u.cam.navigates)
        )
        if shot.out is None:
            return
        s.frames += 1
        half = _window_px(u, rec.range_km)
        if rec.in_fov:
            s.in_field += 1
            if s.first_in_field_s is None:
                s.first_in_field_s = rec.t_s
            t_exp = exposure_s
            snr = target_signal_snr(
                shot.out.radiance, rec.x_true_px, rec.y_true_px, half,
                u.model.electrons_per_radiance_s * t_exp, u.model.read_noise_e,
                u.model.dark_current_e_s * t_exp,
            )
            if snr >= DETECT_SNR:
                s.detectable += 1
                if s.first_detectable_s is None:
                    s.first_detectable_s = rec.t_s
        if rec.dpu.lock_state in _LOCKED:
            s.locked += 1
            c = rec.centroid
            reach = half + ON_TARGET_MARGIN_PX
            if (
                rec.in_fov
                and math.isfinite(c.cob_x_px)
                and abs(c.cob_x_px - rec.x_true_px) <= reach
                and abs(c.cob_y_px - rec.y_true_px) <= reach
            ):
                s.locked_on_target += 1

    def warnings(self) -> list[tuple[str, str, str]]:
        """(camera, event, message) for each navigation camera that never saw the target."""
        out = []
        for s in self.sights.values():
            if not s.navigates or s.frames == 0:
                continue
            if s.in_field == 0:
                out.append((s.name, "target_never_in_field",
                            f"camera {s.name!r}: the true nucleus was never in its field of "
                            f"view ({s.frames} frames); its DPU lock ({s.locked} frames) is "
                            "not on the comet"))
            elif s.detectable == 0:
                out.append((s.name, "target_never_detectable",
                            f"camera {s.name!r}: the comet was in its field on {s.in_field} "
                            f"frames but never detectable (signal < {DETECT_SNR:g} σ); its "
                            f"DPU lock ({s.locked} frames) is not on the comet"))
            elif s.locked and s.locked_on_target == 0:
                out.append((s.name, "lock_never_on_target",
                            f"camera {s.name!r}: its DPU reported lock on {s.locked} of "
                            f"{s.frames} frames, never on the comet (CoB always more than "
                            f"the nucleus's bounding radius + {ON_TARGET_MARGIN_PX:g} px from "
                            "the true centre): a false lock"))
        navs = [s for s in self.sights.values() if s.navigates and s.frames]
        if len(navs) > 1 and all(s.locked_on_target == 0 for s in navs):
            out.append(("", "target_never_seen",
                        "no navigation camera ever locked on the comet"))
        return out

    def summary(self) -> dict[str, Any]:
        """``target.json``: per camera its counts and fractions, and the navigation cameras'
        pooled fractions."""
        cams = {
            s.name: {
                "role": s.role, "frames": s.frames, "in_field": s.in_field,
                "detectable": s.detectable, "locked": s.locked,
                "locked_on_target": s.locked_on_target,
                "first_in_field_s": s.first_in_field_s,
                "first_detectable_s": s.first_detectable_s,
                **s.fractions(),
            }
            for s in self.sights.values()
        }
        navs = [s for s in self.sights.values() if s.navigates]
        pooled = TargetSight("navigation", "", True)
        for s in navs:
            pooled.frames += s.frames
            pooled.in_field += s.in_field
            pooled.detectable += s.detectable
            pooled.locked += s.locked
            pooled.locked_on_target += s.locked_on_target
        return {"cameras": cams, "navigation": pooled.fractions()}

    def finish(self, out_dir: Path, events: EventLog, t_ns: int) -> list[str]:
        """Write ``target.json`` and an event for each warning (at ``t_ns``, the run's end);
        the warnings' messages."""
        (out_dir / "target.json").write_text(json.dumps(self.summary(), indent=2))
        messages = []
        for camera, event, message in self.warnings():
            events.add(t_ns, event, camera, message=message)
            messages.append(message)
        return messages
