"""Run metrics from a telemetry table: the numbers a review board asks for.

- angular errors α (camera x) and β (camera y) of the measured centre of brightness (CoB)
  and of the brightest rendered pixel against the true nucleus centre, their mean, σ and
  RMS over the run and near closest approach (range below twice the minimum), and the
  power spectral density of the CoB error (Welch, ``scipy.signal.welch``);
- the shutter's exposure near closest approach;
- lock fraction (frames whose telemetry reports the comet: NSO or full lock);
- time to reacquire after each scripted kick: from the kick to the first frame that starts
  ``hold_s`` of tracking with the boresight within ``reacquired_below_rad`` of the nucleus;
- navigation error at the end and its worst 3σ consistency;
- the response to one kick against a control run (the same scenario and seed without it,
  :func:`kick_response`): time without a nucleus lock the control had, time from the kick
  until the run is re-locked and points within a threshold of the control's pointing for
  ``hold_s``, and the peak errors.

Several cameras: the camera statistics above are of the first camera's frames (the rows of
``telemetry.csv`` where it exposed); :func:`camera_metrics` gives each camera's own from its
table (``cameras/<name>.csv``): CoB error (and how often it stays inside the nucleus), the
error of the LOS it delivered to the filter (over the run and near closest approach), its
DPU's attitude error (RMS, median, 90th percentile), lock fractions; the fused estimate's
LOS error (the filter's nucleus direction against the truth, over the run and near closest
approach) and the attitude estimate's error come from the loop table.

Assumptions and limitations: frames without a CoB are left out of the CoB statistics (they
count against the lock fraction); the Welch PSD treats the valid frames as evenly spaced,
which holds while the lock is kept.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray
from scipy.signal import welch
from scipy.spatial.transform import Rotation

from harness.orchestrator.records import current_columns

__all__ = [
    "NUCLEUS_LOCK_STATES",
    "KickResponse",
    "RunMetrics",
    "camera_metrics",
    "compute_metrics",
    "kick_response",
    "reacquisition_times",
    "table_arrays",
    "welch_psd",
]

F64 = NDArray[np.float64]
_URAD = 1e6
# lock states that carry a nucleus line of sight (dpu_interfaces.protocol.messages.NUCLEUS_LOCKS)
NUCLEUS_LOCK_STATES = ("NSO_LOCKED", "FULL_LOCK")


def table_arrays(cols: dict[str, list[str]]) -> dict[str, NDArray]:
    """CSV columns (strings) → numpy arrays (float where possible), under the current column
    names (a table written before the frame-named columns is renamed,
    harness.orchestrator.records.current_columns)."""
    out: dict[str, NDArray] = {}
    for k, v in current_columns(cols).items():
        try:
            out[k] = np.array([float(x) for x in v], dtype=np.float64)
        except ValueError:
            out[k] = np.array(v, dtype=object)
    return out


@dataclass(frozen=True, slots=True)
class RunMetrics:
    values: dict[str, float]

    def __getitem__(self, key: str) -> float:
        return self.values[key]


def _rms(x: F64) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def reacquisition_times(
    t_s: F64,
    boresight_error_rad: F64,
    mode: NDArray,
    kick_times_s: Sequence[float],
    reacquired_below_rad: float = math.radians(0.1),
    hold_s: float = 1.0,
) -> list[float]:
    """Seconds from each kick to the start of the first ``hold_s`` of good tracking (NaN: never)."""
    good = (boresight_error_rad < reacquired_below_rad) & (mode == "track")
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
    need = max(1, int(round(hold_s / dt)))
    out = []
    for tk in kick_times_s:
        idx = np.flatnonzero(t_s > tk)
        found = math.nan
        run = 0
        for i in idx:
            run = run + 1 if good[i] else 0
            if run >= need:
                found = float(t_s[i - need + 1] - tk)
                break
        out.append(found)
    return out


def compute_metrics(
    tel: dict[str, NDArray],
    camera_rate_hz: float,
    kick_times_s: Sequence[float] = (),
    packets_lost: int = 0,
) -> RunMetrics:
    """All run metrics from the telemetry arrays (see :func:`table_arrays`; old or current
    column names)."""
    tel = current_columns(tel)
    t = tel["t_s"]
    if t.size == 0:
        return RunMetrics({"frames": 0.0})
    loop = tel
    if "cam_fired" in tel:
        fired = tel["cam_fired"] > 0.5
        tel = {k: v[fired] for k, v in tel.items()}
        if tel["t_s"].size == 0:
            return RunMetrics({"frames": 0.0})
    a, b = tel["cob_alpha_rad"], tel["cob_beta_rad"]
    valid = np.isfinite(a) & np.isfinite(b)
    err = np.hypot(a, b)
    rng = tel["range_km"]
    close = rng < 2.0 * float(np.min(rng))
    ab, bb = tel["bright_alpha_rad"], tel["bright_beta_rad"]
    v: dict[str, float] = {
        "frames": float(t.size),
        "cob_valid_fraction": float(np.mean(valid)),
        "cob_error_rms_urad": _rms(err[valid]) * _URAD,
        "cob_error_close_urad": _rms(err[valid & close]) * _URAD,
        "cob_error_max_urad": float(np.max(err[valid])) * _URAD if valid.any() else math.nan,
        "cob_error_alpha_mean_urad": float(np.mean(a[valid])) * _URAD if valid.any() else math.nan,
        "cob_error_beta_mean_urad": float(np.mean(b[valid])) * _URAD if valid.any() else math.nan,
        "cob_error_alpha_std_urad": float(np.std(a[valid])) * _URAD if valid.any() else math.nan,
        "cob_error_beta_std_urad": float(np.std(b[valid])) * _URAD if valid.any() else math.nan,
        "bright_error_rms_urad": _rms(np.hypot(ab, bb)) * _URAD,
        "boresight_error_max_deg": math.degrees(float(np.max(loop["boresight_error_rad"]))),
        "boresight_error_close_deg": math.degrees(
            float(np.max(loop["boresight_error_rad"][loop["range_km"] < 2.0 * float(np.min(rng))]))
        ),
        "shutter_exposure_close_ms": float(np.median(tel["exposure_s"][close])) * 1e3,
        "lock_fraction": float(np.mean(np.isin(tel["lock_state"], NUCLEUS_LOCK_STATES))),
        "star_lock_fraction": float(np.mean(tel["q_dpu_valid"] > 0.5)),
        "nav_err_final_km": float(loop["nav_err_km"][-1]),
        "nav_rejected": float(loop["nav_rejected"][-1]),
        "impacts": float(np.sum(loop["impacts"])),
        "packets_lost": float(packets_lost),
    }
    if "los_err_rad" in loop:
        v["fused_los_error_rms_urad"] = _rms(loop["los_err_rad"]) * _URAD
        loop_close = loop["range_km"] < 2.0 * float(np.min(rng))
        v["fused_los_error_close_urad"] = _rms(loop["los_err_rad"][loop_close]) * _URAD
    if "att_err_rad" in loop and np.isfinite(loop["att_err_rad"]).any():
        att = loop["att_err_rad"][np.isfinite(loop["att_err_rad"])]
        v["attitude_error_rms_arcsec"] = math.degrees(_rms(att)) * 3600.0
    sig = np.stack([loop[f"nav_sigma_N_{c}_km"] for c in "xyz"], 1)
    e = np.stack([loop[f"nav_err_N_{c}_km"] for c in "xyz"], 1)
    v["nav_err_over_sigma_max"] = float(np.max(np.abs(e) / sig))
    f, pa, pb = welch_psd(tel, camera_rate_hz)
    v["cob_error_psd_peak_urad2_hz"] = float(np.max((pa + pb)[1:])) if f.size > 1 else math.nan
    if kick_times_s:
        times = reacquisition_times(t, loop["boresight_error_rad"], loop["mode"], kick_times_s)
        ok = [x for x in times if math.isfinite(x)]
        v["reacquired"] = float(len(ok) == len(times))
        v["reacquisition_time_s"] = max(ok) if len(ok) == len(times) else math.nan
    return RunMetrics(v)


def camera_metrics(
    cam: dict[str, NDArray], name: str, nucleus_radius_km: float | None = None
) -> dict[str, float]:
    """One camera's statistics from its table, keyed ``<name>.<metric>``.

    The DPU attitude error is also given as its median and 90th percentile over the frames
    with a solution: a rare false star identification (tens of degrees off) dominates the
    RMS while the filter gates it out. With ``nucleus_radius_km`` (the equal-volume radius),
    ``cob_inside_nucleus_fraction`` is the fraction of valid CoBs closer to the true centre
    than the nucleus's angular radius R/range — the seed paper's criterion.
    """
    n = cam["t_s"].size
    if n == 0:
        return {f"{name}.frames": 0.0}
    up = np.array([str(x) == "" for x in cam["failed"]]) if "failed" in cam else np.ones(n, bool)
    a, b = cam["cob_alpha_rad"], cam["cob_beta_rad"]
    valid = np.isfinite(a) & np.isfinite(b)
    err = np.hypot(a, b)
    rng = cam["range_km"]
    close = rng < 2.0 * float(np.min(rng))  # as compute_metrics: range below twice the minimum
    los_all = cam["los_err_rad"]
    los = los_all[np.isfinite(los_all)]
    los_close = los_all[np.isfinite(los_all) & close]
    att = np.degrees(cam["dpu_att_err_rad"][np.isfinite(cam["dpu_att_err_rad"])]) * 3600.0
    lock = np.isin(cam["lock_state"], NUCLEUS_LOCK_STATES)
    v = {
        "frames": float(n),
        "frames_up": float(np.sum(up)),
        "cob_valid_fraction": float(np.mean(valid[up])) if up.any() else 0.0,
        "cob_error_rms_urad": _rms(err[valid]) * _URAD,
        "cob_error_max_urad": float(np.max(err[valid])) * _URAD if valid.any() else math.nan,
        "los_error_rms_urad": _rms(los) * _URAD,
        "los_error_close_urad": _rms(los_close) * _URAD,
        "dpu_attitude_solutions": float(att.size),
        "dpu_attitude_error_rms_arcsec": _rms(att),
        "dpu_attitude_error_median_arcsec": float(np.median(att)) if att.size else math.nan,
        "dpu_attitude_error_p90_arcsec": float(np.percentile(att, 90)) if att.size else math.nan,
        "nso_lock_fraction": float(np.mean(lock[up])) if up.any() else 0.0,
        "star_lock_fraction": float(np.mean(cam["q_dpu_valid"][up] > 0.5)) if up.any() else 0.0,
    }
    if nucleus_radius_km is not None:
        inside = err[valid] < nucleus_radius_km / rng[valid]
        v["cob_inside_nucleus_fraction"] = float(np.mean(inside)) if valid.any() else math.nan
    return {f"{name}.{k}": x for k, x in v.items()}


def welch_psd(tel: dict[str, NDArray], camera_rate_hz: float) -> tuple[F64, F64, F64]:
    """(f [Hz], PSD α, PSD β [µrad²/Hz]) of the CoB error, for the report."""
    a, b = tel["cob_alpha_rad"], tel["cob_beta_rad"]
    valid = np.isfinite(a) & np.isfinite(b)
    if valid.sum() < 16:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    nper = int(min(256, valid.sum()))
    f, pa = welch(a[valid] * _URAD, fs=camera_rate_hz, nperseg=nper)
    _, pb = welch(b[valid] * _URAD, fs=camera_rate_hz, nperseg=nper)
    return f, pa, pb


@dataclass(frozen=True, slots=True)
class KickResponse:
    """One kick's effect, isolated by the control run (see :func:`kick_response`)."""

    lock_lost_s: float  # [s] camera frames after the kick without the nucleus lock the control had
    reacquisition_time_s: float  # [s] kick → re-locked and on the control's pointing (NaN: never)
    peak_boresight_error_deg: float  # [deg] largest boresight–nucleus angle after the kick
    peak_pointing_offset_deg: float  # [deg] largest attitude difference to the control run
    reacquired: bool  # reacquisition_time_s finite and within the limit

    def as_metrics(self) -> dict[str, float]:
        """Every field by its name, the flag as 0.0/1.0 (campaign metrics are numbers)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return values | {"reacquired": float(self.reacquired)}


def _attitude_angle_rad(a: dict[str, NDArray], b: dict[str, NDArray]) -> F64:
    qa = np.stack([a[f"q_BN_{c}"] for c in "xyzw"], 1)
    qb = np.stack([b[f"q_BN_{c}"] for c in "xyzw"], 1)
    return (Rotation.from_quat(qa) * Rotation.from_quat(qb).inv()).magnitude()


def kick_response(
    kicked: dict[str, NDArray],
    control: dict[str, NDArray],
    t_kick_s: float,
    within_rad: float = math.radians(0.05),
    hold_s: float = 1.0,
    limit_s: float = math.inf,
) -> KickResponse:
    """The kick's effect on a run, measured against the same run without it.

    Both tables are loop telemetry (:func:`table_arrays`) of the same scenario and seed, so
    they share their time grid (checked). The pointing difference is the full attitude angle
    between the two bodies (|rotvec(q_kicked ⊗ q_control⁻¹)|, an upper bound of the
    boresights' angle). Lock: a camera frame whose lock state is a nucleus lock
    (:data:`NUCLEUS_LOCK_STATES`). ``lock_lost_s``: camera frames after the kick that the
    control had locked and the kicked run had not, times the frame period.
    ``reacquisition_time_s``: from the kick to the start of the first ``hold_s`` in which
    every camera frame is nucleus-locked and every tick is within ``within_rad`` of the
    control's attitude. ``reacquired``: that happened, within ``limit_s`` of the kick.
    """
    tk, tc = kicked["t_s"], control["t_s"]
    if tk.shape != tc.shape or not np.array_equal(tk, tc):
        raise ValueError(
            f"kick_response expected the kicked and control runs on one time grid; got "
            f"{tk.size} and {tc.size} ticks ({tk[:1]}…{tk[-1:]} vs {tc[:1]}…{tc[-1:]} s)"
        )
    after = tk > t_kick_s
    if not after.any():
        raise ValueError(f"the kick at t = {t_kick_s} s is after the run's last tick {tk[-1]} s")
    fired = kicked["cam_fired"] > 0.5 if "cam_fired" in kicked else np.ones(tk.size, bool)
    lock_k = np.isin(kicked["lock_state"], NUCLEUS_LOCK_STATES)
    lock_c = np.isin(control["lock_state"], NUCLEUS_LOCK_STATES)
    t_cam = tk[fired]
    period = float(np.median(np.diff(t_cam))) if t_cam.size > 1 else 0.0
    lost = fired & after & lock_c & ~lock_k
    offset = _attitude_angle_rad(kicked, control)
    good = (offset < within_rad) & (lock_k | ~fired)
    dt = float(np.median(np.diff(tk))) if tk.size > 1 else 1.0
    need = max(1, int(round(hold_s / dt)))
    reacq = math.nan
    run = 0
    for i in np.flatnonzero(after):
        run = run + 1 if good[i] else 0
        if run >= need:
            reacq = float(tk[i - need + 1] - t_kick_s)
            break
    return KickResponse(
        lock_lost_s=float(np.sum(lost)) * period,
        reacquisition_time_s=reacq,
        peak_boresight_error_deg=math.degrees(float(np.max(kicked["boresight_error_rad"][after]))),
        peak_pointing_offset_deg=math.degrees(float(np.max(offset[after]))),
        reacquired=bool(math.isfinite(reacq) and reacq <= limit_s),
    )
