"""Radiometric constants and conversions shared by every renderer and the camera model.

References: V = 0 ≈ 1.005e8 photons s⁻¹ m⁻² nm⁻¹ at 550 nm (≈ 3.63e-11 W m⁻² nm⁻¹, the
Vega zero point of Bessell 1998). **E_sun** is the Sun's V-band flux density at 1 au on the
same zero point: the Sun's apparent magnitude V = −26.76 (Willmer 2018, ApJS 236, 47,
table 3, Vega system) gives E_sun = 3.63e-11 · 10^(0.4 · 26.76) = 1.836 W m⁻² nm⁻¹, so the
Sun, the coma and the stars share one photometric system (a V = −26.76 star would be
exactly as bright as the Sun). Independent values: the V-band mean of Willmer's solar
SED, 1.837; ASTM E490 at 550 nm, 1.879 (the spectrum's value at one wavelength, 2 %
above its V-band mean). The old 1.8 (V = −26.74 rounded) was 2 % low. All radiances are
spectral, W m⁻² sr⁻¹ nm⁻¹, at the band centre.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "E_SUN_550_W_M2_NM",
    "SUN_V_MAG",
    "H_PLANCK_J_S",
    "C_LIGHT_M_S",
    "C_LIGHT_KM_S",
    "V0_PHOTON_FLUX",
    "photon_energy_J",
    "solar_irradiance_W_m2_nm",
    "vmag_to_photon_flux",
    "vmag_to_irradiance_W_m2_nm",
    "radiance_from_i_over_f",
]

H_PLANCK_J_S = 6.62607015e-34
C_LIGHT_M_S = 299_792_458.0
C_LIGHT_KM_S = C_LIGHT_M_S / 1e3
V0_PHOTON_FLUX = 1.005e8  # [photons s⁻¹ m⁻² nm⁻¹] for V = 0 at 550 nm
SUN_V_MAG = -26.76  # apparent V magnitude of the Sun at 1 au (Willmer 2018, table 3)
# [W m⁻² nm⁻¹] at 1 au: the Sun's V on the stars' zero point (module docstring): 1.836
E_SUN_550_W_M2_NM = V0_PHOTON_FLUX * (H_PLANCK_J_S * C_LIGHT_M_S / 550e-9) * 10 ** (
    -0.4 * SUN_V_MAG
)


def photon_energy_J(wavelength_nm: float = 550.0) -> float:
    """hc/λ [J]."""
    return H_PLANCK_J_S * C_LIGHT_M_S / (wavelength_nm * 1e-9)


def solar_irradiance_W_m2_nm(r_h_au: float) -> float:
    """Solar spectral irradiance at 550 nm at heliocentric distance ``r_h_au`` (1/r² law)."""
    return E_SUN_550_W_M2_NM / (r_h_au * r_h_au)


def vmag_to_photon_flux(vmag: ArrayLike) -> NDArray[np.float64]:
    """V magnitude → photon flux density [photons s⁻¹ m⁻² nm⁻¹] at 550 nm."""
    return V0_PHOTON_FLUX * np.power(10.0, -0.4 * np.asarray(vmag, dtype=np.float64))


def vmag_to_irradiance_W_m2_nm(
    vmag: ArrayLike, wavelength_nm: float = 550.0
) -> NDArray[np.float64]:
    """V magnitude → spectral irradiance [W m⁻² nm⁻¹]."""
    return vmag_to_photon_flux(vmag) * photon_energy_J(wavelength_nm)


def radiance_from_i_over_f(i_over_f: ArrayLike, r_h_au: float) -> NDArray[np.float64]:
    """Reflectance I/F → radiance: L = I/F · E_sun(r_h) / π [W m⁻² sr⁻¹ nm⁻¹]."""
    return np.asarray(i_over_f, dtype=np.float64) * (solar_irradiance_W_m2_nm(r_h_au) / math.pi)
