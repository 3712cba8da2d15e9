"""The record stage: a tick's stage outputs → a :class:`TickRecord` → the run's tables.

Writes ``telemetry.csv`` (one row per tick), each camera's ``cameras/<name>.csv`` (one row
per frame, several cameras only), ``timing.csv`` (wall-clock costs) and, every tenth frame
of the first camera, a region of interest around the true nucleus (``rois/roi_<id>.npz``,
for the report's ROI strip).

Assumptions and limitations: the telemetry row's frame columns are the first camera's (NaN
on ticks where it does not expose); the boresight error is the guide camera's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gnc.filter import nees
from gnc.timebase import NS_PER_S
from harness.orchestrator.expose import Shot, pixel_of
from harness.orchestrator.gnc_stage import GncOutput
from harness.orchestrator.records import Centroid, DpuCells, TickRecord, TimingRecord
from harness.orchestrator.telemetry import RowWriter
from harness.orchestrator.truth import TruthAt, TruthStep
from harness.orchestrator.units import CameraUnit

__all__ = ["RecordStage", "tick_record"]

_ROI_HALF_PX = 24  # [px] half the side of a saved region of interest
_ROI_EVERY = 10  # [frames] one ROI per this many frames of the first camera


def _xyz(a: NDArray[np.float64]) -> tuple[float, float, float]:
    return float(a[0]), float(a[1]), float(a[2])


def tick_record(
    k: int,
    now: TruthAt,
    first: CameraUnit,
    guide: CameraUnit,
    s0: Shot | None,
    g: GncOutput,
    step: TruthStep,
    n_cameras_up: int,
    dpu_late_frames: int = 0,
) -> TickRecord:
    """The loop at tick ``k``: the truth ``now`` (before the step), the first camera's shot
    ``s0`` (None: it did not expose), the GNC stage's and the truth step's outputs."""
    r, state = now.r, now.state
    dcm_BN = Rotation.from_quat(state.q_BN).as_matrix()
    u_N_true = -r / np.linalg.norm(r)
    u_C_first = first.cam.dcm_CB @ dcm_BN @ u_N_true
    u_C_guide = guide.cam.dcm_CB @ dcm_BN @ u_N_true
    x_true, y_true = pixel_of(first.cam.intrinsics, u_C_first)
    P = g.est.cov
    r_est = np.asarray(g.est.r_BN_N_km)
    r_err = r_est - r
    los_err = math.acos(
        float(np.clip(np.dot(-r_est / np.linalg.norm(r_est), u_N_true), -1.0, 1.0))
    )
    return TickRecord(
        tick=k,
        t_s=now.t_ns / NS_PER_S,
        range_km=float(np.linalg.norm(r)),
        r_BN_N_km=_xyz(r),
        q_BN=tuple(state.q_BN),
        omega_BN_B_rad_s=tuple(state.omega_BN_B),
        h_B_Nms=tuple(state.h_B),
        boresight_error_rad=math.acos(float(np.clip(u_C_guide[2], -1.0, 1.0))),
        x_true_px=x_true,
        y_true_px=y_true,
        dpu=DpuCells.of(
            None if s0 is None else s0.tm, first.exposure_s, None if s0 is None else s0.out
        ),
        centroid=Centroid() if s0 is None else s0.record.centroid,
        meas_delivered=bool(g.n_los_delivered),
        meas_valid=bool(g.meas_valid),
        nav_err_km=float(np.linalg.norm(r_err)),
        nav_err_N_km=_xyz(r_err),
        nav_sigma_N_km=(math.sqrt(P[0, 0]), math.sqrt(P[1, 1]), math.sqrt(P[2, 2])),
        nav_min_eig=float(np.linalg.eigvalsh(P).min()),
        nav_nees=float(nees(g.est.x, P, np.concatenate([r, now.v]))),
        nav_accepted=g.est.n_accepted,
        nav_rejected=g.est.n_rejected,
        mode=g.status.mode.value,
        tracking_error_rad=g.tracking_error_rad,
        impacts=step.n_impacts,
        dL_B_Nms=_xyz(step.dL_B_N_m_s),
        swarm_dL_Nms=float(np.linalg.norm(step.swarm_dL_B_N_m_s)),
        cam_fired=s0 is not None,
        frame_id=-1 if s0 is None else int(s0.record.frame_id),
        guide_camera=guide.name,
        n_los_delivered=g.n_los_delivered,
        n_los_valid=g.n_los_valid,
        n_cameras_up=n_cameras_up,
        los_err_rad=los_err,
        att_err_rad=g.att_err_rad,
        dpu_late_frames=dpu_late_frames,
    )


class RecordStage:
    """The run's per-tick and per-frame tables."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.telemetry = RowWriter(out_dir / "telemetry.csv")
        self.timing = RowWriter(out_dir / "timing.csv")

    def shot(self, u: CameraUnit, shot: Shot) -> None:
        """A camera frame: its own table's row."""
        if u.writer is not None:
            u.writer.write(shot.record.row())

    def tick(self, rec: TickRecord, timing: TimingRecord, s0: Shot | None) -> None:
        """A tick: its telemetry and timing rows, and the first camera's ROI when due."""
        self.telemetry.write(rec.row())
        self.timing.write(timing.row())
        if s0 is not None and s0.out is not None and s0.record.frame_id % _ROI_EVERY == 0:
            self._save_roi(s0.record.frame_id, s0.out.shown, s0.x_true, s0.y_true, s0.cob)

    def close(self) -> None:
        self.telemetry.close()
        self.timing.close()

    def _save_roi(
        self, k: int, shown: NDArray[np.float32], x: float, y: float, cob: tuple[float, ...]
    ) -> None:
        h, w = shown.shape
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        cx, cy = int(round(x)), int(round(y))
        r = _ROI_HALF_PX
        crop = np.zeros((2 * r, 2 * r), np.float32)
        y0, y1, x0, x1 = max(0, cy - r), min(h, cy + r), max(0, cx - r), min(w, cx + r)
        if y1 > y0 and x1 > x0:
            crop[y0 - (cy - r) : y1 - (cy - r), x0 - (cx - r) : x1 - (cx - r)] = shown[y0:y1, x0:x1]
        np.savez(
            self.out_dir / "rois" / f"roi_{k:06d}.npz",
            crop=crop,
            origin=np.array([cx - r, cy - r]),
            cob=np.array(cob[:2]),
            truth=np.array([x, y]),
        )
