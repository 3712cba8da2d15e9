"""The dust coma's density model, its default size bins and their Afρ anchor.

Density per bin (the Engineering Dust Coma Model's global fit, DESIGN.md §4):
ρ_i(p) = C_i / |p|² · (1 + K1_i cosθ + K2_i cos²θ), cosθ = p̂·ŝ, |p| ≥ R_nucleus — defined
once in renderer.dust_density, which gnc's dust-impact model uses too.

**Afρ anchor** (A'Hearn et al. 1984, AJ 89, 579). For an isotropic 1/r² coma the column
at projected distance ρ is N(ρ) = πC/ρ, so I/F(ρ) = Φ(α)·Σ p_i σ_i π C_i / ρ and the
mean I/F inside an aperture of radius ρ is twice that. With A(α) = 4 p Φ(α) this gives
Afρ = 8π Φ(α) Σ p_i σ_i C_i, I/F(ρ) = Afρ/(8ρ) and ⟨I/F⟩_ρ = Afρ/(4ρ). The shipped default
bins are scaled so that A(0°)fρ equals a given value (1000 cm by default, a moderately
active comet near 1 au; Comet Interceptor's target is unknown, so this is a knob, and the
activity scale of the seed paper — D0/D50/D100/D150 — multiplies it).

**What ``afrho_cm`` means.** The anchor is A(0°)fρ of the *isotropic part* of the density
(the C_i alone). An observer's aperture also collects the K terms. For parallel lines of
sight at phase angle α (δ = d·ŝ = −cos α) through an unbounded coma, the column at
projected distance ρ and sky-plane direction ê is (πC/ρ) [1 + (2K1/π) ê·ŝ +
(K2/2)((ê·ŝ)² + δ²)]; averaged over the aperture's azimuth, ⟨ê·ŝ⟩ = 0 and
⟨(ê·ŝ)²⟩ = (1 − δ²)/2, so the measured A(0°)fρ is the isotropic one times
**1 + K2 (1 + cos²α)/4** (:func:`observed_afrho_factor`; K1 drops out). With the default
K2 = 0.2 that is 5 % (α = 90°) to 10 % (α = 0° or 180°) brighter than ``afrho_cm``. A scene
that states what an observer measured gives ``afrho_observed_cm`` and the phase angle of
the measurement, ``afrho_phase_deg`` (:func:`isotropic_afrho_cm` converts).

**Default bin set** (documented, not the EDCM's, which is not public here): five decade
bins centred on 1 µm … 1 cm radius, differential size distribution dn/da ∝ a^−3.5
(the classic collisional index; Fulle 2004 finds −3 to −4 for comets), so number per
decade ∝ a^−2.5 and cross-section per decade ∝ a^−0.5. Sunward asymmetry K1 = 0.5,
K2 = 0.2 for every bin (illustrative; the angular factor is ≥ 0 everywhere).

**Single-bin equivalent** (the seed paper's simplification): C_eq r_eq² α_eq = Σ C_i r_i² α_i
with K1, K2 the medians of the bins'. The renderers do not need it: since I0, I1, I2 do
not depend on the bin, the exact multi-bin radiance costs the same as one bin
(:func:`bin_weights`), with K weights that are cross-section-weighted, not medians.

Assumptions and limitations: grains move radially at constant speed (the 1/r² law); no
fragmentation, no radiation-pressure turn-around (the tail is a separate effect).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from renderer.dust_density import BinLaw, edcm_density_km3
from renderer.scene import Coma, DustBin

__all__ = [
    "DEFAULT_AFRHO_CM",
    "DEFAULT_RADII_UM",
    "afrho_cm",
    "bin_weights",
    "default_bins",
    "default_coma",
    "density",
    "isotropic_afrho_cm",
    "observed_afrho_factor",
    "single_bin_equivalent",
]

DEFAULT_AFRHO_CM = 1000.0
DEFAULT_RADII_UM = (1.0, 10.0, 100.0, 1000.0, 10000.0)
_KM_TO_CM = 1e5


def density(
    bin_: DustBin, p_N_km: ArrayLike, s_hat_N: ArrayLike, activity: float = 1.0
) -> NDArray[np.float64]:
    """Number density [grains km⁻³] of one bin at points ``p_N_km`` (..., 3), the activity
    scaling its C (renderer.dust_density; no nucleus or outer cut-off here)."""
    rho = edcm_density_km3(BinLaw.of((bin_,), activity), p_N_km, s_hat_N)
    return rho[..., 0]


def bin_weights(coma: Coma) -> tuple[float, float, float]:
    """(W0, W1, W2) = Σ p_i σ_i C_i · (1, K1_i, K2_i) · activity, in km⁻¹.

    The coma's I/F along a ray is Φ(α) · (W0 I0 + W1 I1 + W2 I2).
    """
    w0 = w1 = w2 = 0.0
    for b in coma.bins:
        w = b.albedo * b.cross_section_km2 * b.C_km_inv * coma.activity
        w0 += w
        w1 += w * b.K1
        w2 += w * b.K2
    return w0, w1, w2


def observed_afrho_factor(K2: float, phase_deg: float) -> float:
    """Measured A(0°)fρ over the isotropic part's: 1 + K2 (1 + cos²α)/4 (module docstring).

    >>> round(observed_afrho_factor(0.2, 90.0), 6), round(observed_afrho_factor(0.2, 0.0), 6)
    (1.05, 1.1)
    """
    c = math.cos(math.radians(phase_deg))
    return 1.0 + K2 * (1.0 + c * c) / 4.0


def isotropic_afrho_cm(observed_cm: float, K2: float, phase_deg: float) -> float:
    """The isotropic part's A(0°)fρ [cm] of a coma whose measured A(0°)fρ at phase angle
    ``phase_deg`` is ``observed_cm`` (the value :func:`default_bins` scales to)."""
    return observed_cm / observed_afrho_factor(K2, phase_deg)


def afrho_cm(coma: Coma) -> float:
    """A(0°)fρ [cm] of the coma's isotropic part: 8π Σ p_i σ_i C_i (activity included)."""
    return 8.0 * math.pi * bin_weights(coma)[0] * _KM_TO_CM


def default_bins(
    afrho_cm_at_0deg: float = DEFAULT_AFRHO_CM,
    radii_um: tuple[float, ...] = DEFAULT_RADII_UM,
    size_index: float = -3.5,
    K1: float = 0.5,
    K2: float = 0.2,
    albedo: float = 0.04,
) -> tuple[DustBin, ...]:
    """The documented default bin set, scaled so that A(0°)fρ = ``afrho_cm_at_0deg``."""
    if afrho_cm_at_0deg < 0:
        raise ValueError(f"Afρ must be ≥ 0 cm, got {afrho_cm_at_0deg}")
    radii = np.asarray(radii_um, dtype=np.float64)
    rel_number = radii ** (size_index + 1.0)  # per logarithmic bin
    sigma_km2 = math.pi * (radii * 1e-9) ** 2
    unit_afrho = 8.0 * math.pi * float(np.sum(albedo * sigma_km2 * rel_number)) * _KM_TO_CM
    scale = afrho_cm_at_0deg / unit_afrho
    return tuple(
        DustBin(radius_um=float(a), C_km_inv=float(scale * n), K1=K1, K2=K2, albedo=albedo)
        for a, n in zip(radii, rel_number, strict=True)
    )


def default_coma(afrho_cm_at_0deg: float = DEFAULT_AFRHO_CM, activity: float = 1.0) -> Coma:
    return Coma(bins=default_bins(afrho_cm_at_0deg), activity=activity)


def single_bin_equivalent(bins: tuple[DustBin, ...], radius_um: float | None = None) -> DustBin:
    """One bin with the same Σ C r² α and the median K1, K2 (the seed paper's reduction)."""
    if not bins:
        raise ValueError("single_bin_equivalent needs at least one bin")
    r_eq = radius_um if radius_um is not None else float(np.median([b.radius_um for b in bins]))
    albedo = float(np.median([b.albedo for b in bins]))
    total = sum(b.C_km_inv * b.radius_um**2 * b.albedo for b in bins)
    return DustBin(
        radius_um=r_eq,
        C_km_inv=total / (r_eq**2 * albedo) if albedo > 0 else 0.0,
        K1=float(np.median([b.K1 for b in bins])),
        K2=float(np.median([b.K2 for b in bins])),
        albedo=albedo,
    )
