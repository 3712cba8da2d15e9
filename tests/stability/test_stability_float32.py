"""Stability suite — renderer in single precision: the hard rays of tests/coma_hard_cases.py
(10⁵ km, 10 km, limb ± 1 m, b → 0, inside R_max, Sun in front/behind, K1/K2 at their ends)
with the camera position and ray direction rounded to float32, as a GPU receives them.

Reference: the 40-digit mpmath quadrature of tests/reference_mpmath.py on the exact rays.
Tolerance: 1e-4 relative (DESIGN.md §4: the stable forms reach ≤ 1e-4 in float32), all
results finite. The float64 cases are test_stability_renderer.py's (case list:
tests/coma_hard_cases.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from coma_hard_cases import R, hard_cases
from reference_mpmath import ray_column_mp

from renderer.coma import column_moments

F32_REL_TOL = 1e-4


@pytest.mark.parametrize("case", hard_cases(), ids=lambda c: c[0])
def test_float32_inputs_column_against_mpmath(case) -> None:
    """Validation Test Description: the column ∫ρ/C ds of each hard ray, from float32-rounded
    camera position and direction (renormalised), is finite and within 1e-4 relative of the
    mpmath column of the exact ray (or 1e-4 of the peak column where the ray misses)."""
    _, o, d, s_hat, K1, K2, R_max = case
    o32 = np.asarray(o, dtype=np.float32).astype(np.float64)
    d32 = np.asarray(d, dtype=np.float32).astype(np.float64)
    d32 /= np.linalg.norm(d32)
    with np.errstate(all="raise"):
        i0, i1, i2 = column_moments(o32, d32[None, :], s_hat, R, R_max)
    got = float(i0[0] + K1 * i1[0] + K2 * i2[0])
    ref = ray_column_mp(tuple(o), tuple(d), tuple(s_hat), R, K1, K2, R_max)
    assert math.isfinite(got)
    scale = abs(ref) if ref != 0.0 else math.pi / R
    assert abs(got - ref) <= F32_REL_TOL * scale
