"""Attitude estimation: a multiplicative EKF (MEKF) on the attitude error and the gyro bias,
fed by the gyro and by the star trackers' solutions with their QUEST covariance.

Error state x = [ε, Δβ] (6): the true attitude is the estimate turned by the small rotation
ε (B components), dcm_BN = R(ε) dcm̂_BN with R(ε) = exp([ε×]) (scipy's ``from_rotvec``), and
Δβ = β − β̂ the gyro-bias error [rad/s]. The gyro reads ω̃ = ω + β + n_v (gnc.sensors.Gyro);
the estimate propagates with ω̂ = ω̃ − β̂, dcm̂(t+Δt) = exp(−[ω̂×]Δt) dcm̂(t) (Markley &
Crassidis 2014, eq. 3.99 for a constant rate over Δt). The error then obeys

    ε̇ = −[ω̂×] ε + Δβ + n_v,      Δβ̇ = −Δβ/τ + n_u,

(Markley & Crassidis 2014, §6.2.1, eqs. 6.54–6.60, with the opposite sign of ε and a
first-order Gauss–Markov bias as the gnc.sensors gyro has, instead of a random walk:
E[n_v n_vᵀ] = σ_v² δ(t) I, σ_v the angle random walk [rad/√s]; E[n_u n_uᵀ] = 2σ_b²/τ δ(t) I,
σ_b the bias instability). Φ and the discrete Q over Δt come from Van Loan's matrix
exponential (Van Loan 1978, "Computing integrals involving the matrix exponential", IEEE
TAC 23(3)): exp([[−F, GQGᵀ], [0, Fᵀ]] Δt) = [[·, Φ⁻¹Q_d], [0, Φᵀ]], exact for a rate
constant over the step. With τ → ∞ this is the textbook closed form (eqs. 6.83 and 6.93).

Measurement: a star tracker's body attitude dcm̃_BN = R(ν) dcm_BN, ν ~ N(0, R_B) with R_B its
QUEST covariance (Shuster & Oh 1981; :func:`quest_covariance`) turned into B. The residual
z = rotvec(dcm̃ dcm̂ᵀ) ≈ ε + ν, H = [I 0]. Update in Joseph form, then the reset: the
estimate is turned by the posterior ε̂ and the bias corrected, ε → 0 (Markley & Crassidis
2014, §6.2.2; the reset's covariance Jacobian is I + O(|ε̂|), left out). A solution exposed at
t_m and delivered now is carried to now with the bias-corrected gyro increments since t_m; the
gyro's error over that delay (angle random walk and bias error times the delay: 10⁻⁷ rad over
0.1 s) adds σ_v² Δt_d to R. Solutions whose NIS exceeds the χ²(3) gate, or further than
``gate_rad`` from the estimate (a misidentified field: degrees off), are rejected and counted.

Assumptions and limitations: gyro scale factor and misalignment are not estimated; the
covariance reported for a past exposure is the current one (the propagation back over ≤ the
history changes it by ~σ_v²Δt, 10⁻¹³ rad² per second against ≥ 10⁻¹⁰ rad² of star-tracker
error); the reset ignores the O(|ε̂|) covariance correction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from gnc.filter import AttitudeMeasurement, GyroCarried
from gnc.sensors import GyroParams
from gnc.timebase import NS_PER_S

__all__ = [
    "AttitudeMekf",
    "DEFAULT_ATT_GATE_CHI2",
    "mekf_discretise",
    "mekf_predict",
    "mekf_update",
]

DEFAULT_ATT_GATE_CHI2 = float(chi2.ppf(1.0 - 1e-4, 3))  # 21.1: a 1-in-10⁴ false rejection


def _skew(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """[w×] (…, 3, 3) for w (…, 3)."""
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        axis=-2,
    )


def _expm_taylor(M: NDArray[np.float64], order: int = 12) -> NDArray[np.float64]:
    """exp(M) (…, n, n) by scaling and squaring of a Taylor series (Moler & Van Loan 2003,
    "Nineteen dubious ways…", SIAM Rev. 45(1), methods 1 and 3): M is scaled by 2⁻ˢ to a
    norm ≤ 0.5, where the order-12 remainder is below 0.5¹³/13! ≈ 2e-14 relative, then
    squared s times. Here ‖M‖ = |ω|Δt, Δt/τ ≪ 1 and s is 0 in the loop; scipy's Padé
    ``expm`` costs ~40 ms per 12 × 12 matrix on this machine, this ~50 µs."""
    norm = float(np.max(np.sum(np.abs(M), axis=-1))) if M.size else 0.0
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    A = M / (2.0**s)
    n = M.shape[-1]
    out = np.broadcast_to(np.eye(n), M.shape).copy()
    term = out.copy()
    for k in range(1, order + 1):
        term = term @ A / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def mekf_discretise(
    omega_hat_B: ArrayLike, dt_s: float, gyro: GyroParams
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Φ (…, 6, 6) and Q_d (…, 6, 6) of the error state over Δt for the bias-corrected rate
    ω̂ (…, 3), by Van Loan's exponential (module docstring). τ = ∞ gives a random-walk bias
    of spectral density 2σ_b²/τ → 0: pass ``bias_corr_time_s = inf`` for a constant bias."""
    w = np.asarray(omega_hat_B, dtype=np.float64)
    lead = w.shape[:-1]
    F = np.zeros((*lead, 6, 6))
    F[..., 0:3, 0:3] = -_skew(w)
    F[..., 0:3, 3:6] = np.eye(3)
    tau = gyro.bias_corr_time_s
    inv_tau = 0.0 if not np.isfinite(tau) else 1.0 / tau
    F[..., 3:6, 3:6] = -inv_tau * np.eye(3)
    GQG = np.zeros((6, 6))
    GQG[0:3, 0:3] = gyro.arw_rad_sqrt_s**2 * np.eye(3)
    GQG[3:6, 3:6] = 2.0 * gyro.bias_instability_rad_s**2 * inv_tau * np.eye(3)
    M = np.zeros((*lead, 12, 12))
    M[..., 0:6, 0:6] = -F * dt_s
    M[..., 0:6, 6:12] = GQG * dt_s
    M[..., 6:12, 6:12] = np.swapaxes(F, -1, -2) * dt_s
    E = _expm_taylor(M)
    Phi = np.swapaxes(E[..., 6:12, 6:12], -1, -2)
    Qd = Phi @ E[..., 0:6, 6:12]
    return Phi, 0.5 * (Qd + np.swapaxes(Qd, -1, -2))


def mekf_predict(
    P: ArrayLike, omega_hat_B: ArrayLike, dt_s: float, gyro: GyroParams
) -> NDArray[np.float64]:
    """Error covariance over Δt: P⁺ = Φ P Φᵀ + Q_d (batch over leading axes)."""
    Phi, Qd = mekf_discretise(omega_hat_B, dt_s, gyro)
    P = Phi @ np.asarray(P, dtype=np.float64) @ np.swapaxes(Phi, -1, -2) + Qd
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def mekf_update(
    P: ArrayLike, z: ArrayLike, R: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """One attitude-residual update, H = [I 0], in Joseph form (Bucy & Joseph 1968): returns
    (δx̂ = K z (…, 6), P⁺ (…, 6, 6), NIS zᵀ S⁻¹ z (…)). Batch over leading axes."""
    P = np.asarray(P, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    S = P[..., 0:3, 0:3] + R
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    PHt = P[..., :, 0:3]
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)
    nis = np.einsum("...i,...i->...", z, np.linalg.solve(S, z[..., None])[..., 0])
    H = np.zeros((*P.shape[:-2], 3, 6))
    H[..., 0:3, 0:3] = np.eye(3)
    ImKH = np.eye(6) - K @ H
    Pn = ImKH @ P @ np.swapaxes(ImKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return (
        np.einsum("...ij,...j->...i", K, z),
        0.5 * (Pn + np.swapaxes(Pn, -1, -2)),
        nis,
    )


@dataclass
class AttitudeMekf(GyroCarried):
    """Module: ``reset(t_ns, q_BN, sigma_rad)``; per tick ``propagate(t_ns, ω̃_B)`` with the
    gyro's mean rate over the tick and ``update(t_ns, solutions)`` with the star-tracker
    solutions delivered by then; ``q_BN_at(t_ns)`` / ``cov_N_at(t_ns)`` for the attitude a
    past exposure is referred to and its covariance (N components)."""

    gyro: GyroParams = field(default_factory=GyroParams)
    history_s: float = 5.0  # how far back solutions and exposures may be referred
    gate_rad: float = 2e-3  # a solution further than this from the estimate is rejected
    gate_chi2: float = DEFAULT_ATT_GATE_CHI2
    n_updates: dict[str, int] = field(init=False, default_factory=dict)
    n_rejected: dict[str, int] = field(init=False, default_factory=dict)
    _t_ns: int = field(init=False, default=0)
    _dcm_BN: NDArray[np.float64] = field(init=False, repr=False)
    _bias_B: NDArray[np.float64] = field(init=False, repr=False)
    _P: NDArray[np.float64] = field(init=False, repr=False)
    _gyro: dict[int, NDArray[np.float64]] = field(init=False, repr=False)  # t → G(t)
    _G: NDArray[np.float64] = field(init=False, repr=False)

    def reset(self, t_ns: int, q_BN: ArrayLike, sigma_rad: float) -> None:
        """Start at ``q_BN`` with 1σ ``sigma_rad`` per axis and the gyro bias at zero, 1σ the
        bias instability (the Gauss–Markov process's steady state)."""
        if not sigma_rad > 0:
            raise ValueError(f"the initial attitude 1σ must be > 0 rad, got {sigma_rad}")
        self._t_ns = int(t_ns)
        self._dcm_BN = Rotation.from_quat(np.asarray(q_BN, dtype=np.float64)).as_matrix()
        self._bias_B = np.zeros(3)
        sb = max(self.gyro.bias_instability_rad_s, 1e-12)
        self._P = np.diag([sigma_rad**2] * 3 + [sb**2] * 3)
        self._G = np.eye(3)
        self._gyro = {self._t_ns: self._G}
        self.n_updates = {}
        self.n_rejected = {}

    @property
    def bias_B_rad_s(self) -> NDArray[np.float64]:
        return self._bias_B.copy()

    @property
    def P(self) -> NDArray[np.float64]:
        """The 6×6 error covariance [rad², rad²/s, rad²/s²] (ε in B, Δβ in B)."""
        return self._P.copy()

    @property
    def sigma_rad(self) -> float:
        """1σ of the attitude error about its worst axis (√ of P_εε's largest eigenvalue)."""
        return float(np.sqrt(np.linalg.eigvalsh(self._P[0:3, 0:3]).max()))

    def propagate(self, t_ns: int, omega_B_rad_s: ArrayLike) -> None:
        dt = self._dt_to(t_ns)
        w_hat = np.asarray(omega_B_rad_s, dtype=np.float64) - self._bias_B
        R = Rotation.from_rotvec(-dt * w_hat).as_matrix()
        self._P = mekf_predict(self._P, w_hat, dt, self.gyro)
        phi = 1.0 if not np.isfinite(self.gyro.bias_corr_time_s) else float(
            np.exp(-dt / self.gyro.bias_corr_time_s))
        self._bias_B = phi * self._bias_B  # the Gauss–Markov bias's conditional mean
        self._advance(t_ns, R)

    def update(self, t_ns: int, solutions: Sequence[AttitudeMeasurement]) -> None:
        """Process the solutions delivered by ``t_ns``, each carried to now by the gyro."""
        if int(t_ns) != self._t_ns:
            raise ValueError(f"update at the propagated time {self._t_ns}, got {t_ns}")
        for m in solutions:
            dcm = self._carried_to_now(m)
            if dcm is None:
                continue
            z = Rotation.from_matrix(dcm @ self._dcm_BN.T).as_rotvec()
            R = (
                np.asarray(m.cov_B, dtype=np.float64).reshape(3, 3)
                if m.cov_B is not None
                else m.sigma_rad**2 * np.eye(3)
            )
            delay = (self._t_ns - int(m.t_ns)) / NS_PER_S
            R = R + self.gyro.arw_rad_sqrt_s**2 * delay * np.eye(3)
            dx, P, nis = mekf_update(self._P, z, R)
            if float(np.linalg.norm(z)) > self.gate_rad or float(nis) > self.gate_chi2:
                self.n_rejected[m.source] = self.n_rejected.get(m.source, 0) + 1
                continue
            self._P = P
            self._dcm_BN = Rotation.from_rotvec(dx[0:3]).as_matrix() @ self._dcm_BN
            self._bias_B = self._bias_B + dx[3:6]
            self.n_updates[m.source] = self.n_updates.get(m.source, 0) + 1

    def cov_N_at(self, t_ns: int | None = None) -> NDArray[np.float64]:
        """Covariance (3×3, N components) [rad²] of the attitude error at ``t_ns``: a LOS
        referred to this attitude is turned by the same small rotation, in N."""
        dcm = Rotation.from_quat(self.q_BN_at(t_ns)).as_matrix()
        return dcm.T @ self._P[0:3, 0:3] @ dcm
