"""The dust coma's number density: the one definition that the renderer's coma (its column
integrals, quadrature and grains) and gnc's dust-impact model both use (DESIGN.md §1: the
comet's physical model lives once, at the bottom; ``gnc → renderer`` only for this).

Density per grain-size bin *i* (the Engineering Dust Coma Model's global fit, DESIGN.md §4)::

    ρ_i(p) = C_i / |p|² · (1 + K1_i cosθ + K2_i cos²θ),   cosθ = p̂ · ŝ,
    R_nucleus ≤ |p| ≤ R_max   (zero elsewhere)

with ŝ the unit vector nucleus → Sun, |p| in km and C_i in grains km⁻¹ (ρ in grains km⁻³).
Grains move radially at constant speed from the nucleus, hence the 1/r² law; the angular
factor is the sunward asymmetry of the outflow and must be ≥ 0 for every θ
(:func:`min_angular_factor`).

>>> law = BinLaw(np.array([2.0]), np.array([0.5]), np.array([0.0]))
>>> float(edcm_density_km3(law, [10.0, 0.0, 0.0], [1.0, 0.0, 0.0])[0])
0.03

Assumptions and limitations: no fragmentation, no radiation-pressure turn-around (the tail
is a separate effect in the renderer); the nucleus is a sphere of ``R_nucleus_km`` for the
inner cut-off.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["BinLaw", "edcm_density_km3", "min_angular_factor"]


@dataclass(frozen=True, slots=True)
class BinLaw:
    """The density law's coefficients of n bins, each an array of shape (n,)."""

    C_km_inv: NDArray[np.float64]  # [grains km⁻¹] ρ = C/|p|² at |p| in km
    K1: NDArray[np.float64]  # [-] sunward asymmetry, cosθ term
    K2: NDArray[np.float64]  # [-] cos²θ term

    @classmethod
    def of(cls, bins: Iterable[Any], activity: float = 1.0) -> BinLaw:
        """From bins with ``C_km_inv``, ``K1`` and ``K2`` (renderer DustBin, gnc GrainBin),
        C scaled by ``activity``."""
        bins = tuple(bins)
        C = np.array([activity * b.C_km_inv for b in bins], dtype=np.float64)
        return cls(C, np.array([b.K1 for b in bins]), np.array([b.K2 for b in bins]))


def edcm_density_km3(
    law: BinLaw, p_N_km: ArrayLike, s_hat_N: ArrayLike, R_nucleus_km: float = 0.0,
    R_max_km: float | None = None,
) -> NDArray[np.float64]:
    """ρ_i [grains km⁻³] of the bins of ``law`` at points ``p_N_km`` (…, 3) → (…, n_bins);
    zero inside ``R_nucleus_km`` and beyond ``R_max_km``."""
    p = np.asarray(p_N_km, dtype=np.float64)
    rr = np.sum(p * p, axis=-1)
    cos_t = (p @ np.asarray(s_hat_N, dtype=np.float64)) / np.sqrt(rr)
    c = cos_t[..., None]
    rho = law.C_km_inv / rr[..., None] * (1.0 + law.K1 * c + law.K2 * c * c)
    outside = rr < R_nucleus_km**2
    if R_max_km is not None:
        outside = outside | (rr > R_max_km**2)
    return np.where(outside[..., None], 0.0, rho)


def min_angular_factor(K1: float, K2: float) -> float:
    """Minimum over cosθ ∈ [−1, 1] of 1 + K1 c + K2 c² (the ends, or the vertex at
    c = −K1 / 2K2 when the parabola opens upwards and the vertex is inside)."""
    candidates = [1.0 - K1 + K2, 1.0 + K1 + K2]
    if K2 > 0:
        c = -K1 / (2 * K2)
        if -1.0 <= c <= 1.0:
            candidates.append(1.0 + K1 * c + K2 * c * c)
    return min(candidates)

