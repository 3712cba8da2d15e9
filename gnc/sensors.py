"""Sensor models: gyro, star-tracker attitude and the nucleus line of sight, with latency.

Gyro (IEEE Std 952 terms; Crassidis & Junkins 2012, §7.3): each output is the rate
averaged over the sample interval, ω̃ = ω + b + n with n ~ N(0, N²/Δt) (N the angle random
walk [rad/√s]) and the bias b a first-order Gauss–Markov process with correlation time τ
and steady-state σ_b (the bias instability), b_{k+1} = e^{−Δt/τ} b_k + σ_b √(1 − e^{−2Δt/τ}) w.

Star tracker: the true attitude perturbed by a small random rotation (σ per axis), invalid
above a maximum body rate (smeared stars), delivered after a latency.

Line of sight: the nucleus's centre-of-brightness centroid from the DPU, pixel → camera
ray through the inverse pinhole model, → N with the attitude reported for the exposure:
u_N = dcm_CNᵀ u_C. Its timestamp is the exposure mid-time, delivery is later (latency).

Assumptions and limitations: centroids are undistorted by the DPU (the camera model
distorts, the DPU calibrates); gyro scale-factor and misalignment errors are not modelled.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gnc.filter import LosMeasurement
from gnc.frames import dcm_from_quat, tangent_basis
from gnc.timebase import NS_PER_S

__all__ = [
    "GyroParams",
    "GyroMeasurement",
    "Gyro",
    "StarTrackerMeasurement",
    "StarTracker",
    "LatencyLine",
    "los_camera_from_centroid",
    "los_measurement_from_centroid",
    "LosSensor",
    "quest_covariance",
]

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class GyroParams:
    arw_rad_sqrt_s: float = 1.5e-6  # [rad/√s] ≈ 0.005°/√h, a tactical-grade FOG
    bias_instability_rad_s: float = 5e-8  # [rad/s] ≈ 0.01°/h
    bias_corr_time_s: float = 300.0  # [s]


@dataclass(frozen=True, slots=True)
class GyroMeasurement:
    t_ns: int  # [ns] end of the averaging interval
    omega_B_rad_s: tuple[float, float, float]  # [rad/s]


@dataclass
class Gyro:
    params: GyroParams
    rng: np.random.Generator
    _t_ns: int = field(init=False, default=0)
    bias_B_rad_s: NDArray[np.float64] = field(init=False, repr=False)

    def reset(self, t_ns: int) -> None:
        self._t_ns = int(t_ns)
        self.bias_B_rad_s = self.params.bias_instability_rad_s * self.rng.normal(size=3)

    def update(self, t_ns: int, omega_BN_B: ArrayLike) -> GyroMeasurement:
        dt = (int(t_ns) - self._t_ns) / NS_PER_S
        if dt <= 0:
            raise ValueError(f"gyro samples must advance in time: at {self._t_ns}, asked {t_ns}")
        p = self.params
        phi = math.exp(-dt / p.bias_corr_time_s)
        self.bias_B_rad_s = phi * self.bias_B_rad_s + p.bias_instability_rad_s * math.sqrt(
            1.0 - phi * phi) * self.rng.normal(size=3)
        noise = p.arw_rad_sqrt_s / math.sqrt(dt) * self.rng.normal(size=3)
        self._t_ns = int(t_ns)
        w = np.asarray(omega_BN_B, dtype=np.float64) + self.bias_B_rad_s + noise
        return GyroMeasurement(self._t_ns, tuple(float(c) for c in w))


class LatencyLine(Generic[T]):
    """A delay line: ``push(t_ns, msg)``; ``pop_ready(t_ns)`` returns what is due by then."""

    def __init__(self, latency_ns: int) -> None:
        if latency_ns < 0:
            raise ValueError(f"latency must be ≥ 0 ns, got {latency_ns}")
        self.latency_ns = int(latency_ns)
        self._queue: deque[tuple[int, T]] = deque()

    def push(self, t_ns: int, msg: T) -> None:
        self._queue.append((int(t_ns) + self.latency_ns, msg))

    def pop_ready(self, t_ns: int) -> list[T]:
        out = []
        while self._queue and self._queue[0][0] <= t_ns:
            out.append(self._queue.popleft()[1])
        return out


@dataclass(frozen=True, slots=True)
class StarTrackerMeasurement:
    t_ns: int  # [ns] exposure time
    q_BN: tuple[float, float, float, float]
    valid: bool


@dataclass
class StarTracker:
    """Attitude from the DPU's star solution: noise, rate-limited validity, latency."""

    sigma_rad: float = 2e-5  # [rad] 1σ per axis (≈ 4″)
    max_rate_rad_s: float = math.radians(1.0)  # stars smear beyond this: no solution
    latency_ns: int = 100_000_000
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    _line: LatencyLine[StarTrackerMeasurement] = field(init=False, repr=False)

    def reset(self, t_ns: int) -> None:
        self._line = LatencyLine(self.latency_ns)

    def update(
        self, t_ns: int, q_BN: ArrayLike, omega_BN_B: ArrayLike
    ) -> list[StarTrackerMeasurement]:
        """Expose at ``t_ns``; return the measurements delivered by ``t_ns``."""
        valid = float(np.linalg.norm(omega_BN_B)) <= self.max_rate_rad_s
        err = Rotation.from_rotvec(self.sigma_rad * self.rng.normal(size=3))
        q = (err * Rotation.from_quat(q_BN)).as_quat()
        self._line.push(t_ns, StarTrackerMeasurement(int(t_ns), tuple(float(c) for c in q),
                                                     valid))
        return self._line.pop_ready(t_ns)


def quest_covariance(b_C: ArrayLike, sigma_rad: float) -> NDArray[np.float64]:
    """Attitude error covariance (3×3, C axes) [rad²] of a QUEST/SVD solution from n star
    unit vectors b_C (n, 3), each with 1σ ``sigma_rad`` per tangent axis (the QUEST
    measurement model): P = σ² (Σᵢ (I − bᵢbᵢᵀ))⁻¹ (Shuster & Oh 1981, "Three-axis attitude
    determination from vector observations", JGCD 4(1), eq. 69; Markley & Crassidis 2014,
    eq. 5.62). The roll about a narrow field's boresight is the poorly determined axis."""
    b = np.asarray(b_C, dtype=np.float64).reshape(-1, 3)
    if b.shape[0] < 2:
        raise ValueError(f"a QUEST covariance needs at least 2 stars, got {b.shape[0]}")
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    info = b.shape[0] * np.eye(3) - b.T @ b
    return sigma_rad**2 * np.linalg.inv(info)


def los_camera_from_centroid(x_px: float, y_px: float, K: ArrayLike) -> NDArray[np.float64]:
    """Unit ray in C (+z boresight, OpenCV axes) through an undistorted pixel position."""
    K = np.asarray(K, dtype=np.float64)
    d = np.array([(x_px - K[0, 2]) / K[0, 0], (y_px - K[1, 2]) / K[1, 1], 1.0])
    return d / np.linalg.norm(d)


def los_measurement_from_centroid(
    t_ns: int, x_px: float, y_px: float, K: ArrayLike, q_CN: ArrayLike, sigma_px: float,
    valid: bool = True,
) -> LosMeasurement:
    """The filter's LOS message from a DPU centroid and the attitude at the exposure."""
    u_C = los_camera_from_centroid(x_px, y_px, K)
    u_N = dcm_from_quat(q_CN).T @ u_C
    sigma = sigma_px / float(np.asarray(K)[0, 0])
    return LosMeasurement(int(t_ns), tuple(float(c) for c in u_N), sigma, valid)


@dataclass
class LosSensor:
    """A simulated nucleus tracker for the kinematic loop: the true LOS in C with centroid
    noise, valid only inside the field of view, referred to N through the *estimated*
    attitude (so attitude knowledge errors enter as they do on the spacecraft)."""

    sigma_rad: float = 1e-4
    half_fov_rad: float = math.radians(2.5)
    latency_ns: int = 100_000_000
    dcm_CB: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    _line: LatencyLine[LosMeasurement] = field(init=False, repr=False)

    def reset(self, t_ns: int) -> None:
        self._line = LatencyLine(self.latency_ns)

    def update(
        self, t_ns: int, r_BN_N: ArrayLike, q_BN_true: ArrayLike, q_BN_est: ArrayLike
    ) -> list[LosMeasurement]:
        u_N = -np.asarray(r_BN_N, dtype=np.float64)
        u_N /= np.linalg.norm(u_N)
        u_C = self.dcm_CB @ dcm_from_quat(q_BN_true) @ u_N
        in_fov = u_C[2] > 0 and math.atan2(math.hypot(u_C[0], u_C[1]), u_C[2]) <= (
            self.half_fov_rad)
        if self.sigma_rad > 0:
            u_C = u_C + self.sigma_rad * self.rng.normal(size=2) @ tangent_basis(u_C)
            u_C /= np.linalg.norm(u_C)
        u_meas_N = (self.dcm_CB @ dcm_from_quat(q_BN_est)).T @ u_C
        meas = LosMeasurement(int(t_ns), tuple(float(c) for c in u_meas_N),
                              max(self.sigma_rad, 1e-9), bool(in_fov))
        self._line.push(t_ns, meas)
        return self._line.pop_ready(t_ns)
