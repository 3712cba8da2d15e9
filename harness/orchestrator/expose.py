"""The exposure stage, per camera due at a tick: render → display → camera/DPU → measurement.

1. failure state: a scripted failure or a grain hit takes the camera (no frame) or its link
   (the frame is processed, the report never arrives) down; transitions are events;
2. plan and render: the frame's scene and effects (harness.orchestrator.plan), rendered and
   shown on the camera's display (harness.orchestrator.chain);
3. DPU: lock-step exchanges the frame for its report; free-running shows it and takes
   whatever reports arrived, matched to the truth of the frame they are for by frame id;
4. measurement (harness.orchestrator.measure) and the frame's :class:`ShotRecord`.

Inputs: the unit, the tick and the truth (r, v, attitude) at it. Output: a :class:`Shot`.

Assumptions and limitations: the truth pixel is the nucleus centre's pinhole projection (no
distortion); in free-running mode a report is stamped with its frame's nominal time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from dpu_interfaces.protocol import Telemetry
from gnc.timebase import NS_PER_S, S_PER_US
from harness.orchestrator.chain import ChainOutput
from harness.orchestrator.dpu_session import InProcessDpu, LinkedDpu
from harness.orchestrator.events import EventLog
from harness.orchestrator.measure import AttitudeAt, Measured, measure
from harness.orchestrator.nav_errors import AttitudeKnowledge, LosErrorsAt
from harness.orchestrator.plan import PlanStage
from harness.orchestrator.records import Centroid, DpuCells, ShotRecord
from harness.orchestrator.truth import TruthAt
from harness.orchestrator.units import CameraUnit
from renderer.scene import CameraIntrinsics

__all__ = ["ExposeStage", "Shot", "angles_of", "pixel_of"]

_NAN = math.nan
_BEHIND_CAMERA = 1e-9  # [-] z_C of a unit vector at or behind the image plane


def pixel_of(cam: CameraIntrinsics, u_C: NDArray[np.float64]) -> tuple[float, float]:
    """[px] pinhole projection of the direction ``u_C`` (NaN behind the camera)."""
    if u_C[2] <= _BEHIND_CAMERA:
        return math.nan, math.nan
    K = cam.K
    return float(K[0, 0] * u_C[0] / u_C[2] + K[0, 2]), float(
        K[1, 1] * u_C[1] / u_C[2] + K[1, 2]
    )


def angles_of(cam: CameraIntrinsics, x: float, y: float) -> tuple[float, float]:
    """[rad] the field angles (α along x, β along y) of pixel (x, y)."""
    K = cam.K
    return math.atan((x - K[0, 2]) / K[0, 0]), math.atan((y - K[1, 2]) / K[1, 1])


@dataclass(frozen=True, slots=True)
class Shot:
    """One camera frame of one tick."""

    record: ShotRecord
    out: ChainOutput | None  # None: camera down
    tm: Telemetry | None
    x_true: float  # [px] true nucleus centre
    y_true: float
    render_ms: float = 0.0
    display_ms: float = 0.0
    dpu_ms: float = 0.0

    @property
    def cob(self) -> tuple[float, float]:
        return self.record.centroid.cob_x_px, self.record.centroid.cob_y_px


@dataclass(frozen=True, slots=True)
class _Report:
    tm: Telemetry | None
    seen: dict[str, Any]  # the truth of the frame the report is for
    dpu_ms: float


@dataclass
class ExposeStage:
    """One frame of one camera."""

    plan: PlanStage
    events: EventLog
    free_running: bool  # sil-free: the DPU exposes on its own clock
    t0_ns: int  # [ns] the first tick (free-running reports are stamped from it)
    att: AttitudeKnowledge | None  # the star trackers' fused attitude (None: none)
    attitude_at: AttitudeAt  # the attitude a LOS without a star solution is referred to
    los_errors: LosErrorsAt  # a LOS's persistent-error fields (empty: white errors)
    quest_cov: bool  # a star tracker's attitude carries its QUEST covariance

    def _failure_state(self, u: CameraUnit, t_ns: int, fid: int) -> str | None:
        down = u.down(t_ns)
        if down and not u.was_down:
            why = "dust_hit" if (u.hit_ns is not None and t_ns >= u.hit_ns) else "scripted"
            self.events.add(t_ns, "failed", u.name, what=down, cause=why, frame_id=fid)
        elif not down and u.was_down:
            self.events.add(t_ns, "recovered", u.name, frame_id=fid)
            u.await_reacquisition = True
            if isinstance(u.dpu, InProcessDpu):
                u.dpu.pipeline.reset()  # back from a power cycle: lost-in-space again
        u.was_down = down is not None
        return down

    def _exchange(
        self, u: CameraUnit, fid: int, out: ChainOutput, t_ns: int, truth: dict[str, Any]
    ) -> _Report:
        dpu = u.session
        t_d0 = time.perf_counter()
        tm: Telemetry | None
        if self.free_running:
            if not isinstance(dpu, LinkedDpu):
                raise RuntimeError(f"camera {u.name!r}: free-running needs a linked DPU")
            dpu.show(fid, out.shown, t_ns)
            u.pending.truth[fid] = truth
            arrived = dpu.poll(0.0)
            tm = arrived[-1] if arrived else None
            for a in arrived:
                u.pending.exposed[a.frame_id] = u.pending.exposed.get(a.frame_id, 0) + 1
        else:
            late_before = dpu.late_frames
            tm = dpu.exchange(fid, out.shown, t_ns)
            # A late frame: the DPU is alive but missed the response time-out (the session
            # counts it and returns None); the unit keeps the run's count per camera.
            u.late_frames += dpu.late_frames - late_before
        dpu_ms = 1e3 * (time.perf_counter() - t_d0)
        seen = truth if (tm is None or not self.free_running) else u.pending.truth.get(
            tm.frame_id, truth
        )
        return _Report(tm, seen, dpu_ms)

    def expose(self, u: CameraUnit, k: int, now: TruthAt) -> Shot:
        """Camera ``u``'s frame on tick ``k`` at the truth ``now``."""
        cam, t_ns, r, state = u.cam, now.t_ns, now.r, now.state
        fid = u.frame
        u.frame += 1
        down = self._failure_state(u, t_ns, fid)
        dcm_CN = cam.dcm_CB @ Rotation.from_quat(state.q_BN).as_matrix()
        u_C_true = dcm_CN @ (-r / np.linalg.norm(r))
        x_true, y_true = pixel_of(cam.intrinsics, u_C_true)
        measured, out, tm = Measured(), None, None
        bright = (_NAN, _NAN)
        seen_x, seen_y = x_true, y_true
        render_ms = display_ms = dpu_ms = 0.0
        if down == "camera":
            u.no_report += 1
        else:
            fp = self.plan.frame(u, k, fid, now)
            out = u.chain.frame(
                fp.scene,
                fp.omega_CN_C,
                u.exposure_s,
                smear=fp.plan.is_on("smear"),
                quantise=fp.plan.is_on("display_quantisation"),
                coma_tolerance=fp.plan.coma_tolerance_radiance,
                frame_id=fid,
            )
            u.frames_shown += 1
            render_ms, display_ms = out.render_ms, out.display_ms
            by, bx = np.unravel_index(int(np.argmax(out.radiance)), out.radiance.shape)
            bright = (float(bx), float(by))
            truth = {"x_true_px": x_true, "y_true_px": y_true, "q_BN": state.q_BN}
            rep = self._exchange(u, fid, out, t_ns, truth)
            if u.chain.marker is not None:  # display-to-exposure from the frame marker
                u.chain.marker.note(k, fid, render_ms + display_ms, u.session)
            dpu_ms = rep.dpu_ms
            tm = None if down == "link" else rep.tm  # processed, but never reaches us
            if tm is None:
                u.no_report += 1
            else:
                u.exposure_s = tm.exposure_time_us * S_PER_US
                t_meas = (
                    tm.t_mid_ns
                    if not self.free_running
                    else (self.t0_ns + tm.frame_id * cam.period_ns)
                )
                measured = measure(
                    u, tm, t_meas, rep.seen["q_BN"], r, self.att, self.attitude_at,
                    self.los_errors, self.quest_cov,
                )
            seen = rep.seen if tm is not None else truth
            seen_x, seen_y = seen["x_true_px"], seen["y_true_px"]
        w, h = cam.intrinsics.width_px, cam.intrinsics.height_px
        record = ShotRecord(
            frame_id=fid,
            tick=k,
            t_s=t_ns / NS_PER_S,
            role=cam.role,
            failed=down or "",
            range_km=float(np.linalg.norm(r)),
            boresight_error_rad=math.acos(float(np.clip(u_C_true[2], -1.0, 1.0))),
            in_fov=bool(
                np.isfinite(x_true) and -0.5 <= x_true <= w - 0.5 and -0.5 <= y_true <= h - 0.5
            ),
            x_true_px=x_true,
            y_true_px=y_true,
            dpu=DpuCells.of(tm, u.exposure_s, out),
            centroid=_centroid(cam.intrinsics, measured.cob, bright, (seen_x, seen_y),
                               (x_true, y_true)),
            los_err_rad=measured.los_err_rad,
            dpu_att_err_rad=measured.dpu_att_err_rad,
        )
        return Shot(record, out, tm, x_true, y_true, render_ms, display_ms, dpu_ms)


def _centroid(
    cam: CameraIntrinsics,
    cob: tuple[float, float, float, float],
    bright: tuple[float, float],
    seen: tuple[float, float],
    truth: tuple[float, float],
) -> Centroid:
    """The CoB's error against the truth of the frame it was measured on (``seen``), the
    brightest pixel's against the truth of this tick."""
    alpha_c, beta_c = _NAN, _NAN
    if not math.isnan(cob[0]):
        a_m, b_m = angles_of(cam, cob[0], cob[1])
        a_t, b_t = angles_of(cam, *seen)
        alpha_c, beta_c = a_m - a_t, b_m - b_t
    a_b, b_b = angles_of(cam, *bright)
    a_t0, b_t0 = angles_of(cam, *truth)
    return Centroid(
        cob_x_px=cob[0],
        cob_y_px=cob[1],
        cob_flux_dn=cob[2],
        cob_snr=cob[3],
        cob_alpha_rad=alpha_c,
        cob_beta_rad=beta_c,
        bright_x_px=bright[0],
        bright_y_px=bright[1],
        bright_alpha_rad=a_b - a_t0,
        bright_beta_rad=b_b - b_t0,
    )
