"""Validates what a scene's Afρ means: the isotropic part's, or what an observer measures.

References: A'Hearn et al. 1984 (AJ 89, 579): the mean I/F inside an aperture of radius ρ
is A(α)fρ/(4ρ), and A(0°)fρ = A(α)fρ/Φ(α); the aperture mean is computed here by
Gauss–Legendre quadrature over the aperture (numpy) of the coma's I/F along rays from a
camera 10⁷ km away (parallel to 10⁻³), and the K-term factor 1 + K2(1 + cos²α)/4 of
renderer.coma_model is checked against scipy.integrate.quad of the density along the
line of sight, integrated over the aperture's azimuth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from renderer.coma import coma_i_over_f
from renderer.coma_model import observed_afrho_factor
from renderer.phase import phase_function
from renderer.scene import Sun
from renderer.scene_yaml import scene_from_yaml_text

D_KM = 1.0e7  # observer distance: lines of sight parallel to ρ/D = 1e-3
RHO_KM = 1.0e4  # aperture radius


def _column_factor(K1: float, K2: float, alpha_deg: float) -> float:
    """Azimuth-averaged column with the K terms over the isotropic one, parallel lines at
    impact parameter 1 (scipy quad: the density along each line, then over the azimuth)."""
    a = math.radians(alpha_deg)
    d = np.array([0.0, 0.0, 1.0])
    s = np.array([math.sin(a), 0.0, -math.cos(a)])  # δ = d·ŝ = −cos α

    def column(phi: float) -> float:
        e = np.array([math.cos(phi), math.sin(phi), 0.0])

        def rho(x: float) -> float:
            p = e + x * d
            r = math.sqrt(p @ p)
            c = (p @ s) / r
            return (1 + K1 * c + K2 * c * c) / (r * r)

        return quad(rho, -np.inf, np.inf, epsabs=1e-13, epsrel=1e-12)[0]

    mean = quad(column, 0.0, 2 * math.pi, epsabs=1e-12, epsrel=1e-11)[0] / (2 * math.pi)
    return mean / math.pi


@pytest.mark.parametrize("alpha_deg", [0.0, 35.0, 90.0, 150.0])
def test_k_term_factor_against_quadrature(alpha_deg: float) -> None:
    """Validation Test Description: the aperture-averaged column of ρ ∝ (1 + K1 cosθ +
    K2 cos²θ)/r² over the isotropic one equals 1 + K2(1 + cos²α)/4 to 1e-9 (K1 drops out)
    at four phase angles (K1 = 0.5, K2 = 0.2, the default bins' values)."""
    assert _column_factor(0.5, 0.2, alpha_deg) == pytest.approx(
        observed_afrho_factor(0.2, alpha_deg), rel=1e-9
    )


def _scene(coma_lines: str, alpha_deg: float):
    a = math.radians(alpha_deg)
    # camera at phase angle α: α = arccos(ŝ · r̂_C)
    r = D_KM * np.array([math.cos(a), math.sin(a), 0.0])
    text = f"""
pose:
  r_CN_N_km: [{float(r[0])!r}, {float(r[1])!r}, 0.0]
  look_at_N_km: [0.0, 0.0, 0.0]
sun:
  s_hat_N: [1.0, 0.0, 0.0]
comet:
  coma:
{coma_lines}
"""
    return scene_from_yaml_text(text)


def _measured_afrho_cm(scene, alpha_deg: float) -> float:
    """A(0°)fρ = 4ρ⟨I/F⟩/Φ(α) in an aperture of radius RHO_KM, ⟨I/F⟩ by Gauss–Legendre
    in the radius (the ρ' dρ' measure cancels the 1/ρ' of the profile) × 64 azimuths."""
    o = scene.pose.r_C
    n_hat = -o / np.linalg.norm(o)
    u = np.cross(n_hat, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    w = np.cross(n_hat, u)
    x, wx = np.polynomial.legendre.leggauss(24)
    rr = 0.5 * RHO_KM * (x + 1)
    wr = 0.5 * RHO_KM * wx
    phi = (np.arange(64) + 0.5) * 2 * math.pi / 64
    R, P = np.meshgrid(rr, phi, indexing="ij")
    pts = R[..., None] * (np.cos(P)[..., None] * u + np.sin(P)[..., None] * w)
    d = pts.reshape(-1, 3) - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    i_f = coma_i_over_f(scene.comet.coma, Sun(s_hat_N=(1.0, 0.0, 0.0)), o, d, 2.0)
    mean = float(np.sum(i_f.reshape(R.shape) * (wr * rr)[:, None]) * (2 * math.pi / 64)) / (
        math.pi * RHO_KM**2
    )
    a = math.radians(alpha_deg)
    return 4 * RHO_KM * 1e5 * mean / float(phase_function(scene.comet.coma.phase, a))


@pytest.mark.parametrize("alpha_deg", [30.0, 90.0])
def test_observed_afrho_measured_in_an_aperture(alpha_deg: float) -> None:
    """Validation Test Description: a scene with ``afrho_observed_cm: 1000`` at the phase
    angle it is viewed from measures A(0°)fρ = 1000 cm to 0.2 % in a 10⁴ km aperture (the
    column behind a camera at 10⁷ km and the quadrature leave < 1e-3); ``afrho_cm: 1000``
    (the isotropic part, as before) measures 1 + K2(1 + cos²α)/4 times more — 5.0–8.75 %
    here, within 0.2 %."""
    obs = _scene(f"    afrho_observed_cm: 1000.0\n    afrho_phase_deg: {alpha_deg}", alpha_deg)
    iso = _scene("    afrho_cm: 1000.0", alpha_deg)
    assert _measured_afrho_cm(obs, alpha_deg) == pytest.approx(1000.0, rel=2e-3)
    factor = observed_afrho_factor(0.2, alpha_deg)
    assert factor - 1 >= 0.05
    assert _measured_afrho_cm(iso, alpha_deg) == pytest.approx(1000.0 * factor, rel=2e-3)
