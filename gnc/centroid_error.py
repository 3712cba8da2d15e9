"""Centroid error model: the bias and scatter of the DPU's centre of brightness (CoB)
against the true nucleus centre, as functions of range, phase angle and activity.

The CoB of a phase-lit nucleus sits on its lit side. For a disc of angular radius R/ρ (ρ the
range) lit at phase angle α, the lit part is the half disc on the Sun's side plus (α < 90°)
or minus (α > 90°) a half ellipse of semi-axis R cos α, whose area centroid is
(4/3π)(1 − cos α) R from the centre (first moments of the half disc and half ellipse); a
limb-darkened surface moves the centroid further out, so

    b_nucleus = k_n (1 − cos α) R / ρ          [rad]   (k_n = 4/3π = 0.42 for a flat disc)

The coma adds the sunward asymmetry of its density (1 + K1 cos θ) above the detection
threshold; projected on the image it scales with sin α, and for a 1/ρ coma whose extent above
a threshold is fixed in angle it does not depend on range:

    b_coma = k_c · activity · sin α            [rad]

Scatter (white from frame to frame) and the sub-pixel-phase bias of a centroid (≈ 1/√12 px
for a target of a few pixels, persistent while the target drifts slowly across a pixel) are
in pixels: σ_scatter = ``scatter_px`` · IFOV, σ_floor = ``floor_px`` · IFOV.

Calibration (:meth:`CentroidErrorModel.fit`): least squares on the DPU benchmark's CoB table
(``benchmarks/dpu_accuracy.py``, ``cob_error`` in ``benchmarks/results/dpu_accuracy.json``:
a 2 km Lommel–Seeliger sphere at α = 90°, 512² NAVCAM, 10³–10⁵ km, activity 0–150 %): k_n
from the inactive rows (b ρ / R = 0.57, 0.54, 0.56 at 10⁵, 10⁴, 10³ km: the 1/ρ law holds to
3 %), k_c from the active rows after the nucleus term is taken off, as the median of
b_coma / activity (the rows scatter by 3× about it: the benchmark's full-frame detection sets
its threshold from one exposure per row). :data:`DPU_BENCHMARK` holds the fitted values.

The bias is a first-order Gauss–Markov process for the filter (gnc.filter.gm_transition):
σ from this model at the estimated geometry, correlation time τ = ρ / |v_rel| (the time in
which the viewing geometry — phase angle and the image's sunward direction — turns by a
radian: 14 s at closest approach of a 70 km/s, 1000 km fly-by, 67 s at 15 km/s).

Assumptions and limitations: the nucleus term assumes a convex, roughly round nucleus (R its
equal-volume radius; a bilobed shape adds a shape term the model does not know); the coma
term is fitted at one K1 (0.7) and one Afρ per activity, and the benchmark's table detects the
NSO with a σ-only threshold (``detect_nsos``'s default ``peak_fraction`` = 0) that lets the
whole asymmetric coma into the CoB. The DPU in the closed loop thresholds at 25 % of the peak
as well (README, notes), which keeps the coma out while the nucleus is resolved: there the
coma term is not seen and the CoB error past closest approach follows the nucleus term (262
vs 261 and 323 vs 331 µrad at CA + 4 s and + 6 s in a 128² run of the demo's geometry), so the
loop's model :data:`IN_LOOP` has ``coma_weight`` = 0. While the nucleus spans a pixel or two,
though, its peak no longer dominates the coma around it and part of the coma's asymmetry
comes back into the CoB (gnc issue #21: 0.8 px sunward at 5000 km in a 128² run at 70 km/s,
1.4 px at 3000–4000 km past CA, against a 0.3 px floor). The share of the coma term that
enters is modelled as

    w = min(1, coma_weight + k_u / (n_px · Φ_LS(α))),     n_px = 2R / (ρ · IFOV)

with n_px the nucleus's diameter in pixels and Φ_LS the disc-integrated Lommel–Seeliger phase
function (:func:`lommel_seeliger_phase`, the nucleus's brightness against the coma's);
``unresolved_k`` = k_u = 0.16 fits the shares measured in that run on both branches of the
fly-by (α = 41–49° before CA, 83–106° after; 0.13–0.19 in 7.5 s windows, 0.93–1.9 px:
``benchmarks/nav_consistency.py --keep``). The disc-integrated brightness with the
renderer's linear phase coefficient would predict a steeper phase law than the runs show:
the DPU's threshold is relative to the peak, so the coma's share is not proportional to the
contrast; k_u is an empirical fit at one activity and Afρ (the close scene's: 1, 1000 cm).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DPU_BENCHMARK",
    "IN_LOOP",
    "CentroidErrorModel",
    "lommel_seeliger_phase",
    "phase_angle_rad",
]


def phase_angle_rad(r_BN_N_km: ArrayLike, s_hat_N: ArrayLike) -> float:
    """Sun–nucleus–spacecraft angle α = arccos(ŝ · r̂) (r̂ nucleus → spacecraft)."""
    r = np.asarray(r_BN_N_km, dtype=np.float64)
    s = np.asarray(s_hat_N, dtype=np.float64)
    c = float(r @ s / (np.linalg.norm(r) * np.linalg.norm(s)))
    return math.acos(max(-1.0, min(1.0, c)))


def lommel_seeliger_phase(phase_rad: float) -> float:
    """Disc-integrated phase function of a Lommel–Seeliger sphere, 1 at opposition:
    Φ(α) = 1 − sin(α/2) tan(α/2) ln cot(α/4) (Lumme & Bowell 1981; Fairbairn 2005, eq. 24),
    0 at α = π."""
    a = min(max(float(phase_rad), 0.0), math.pi)
    if a < 1e-9:
        return 1.0
    if a > math.pi - 1e-9:
        return 0.0
    return 1.0 - math.sin(a / 2) * math.tan(a / 2) * math.log(1.0 / math.tan(a / 4))


@dataclass(frozen=True, slots=True)
class CentroidErrorModel:
    """CoB bias and scatter (module docstring); angles in rad, ranges in km."""

    k_nucleus: float  # [-] nucleus photocentre offset in units of (1 − cos α) R/ρ
    k_coma: float  # [rad] coma asymmetry offset per unit activity at α = 90°
    scatter_px: float = 0.3  # [px] white scatter (≈ 1/√12 px of pixel quantisation)
    floor_px: float = 0.3  # [px] sub-pixel-phase bias, persistent
    coma_weight: float = 1.0  # [-] share of the coma term applied
    unresolved_k: float = 0.0  # [px] coma share regained by a small nucleus (docstring)

    def __post_init__(self) -> None:
        for name in ("k_nucleus", "k_coma", "scatter_px", "floor_px", "coma_weight",
                     "unresolved_k"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"CentroidErrorModel.{name} must be finite and ≥ 0, got {v}")

    def bias_rad(
        self, range_km: float, phase_rad: float, activity: float, R_nucleus_km: float,
        ifov_rad: float,
    ) -> float:
        """1σ of the CoB bias [rad]: nucleus, coma and sub-pixel terms in quadrature."""
        b_n = self.k_nucleus * (1.0 - math.cos(phase_rad)) * R_nucleus_km / range_km
        w = self.coma_share(range_km, phase_rad, R_nucleus_km, ifov_rad)
        b_c = w * self.k_coma * activity * math.sin(phase_rad)
        return math.sqrt(b_n * b_n + b_c * b_c + (self.floor_px * ifov_rad) ** 2)

    def coma_share(
        self, range_km: float, phase_rad: float, R_nucleus_km: float, ifov_rad: float
    ) -> float:
        """Share w of the coma term in the CoB: ``coma_weight`` plus what a nucleus of
        n_px = 2R/(ρ·IFOV) pixels lets back in, k_u / (n_px Φ_LS(α)), at most 1."""
        if self.unresolved_k == 0.0:
            return min(1.0, self.coma_weight)
        n_px = 2.0 * R_nucleus_km / (range_km * ifov_rad)
        lit = n_px * lommel_seeliger_phase(phase_rad)
        return 1.0 if lit <= 0 else min(1.0, self.coma_weight + self.unresolved_k / lit)

    def scatter_rad(self, ifov_rad: float) -> float:
        """1σ per axis of the white part [rad]."""
        return self.scatter_px * ifov_rad

    def los_fields(
        self, r_BN_N_km: ArrayLike, v_BN_N_km_s: ArrayLike, s_hat_N: ArrayLike,
        activity: float, R_nucleus_km: float, ifov_rad: float,
    ) -> dict[str, float]:
        """The error fields of a gnc.filter.LosMeasurement at the estimated geometry:
        ``sigma_rad`` (white), ``bias_sigma_rad`` and ``bias_tau_s``."""
        r = np.asarray(r_BN_N_km, dtype=np.float64)
        rng = float(np.linalg.norm(r))
        alpha = phase_angle_rad(r, s_hat_N)
        speed = float(np.linalg.norm(np.asarray(v_BN_N_km_s, dtype=np.float64)))
        return {
            "sigma_rad": self.scatter_rad(ifov_rad),
            "bias_sigma_rad": self.bias_rad(rng, alpha, activity, R_nucleus_km, ifov_rad),
            "bias_tau_s": self.tau_s(rng, speed),
        }

    @staticmethod
    def tau_s(range_km: float, speed_km_s: float) -> float:
        """Correlation time of the bias [s]: ρ / |v| (module docstring)."""
        return range_km / max(speed_km_s, 1e-9)

    @classmethod
    def fit(
        cls, rows: Sequence[dict[str, Any]], ifov_rad: float, R_nucleus_km: float,
        phase_rad: float = math.pi / 2,
    ) -> CentroidErrorModel:
        """Fit k_n and k_c to a CoB table (rows with ``range_km``, ``activity_pct``,
        ``cob_error_px``) taken at one phase angle with a nucleus of radius R."""
        rng = np.array([r["range_km"] for r in rows], dtype=np.float64)
        act = np.array([r["activity_pct"] for r in rows], dtype=np.float64) / 100.0
        b = np.array([r["cob_error_px"] for r in rows], dtype=np.float64) * ifov_rad
        ok = np.isfinite(b)
        if not np.any(ok & (act == 0)) or not np.any(ok & (act > 0)):
            raise ValueError("the CoB table needs rows at activity 0 and above 0")
        geo = (1.0 - math.cos(phase_rad)) * R_nucleus_km / rng
        inactive = ok & (act == 0)
        # least squares through the origin: b = k_n · geo
        k_n = float(np.sum(b[inactive] * geo[inactive]) / np.sum(geo[inactive] ** 2))
        active = ok & (act > 0)
        coma = np.sqrt(np.maximum(b[active] ** 2 - (k_n * geo[active]) ** 2, 0.0))
        k_c = float(np.median(coma / (act[active] * math.sin(phase_rad))))
        return cls(k_nucleus=k_n, k_coma=k_c)

    @classmethod
    def from_dpu_benchmark(cls, path: str | Path) -> CentroidErrorModel:
        """Fit to the ``cob_error`` table of a ``dpu_accuracy.json`` (the benchmark's 512²
        NAVCAM, 5° field; 2 km sphere; α = 90°)."""
        data = json.loads(Path(path).read_text())
        cob = data.get("cob_error", {})
        if cob.get("status") != "ok":
            raise ValueError(f"{path}: cob_error has no table (status {cob.get('status')!r})")
        ifov = math.radians(5.0) / int(cob["image_px"])
        return cls.fit(cob["rows"], ifov, R_nucleus_km=2.0)


# Fitted by CentroidErrorModel.from_dpu_benchmark("benchmarks/results/dpu_accuracy.json")
# (tests/test_gnc_centroid_error.py checks that the fit gives these).
DPU_BENCHMARK = CentroidErrorModel(k_nucleus=0.5626, k_coma=2.320e-3)
# What the closed loop uses: the coma term off while the nucleus is resolved, coming back
# as it shrinks to a pixel or two (module docstring, limitations).
IN_LOOP = CentroidErrorModel(k_nucleus=DPU_BENCHMARK.k_nucleus, k_coma=DPU_BENCHMARK.k_coma,
                             coma_weight=0.0, unresolved_k=0.16)
