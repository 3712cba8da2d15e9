"""The simulated DPU's image processing: one frame in, one telemetry record out.

Per frame (DESIGN.md §5–6): detect and centroid stars (:mod:`stars_detect`), turn them into
undistorted bearings, identify them — by tracking with the prior attitude propagated at the
rate of the last two solutions, falling back to lost-in-space geometric voting
(:mod:`star_id`) — solve the attitude by SVD with its covariance (:mod:`attitude`), step the
lock machine (:mod:`lock`), then find the NSOs and their centre of brightness in the ROI and
the brightest pixel (:mod:`nso`), decide whether they show the nucleus or only coma running
off the field's edge (:func:`nso.classify_view`), step the nucleus tracker through search,
acquisition, track and lost (:class:`lock.NsoTracker`), and update the auto-shutter
(:mod:`shutter`).

A lost-in-space solution counts only with at least ``lis_min_stars`` (4) stars after the
refinement (tracking needs ``min_stars``, 3).

Lost-in-space is rate-limited: after ``lis_backoff_after`` consecutive attempts that had at
least ``min_stars`` detections to vote with and still failed (a coma-bright field at a short
exposure, where every "star" is noise or grain), it is attempted only on every
``lis_backoff_every``-th frame until one succeeds, tracking recovers or :meth:`reset` is
called. Each futile attempt costs ~20 ms at 1024²; the price is an acquisition up to
``lis_backoff_every`` − 1 frames later once real stars reappear. Attempts with fewer
detections cost nothing and are not counted.

Assumptions and limitations: the DPU knows the camera's intrinsics and distortion exactly
(its ground calibration); the attitude is that of the camera frame C; outliers are removed by
one residual-based re-solve; the frame must be full-sensor (the ROI is applied inside).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from dpu_interfaces.sim.attitude import AttitudeSolution, solve_wahba
from dpu_interfaces.sim.lock import LockMachine, LockState, NsoMode, NsoTracker
from dpu_interfaces.sim.nso import (
    BrightestPixel,
    NsoDetection,
    TargetView,
    classify_view,
    detect_nsos,
)
from dpu_interfaces.sim.roi import Roi
from dpu_interfaces.sim.shutter import AutoShutter
from dpu_interfaces.sim.star_id import StarCatalogue, StarIdentifier, bearings_C
from dpu_interfaces.sim.stars_detect import detect_stars
from renderer.scene import NAVCAM, CameraIntrinsics

__all__ = [
    "DpuConfig",
    "DpuInputError",
    "DpuReport",
    "LockState",
    "LockedStar",
    "NsoMode",
    "SimulatedDpu",
    "TargetView",
    "make_processor",
]


class DpuInputError(ValueError):
    """A frame the DPU cannot process (wrong shape or dtype)."""


@dataclass(frozen=True, slots=True)
class LockedStar:
    catalogue_id: int
    x_px: float  # [px] measured centroid
    y_px: float  # [px]
    flux_dn: float  # [DN]


@dataclass(frozen=True, slots=True)
class DpuReport:
    """One telemetry record (DESIGN.md §6)."""

    frame_id: int
    t_mid_ns: int  # [ns] exposure mid-time
    exposure_s: float  # [s]
    gain: float  # [e⁻/DN]
    lock_state: LockState
    q_CN: tuple[float, float, float, float]  # scalar last; identity when not valid
    q_valid: bool
    q_cov_rad2: tuple[tuple[float, float, float], ...]  # 3×3, rotation vector in C [rad²]
    stars: tuple[LockedStar, ...]
    nsos: tuple[NsoDetection, ...]  # brightest first
    brightest: BrightestPixel
    view: TargetView = TargetView.NONE  # nucleus, coma only, or nothing in the ROI
    nso_mode: NsoMode = NsoMode.TRACK  # the nucleus tracker after this frame


@dataclass(frozen=True, slots=True)
class DpuConfig:
    intrinsics: CameraIntrinsics = NAVCAM
    psf_sigma_px: float = 0.8  # [px] expected PSF σ (centroid window)
    star_k_sigma: float = 5.0
    nso_k_sigma: float = 5.0
    nso_peak_fraction: float = 0.0  # NSO threshold as a fraction of the peak (0: k σ only)
    gain_e_per_dn: float = 25.0  # [e⁻/DN]
    bias_dn: float = 50.0  # [DN] for the shutter's peak level
    track_gate_rad: float = 3e-3  # matching gate around predicted star directions
    refine_gate_px: float = 3.0  # gate after a lost-in-space solution
    lis_eps_rad: float = 3e-5  # [rad] pair-angle tolerance of the voting (6″)
    lis_max_stars: int = 10  # brightest detections used by lost-in-space
    min_stars: int = 3
    # Lost-in-space must agree on one more star than tracking: three stars always make some
    # triangle that matches a catalogue triangle within the voting's tolerance, and with a few
    # spurious detections (a NAVCAM under the coma) such matches were accepted as attitudes
    # 90–160° off (Mortari's pyramid: the fourth star confirms the triangle).
    lis_min_stars: int = 4
    max_residual_px: float = 2.0  # [px] larger residual: a mismatch
    outlier_sigma: float = 5.0  # residual / σ above this: an outlier
    centroid_floor_px: float = 0.02  # floor of the per-star σ used to weight Wahba
    max_coast_frames: int = 2
    nso_edge_margin_px: float = 2.0  # peak this close to the ROI's edge: coma only
    nso_confirm_frames: int = 2  # frames with the nucleus before it is tracked
    nso_max_lost_frames: int = 5  # frames without it before the tracker searches again
    lis_backoff_after: int = 3  # consecutive futile lost-in-space attempts before backing off
    lis_backoff_every: int = 5  # then one attempt every this many frames (1: every frame)
    roi: Roi | None = None
    shutter: AutoShutter = field(default_factory=AutoShutter)
    initial_exposure_s: float = 0.1


def _q_tuple(q: NDArray[np.float64]) -> tuple[float, float, float, float]:
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


class SimulatedDpu:
    """Stateful processor: call :meth:`process` once per frame, :meth:`reset` to re-acquire."""

    def __init__(self, catalogue: StarCatalogue, config: DpuConfig = DpuConfig()) -> None:
        self.config = config
        cam = config.intrinsics
        diag_rad = float(np.hypot(cam.width_px, cam.height_px)) * cam.ifov_rad
        self._identifier = StarIdentifier(
            catalogue,
            diag_rad * 1.02,
            eps_rad=config.lis_eps_rad,
            max_lis_stars=config.lis_max_stars,
        )
        self._catalogue = catalogue
        self.roi = config.roi
        self.reset()

    def reset(self) -> None:
        """Forget the attitude history and lock; the next frame runs lost-in-space."""
        self._lock = LockMachine(max_coast_frames=self.config.max_coast_frames)
        self._nso = NsoTracker(
            confirm_frames=self.config.nso_confirm_frames,
            max_lost_frames=self.config.nso_max_lost_frames,
        )
        self._history: list[tuple[int, NDArray[np.float64]]] = []
        self.next_exposure_s = self.config.initial_exposure_s
        self._lis_failures = 0  # consecutive futile lost-in-space attempts
        self._lis_skipped = 0  # frames skipped since the last attempt
        self.lis_attempts = 0  # lost-in-space runs since reset (for diagnostics)

    def set_roi(self, roi: Roi | None) -> None:
        """Telecommanded NSO region of interest (None: the full frame)."""
        cam = self.config.intrinsics
        self.roi = None if roi is None else roi.check_inside(cam.width_px, cam.height_px)

    def _check_image(self, image: NDArray[Any]) -> NDArray[Any]:
        cam = self.config.intrinsics
        arr = np.asarray(image)
        if arr.shape != (cam.height_px, cam.width_px) or arr.dtype.kind not in "uf":
            raise DpuInputError(
                f"the DPU expected a ({cam.height_px}, {cam.width_px}) image of unsigned "
                f"integers or floats [DN]; got shape {arr.shape}, dtype {arr.dtype}"
            )
        return arr

    def _predicted_dcm(self, t_ns: int) -> NDArray[np.float64] | None:
        if not self._history:
            return None
        t1, d1 = self._history[-1]
        if len(self._history) < 2:
            return d1
        t0, d0 = self._history[-2]
        rotvec = Rotation.from_matrix(d1 @ d0.T).as_rotvec()
        step = rotvec * ((t_ns - t1) / (t1 - t0)) if t1 != t0 else np.zeros(3)
        return Rotation.from_rotvec(step).as_matrix() @ d1

    def _solve(
        self,
        b: NDArray[np.float64],
        sigma: NDArray[np.float64],
        meas: NDArray[np.int64],
        cat: NDArray[np.int64],
    ) -> tuple[AttitudeSolution, NDArray[np.int64], NDArray[np.int64]] | None:
        cfg = self.config
        limit = cfg.max_residual_px * cfg.intrinsics.ifov_rad
        while meas.size >= cfg.min_stars:
            sol = solve_wahba(b[meas], self._catalogue.u_N[cat], sigma[meas])
            # Drop the worst star while any is an outlier, absolutely (a mismatch) or in
            # units of its own σ (a blend or a cosmic ray on a star), then re-solve.
            score = np.maximum(
                sol.residuals_rad / limit, sol.residuals_rad / (cfg.outlier_sigma * sigma[meas])
            )
            worst = int(np.argmax(score))
            if score[worst] <= 1.0:
                return sol, meas, cat
            keep = np.arange(meas.size) != worst
            meas, cat = meas[keep], cat[keep]
        return None

    def _identify(
        self, b: NDArray[np.float64], sigma: NDArray[np.float64], t_ns: int
    ) -> tuple[AttitudeSolution, NDArray[np.int64], NDArray[np.int64]] | None:
        cfg = self.config
        prior = self._predicted_dcm(t_ns) if self._lock.use_prior else None
        if prior is not None:
            result = self._solve(b, sigma, *self._identifier.track(b, prior, cfg.track_gate_rad))
            if result is not None:
                return result
        if not self._lis_due(b.shape[0]):
            return None
        self.lis_attempts += 1
        result = self._solve(b, sigma, *self._identifier.lost_in_space(b))
        if result is not None:
            # Pick up every other catalogue star with the voting's attitude, then re-solve.
            gate = cfg.refine_gate_px * cfg.intrinsics.ifov_rad
            refined = self._solve(b, sigma, *self._identifier.track(b, result[0].dcm_CN, gate))
            result = refined or result
            if result[1].size < cfg.lis_min_stars:
                result = None
        if result is not None:
            self._lis_failures = self._lis_skipped = 0
        elif b.shape[0] >= cfg.min_stars:
            self._lis_failures += 1
        return result

    def _lis_due(self, n_bearings: int) -> bool:
        """Whether lost-in-space runs on this frame (the back-off in the module doc)."""
        cfg = self.config
        if n_bearings < cfg.min_stars or self._lis_failures < cfg.lis_backoff_after:
            return True
        self._lis_skipped += 1
        if self._lis_skipped < cfg.lis_backoff_every:
            return False
        self._lis_skipped = 0
        return True

    def process(
        self, frame_id: int, image: NDArray[Any], t_mid_ns: int, exposure_s: float | None = None
    ) -> DpuReport:
        """Process one full-sensor frame [DN] exposed for ``exposure_s`` (default: the
        exposure this DPU's shutter commanded last)."""
        cfg = self.config
        img = self._check_image(image)
        exp_s = self.next_exposure_s if exposure_s is None else float(exposure_s)
        det = detect_stars(img, cfg.psf_sigma_px, cfg.star_k_sigma, cfg.gain_e_per_dn)
        b = bearings_C(det.x_px, det.y_px, cfg.intrinsics)
        sigma_px = np.maximum(
            np.sqrt(2.0) * cfg.psf_sigma_px / np.maximum(det.snr, 1e-3), cfg.centroid_floor_px
        )
        result = self._identify(b, sigma_px * cfg.intrinsics.ifov_rad, int(t_mid_ns))
        self._lock = self._lock.step(result is not None)
        stars: tuple[LockedStar, ...] = ()
        if result is not None:
            sol, meas, cat = result
            self._history = [*self._history[-1:], (int(t_mid_ns), sol.dcm_CN)]
            q, valid, cov = _q_tuple(sol.q_CN), True, sol.cov_rad2
            stars = tuple(
                LockedStar(
                    int(self._catalogue.ids[c]),
                    float(det.x_px[i]),
                    float(det.y_px[i]),
                    float(det.flux_dn[i]),
                )
                for i, c in zip(meas, cat, strict=True)
            )
        else:
            q, valid, cov = (0.0, 0.0, 0.0, 1.0), False, np.full((3, 3), np.inf)
            if self._lock.state is not LockState.TRACK:
                self._history = []
        star_xy = np.array([[s.x_px, s.y_px] for s in stars]).reshape(-1, 2)
        nsos, brightest = detect_nsos(
            img, self.roi, cfg.nso_k_sigma, gain_e_per_dn=cfg.gain_e_per_dn, exclude_xy_px=star_xy,
            peak_fraction=cfg.nso_peak_fraction,
        )
        cam = cfg.intrinsics
        view = classify_view(
            nsos, self.roi or Roi(0, 0, cam.width_px, cam.height_px), cfg.nso_edge_margin_px
        )
        self._nso = self._nso.step(view is TargetView.NUCLEUS)
        full_scale = 2**cfg.intrinsics.adc_bits - 1 - cfg.bias_dn
        peak = (brightest.value_dn - cfg.bias_dn) / full_scale
        self.next_exposure_s = cfg.shutter.next_exposure_s(exp_s, peak)
        return DpuReport(
            frame_id=int(frame_id),
            t_mid_ns=int(t_mid_ns),
            exposure_s=exp_s,
            gain=cfg.gain_e_per_dn,
            lock_state=self._lock.state,
            q_CN=q,
            q_valid=valid,
            q_cov_rad2=tuple(tuple(float(c) for c in row) for row in cov),
            stars=stars,
            nsos=tuple(nsos),
            brightest=brightest,
            view=view,
            nso_mode=self._nso.mode,
        )


def make_processor(
    catalogue_u_N: NDArray[np.float64],
    catalogue_ids: NDArray[np.int64],
    catalogue_mags: NDArray[np.float64],
    **config: Any,
) -> SimulatedDpu:
    """A :class:`SimulatedDpu` from catalogue arrays and :class:`DpuConfig` keyword options."""
    catalogue = StarCatalogue(
        np.asarray(catalogue_u_N, dtype=np.float64),
        np.asarray(catalogue_ids, dtype=np.int64),
        np.asarray(catalogue_mags, dtype=np.float64),
    )
    return SimulatedDpu(catalogue, DpuConfig(**config))
