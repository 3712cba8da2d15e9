"""Typed records of one tick (the record stage's input) and the telemetry columns they write.

A :class:`ShotRecord` is one camera frame of one tick (a row of ``cameras/<name>.csv``); a
:class:`TickRecord` is the loop's state at the tick (a row of ``telemetry.csv``, with the
first camera's frame columns); a :class:`TimingRecord` is the wall-clock cost of the tick
(``timing.csv``). Columns carry their frames and units as the code's names do (DESIGN.md §3):
``r_BN_N_x_km`` is the x component in N of the position of B relative to N, ``q_BN_x`` …
``q_BN_w`` the scalar-last quaternion of B relative to N, ``omega_BN_B_x_rad_s`` the body
rate in B. ``tick`` is the loop's tick index; ``frame_id`` is always a camera's own frame id
(in ``telemetry.csv``: the first camera's, −1 on ticks where it does not expose).

Tables written before these names (``q_x``, ``omega_x_rad_s``, ``r_x_km``, ``frame_id`` as the
tick, ``cam_frame_id``) are read through :func:`current_columns`, which renames them.

Assumptions and limitations: a record holds what the stages computed, converted to plain
Python scalars where the CSV writer needs them (``bool`` stays ``bool``, so it writes 0/1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, TypeVar

__all__ = [
    "DpuCells",
    "ShotRecord",
    "TickRecord",
    "TimingRecord",
    "current_columns",
    "legacy_renames",
]

_NAN = math.nan
_AXES = ("x", "y", "z")
_QUAT = ("x", "y", "z", "w")


def _vector(prefix: str, unit: str, values: Sequence[float], axes: Sequence[str] = _AXES) -> dict:
    """``{prefix_x_unit: v[0], …}`` (no unit suffix when ``unit`` is empty)."""
    tail = f"_{unit}" if unit else ""
    return {f"{prefix}_{a}{tail}": v for a, v in zip(axes, values, strict=True)}


def _flat(record: Any) -> dict[str, Any]:
    """A flat record's fields, in order, as columns."""
    return {f.name: getattr(record, f.name) for f in fields(record)}


@dataclass(frozen=True, slots=True)
class DpuCells:
    """The DPU-report and display columns that the loop and per-camera tables share."""

    telemetry: bool  # a report arrived for this frame
    tm_frame_id: int  # the frame id the report is for (−1: none)
    lock_state: str  # LockState name ("" without a report)
    q_dpu_valid: bool  # the DPU's star attitude is valid
    n_stars: int
    exposure_s: float  # [s] the exposure the next frame uses
    display_gain: float  # [-] scene gain of the display driver (NaN: camera down)
    display_clipped_fraction: float  # [-] fraction of display pixels at full drive

    @classmethod
    def of(cls, tm: Any | None, exposure_s: float, out: Any | None) -> DpuCells:
        """From a ``Telemetry`` (None: no report) and a ``ChainOutput`` (None: not shown)."""
        return cls(
            telemetry=tm is not None,
            tm_frame_id=-1 if tm is None else tm.frame_id,
            lock_state="" if tm is None else tm.lock_state.name,
            q_dpu_valid=bool(tm is not None and tm.q_valid),
            n_stars=0 if tm is None else len(tm.stars),
            exposure_s=exposure_s,
            display_gain=_NAN if out is None else out.display_gain,
            display_clipped_fraction=_NAN if out is None else out.clipped_fraction,
        )

    def columns(self) -> dict[str, Any]:
        return _flat(self)


@dataclass(frozen=True, slots=True)
class Centroid:
    """The DPU's centre of brightness of the comet and the brightest rendered pixel, with
    their angular errors against the true nucleus direction [px, DN, -, rad]."""

    cob_x_px: float = _NAN
    cob_y_px: float = _NAN
    cob_flux_dn: float = _NAN
    cob_snr: float = _NAN
    cob_alpha_rad: float = _NAN
    cob_beta_rad: float = _NAN
    bright_x_px: float = _NAN
    bright_y_px: float = _NAN
    bright_alpha_rad: float = _NAN
    bright_beta_rad: float = _NAN

    def columns(self) -> dict[str, Any]:
        return _flat(self)


@dataclass(frozen=True, slots=True)
class ShotRecord:
    """One frame of one camera (a row of ``cameras/<name>.csv``)."""

    frame_id: int  # this camera's frame id
    tick: int  # the loop tick it was exposed on
    t_s: float  # [s] from the scenario epoch
    role: str  # navcam | wide | star_tracker
    failed: str  # "" | camera | link
    range_km: float  # [km] |r_BN_N|
    boresight_error_rad: float  # [rad] boresight to the true nucleus direction
    in_fov: bool  # the true nucleus centre falls on the detector
    x_true_px: float  # [px] true nucleus centre
    y_true_px: float
    dpu: DpuCells
    centroid: Centroid
    los_err_rad: float  # [rad] this camera's LOS measurement to the truth
    dpu_att_err_rad: float  # [rad] the DPU's star attitude to the truth

    def row(self) -> dict[str, Any]:
        head = {
            "frame_id": self.frame_id,
            "tick": self.tick,
            "t_s": self.t_s,
            "role": self.role,
            "failed": self.failed,
            "range_km": self.range_km,
            "boresight_error_rad": self.boresight_error_rad,
            "in_fov": self.in_fov,
            "x_true_px": self.x_true_px,
            "y_true_px": self.y_true_px,
        }
        return {
            **head,
            **self.dpu.columns(),
            **self.centroid.columns(),
            "los_err_rad": self.los_err_rad,
            "dpu_att_err_rad": self.dpu_att_err_rad,
        }


@dataclass(frozen=True, slots=True)
class TickRecord:
    """The loop at one tick (a row of ``telemetry.csv``): truth, the first camera's frame,
    navigation, pointing and dust."""

    tick: int
    t_s: float  # [s]
    range_km: float  # [km]
    r_BN_N_km: tuple[float, float, float]  # [km] truth position
    q_BN: tuple[float, float, float, float]  # truth attitude, scalar last
    omega_BN_B_rad_s: tuple[float, float, float]  # [rad/s] truth body rate
    h_B_Nms: tuple[float, float, float]  # [N m s] wheel momentum
    boresight_error_rad: float  # [rad] guide camera boresight to the nucleus
    x_true_px: float  # [px] true nucleus centre in the first camera
    y_true_px: float
    dpu: DpuCells  # the first camera's report
    centroid: Centroid  # the first camera's CoB (NaN when it did not expose)
    meas_delivered: bool  # a LOS measurement left the latency lines this tick
    meas_valid: bool
    nav_err_km: float  # [km] |estimate − truth|
    nav_err_N_km: tuple[float, float, float]  # [km] estimate − truth
    nav_sigma_N_km: tuple[float, float, float]  # [km] √diag(P)
    nav_min_eig: float  # [km²] smallest eigenvalue of P
    nav_nees: float  # NEES of the [r, v] estimate against the truth (χ²(6) if consistent)
    nav_accepted: int
    nav_rejected: int
    mode: str  # pointing mode
    tracking_error_rad: float  # [rad]
    impacts: int  # sampled dust impacts over (t, t + dt]
    dL_B_Nms: tuple[float, float, float]  # [N m s] angular impulse of kicks and impacts
    swarm_dL_Nms: float  # [N m s] |mean impulse of the small-grain swarm|
    cam_fired: bool  # the first camera exposed on this tick
    frame_id: int  # the first camera's frame id (−1: it did not expose)
    guide_camera: str
    n_los_delivered: int
    n_los_valid: int
    n_cameras_up: int
    los_err_rad: float  # [rad] the estimate's LOS to the truth
    att_err_rad: float  # [rad] attitude estimator to the truth (NaN: no star tracker)
    dpu_late_frames: int  # frames answered after the response time-out so far, all cameras

    def row(self) -> dict[str, Any]:
        return {
            "tick": self.tick,
            "t_s": self.t_s,
            "range_km": self.range_km,
            **_vector("r_BN_N", "km", self.r_BN_N_km),
            **_vector("q_BN", "", self.q_BN, _QUAT),
            **_vector("omega_BN_B", "rad_s", self.omega_BN_B_rad_s),
            **_vector("h_B", "Nms", self.h_B_Nms),
            "boresight_error_rad": self.boresight_error_rad,
            "x_true_px": self.x_true_px,
            "y_true_px": self.y_true_px,
            **self.dpu.columns(),
            **self.centroid.columns(),
            "meas_delivered": self.meas_delivered,
            "meas_valid": self.meas_valid,
            "nav_err_km": self.nav_err_km,
            **_vector("nav_err_N", "km", self.nav_err_N_km),
            **_vector("nav_sigma_N", "km", self.nav_sigma_N_km),
            "nav_min_eig": self.nav_min_eig,
            "nav_nees": self.nav_nees,
            "nav_accepted": self.nav_accepted,
            "nav_rejected": self.nav_rejected,
            "mode": self.mode,
            "tracking_error_rad": self.tracking_error_rad,
            "impacts": self.impacts,
            **_vector("dL_B", "Nms", self.dL_B_Nms),
            "swarm_dL_Nms": self.swarm_dL_Nms,
            "cam_fired": self.cam_fired,
            "frame_id": self.frame_id,
            "guide_camera": self.guide_camera,
            "n_los_delivered": self.n_los_delivered,
            "n_los_valid": self.n_los_valid,
            "n_cameras_up": self.n_cameras_up,
            "los_err_rad": self.los_err_rad,
            "att_err_rad": self.att_err_rad,
            "dpu_late_frames": self.dpu_late_frames,
        }


@dataclass(frozen=True, slots=True)
class TimingRecord:
    """Wall-clock cost of one tick by stage [ms] (``timing.csv``; differs between runs)."""

    tick: int
    render_ms: float
    display_ms: float
    dpu_ms: float
    gnc_ms: float
    tick_ms: float
    deadline_missed: bool  # ended after its wall-clock slot, or its frames dropped
    camera_frames: int
    dropped_frames: int = 0  # hil-realtime: frames due but dropped (the tick began late)

    def row(self) -> dict[str, Any]:
        return _flat(self)


def legacy_renames() -> dict[str, str]:
    """Old ``telemetry.csv`` column → current name (tables written before the frame names)."""
    names = {"frame_id": "tick", "cam_frame_id": "frame_id"}
    for a in _AXES:
        names[f"r_{a}_km"] = f"r_BN_N_{a}_km"
        names[f"omega_{a}_rad_s"] = f"omega_BN_B_{a}_rad_s"
        names[f"h_{a}_Nms"] = f"h_B_{a}_Nms"
        names[f"dL_{a}_Nms"] = f"dL_B_{a}_Nms"
        names[f"nav_err_{a}_km"] = f"nav_err_N_{a}_km"
        names[f"nav_sigma_{a}_km"] = f"nav_sigma_N_{a}_km"
    for a in _QUAT:
        names[f"q_{a}"] = f"q_BN_{a}"
    return names


T = TypeVar("T")


def current_columns(cols: Mapping[str, T]) -> dict[str, T]:
    """A table's columns under the current names. An old ``telemetry.csv`` (it has
    ``cam_frame_id``) is renamed by :func:`legacy_renames`; an old ``timing.csv`` (a
    ``frame_id`` that is the tick, next to ``tick_ms``) gets ``tick``; any other table is
    returned as it is."""
    if "cam_frame_id" in cols:
        names = legacy_renames()
        return {names.get(k, k): v for k, v in cols.items()}
    if "tick_ms" in cols and "frame_id" in cols and "tick" not in cols:
        return {("tick" if k == "frame_id" else k): v for k, v in cols.items()}
    return dict(cols)
