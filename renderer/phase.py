"""Dust phase functions Φ(α), normalised to Φ(0°) = 1.

The Halley–Marcus composite (Schleicher & Bair 2011, AJ 141, 177; Marcus 2007, ICQ 29,
39) is tabulated at 1° and interpolated linearly in log Φ: the table spans three decades
(1 at 0°, 0.338 at the 53° minimum, 1231 at 180°), and log-linear interpolation keeps
the forward-scattering peak smooth. Henyey–Greenstein is the one-parameter option:
Φ_HG(α) = P(π − α) / P(π), P(θ) = (1 − g²) / (1 + g² − 2g cos θ)^{3/2}, θ the scattering
angle (θ = π − α).

Assumptions and limitations: one phase function for all grain sizes (the size
dependence of scattering is not modelled); the table is the dust's, not the nucleus's.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from renderer.scene import PhaseFunctionSpec

__all__ = ["halley_marcus", "henyey_greenstein", "phase_function", "halley_marcus_table"]


@lru_cache(maxsize=1)
def halley_marcus_table() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The shipped 1° table: (phase angle [deg], Φ)."""
    text = (Path(__file__).parent / "data" / "halley_marcus_phase.csv").read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith(("#", "phase"))]
    data = np.array([[float(v) for v in row.split(",")] for row in rows])
    deg, phi = data[:, 0], data[:, 1]
    if deg[0] != 0.0 or deg[-1] != 180.0 or np.any(np.diff(deg) != 1.0):
        raise ValueError("halley_marcus_phase.csv must tabulate 0..180° in 1° steps")
    deg.setflags(write=False)
    phi.setflags(write=False)
    return deg, phi


def halley_marcus(alpha_rad: ArrayLike) -> NDArray[np.float64]:
    """Halley–Marcus composite Φ(α), α in radians in [0, π]."""
    deg, phi = halley_marcus_table()
    alpha_deg = np.degrees(np.clip(np.asarray(alpha_rad, dtype=np.float64), 0.0, np.pi))
    return np.exp(np.interp(alpha_deg, deg, np.log(phi)))


def henyey_greenstein(alpha_rad: ArrayLike, g: float) -> NDArray[np.float64]:
    """Henyey–Greenstein Φ(α) normalised to Φ(0) = 1 (back-scattering direction θ = π)."""
    cos_theta = -np.cos(np.asarray(alpha_rad, dtype=np.float64))  # θ = π − α
    p = (1.0 - g * g) / (1.0 + g * g - 2.0 * g * cos_theta) ** 1.5
    p_back = (1.0 - g * g) / (1.0 + g) ** 3
    return p / p_back


def phase_function(spec: PhaseFunctionSpec, alpha_rad: ArrayLike) -> NDArray[np.float64]:
    """Φ(α) for the scene's choice of phase function."""
    if spec.kind == "halley-marcus":
        return halley_marcus(alpha_rad)
    return henyey_greenstein(alpha_rad, spec.g)
