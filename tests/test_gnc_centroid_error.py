"""Tests of gnc.centroid_error: the CoB bias model, its geometry and its calibration."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gnc.centroid_error import (
    DPU_BENCHMARK,
    IN_LOOP,
    CentroidErrorModel,
    lommel_seeliger_phase,
    phase_angle_rad,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("alpha_deg", [20.0, 60.0, 90.0, 130.0])
def test_lit_disc_centroid_against_pixel_integration(alpha_deg: float) -> None:
    """Validation Test Description: the area centroid of the lit part of a disc at phase
    angle α (the region of a sphere's disc that a Sun at α lights: x ≥ −cos α √(1 − y²) for
    the Sun along +x in the image) integrated on a 2001² grid equals the model's flat-disc
    offset (4/3π)(1 − cos α) R to 0.5 % of R."""
    n = 2001
    g = np.linspace(-1, 1, n)
    x, y = np.meshgrid(g, g)
    inside = x**2 + y**2 <= 1
    a = math.radians(alpha_deg)
    # terminator: the ellipse x = −cos α · √(1 − y²) (sub-solar point at x = sin α side)
    lit = inside & (x >= -math.cos(a) * np.sqrt(np.clip(1 - y**2, 0, None)))
    offset = float(x[lit].mean())
    assert offset == pytest.approx(4 / (3 * math.pi) * (1 - math.cos(a)), abs=5e-3)


def test_fit_against_the_shipped_dpu_benchmark_table() -> None:
    """Validation Test Description: fitting the model to the CoB table of the shipped
    ``benchmarks/results/dpu_accuracy.json`` gives the constants in DPU_BENCHMARK (k_n to
    1e-3, k_c to 1e-3 relative), and the fitted nucleus term reproduces each inactive row
    (a 2 km sphere at 90°, 10³–10⁵ km) to 5 %."""
    path = ROOT / "benchmarks" / "results" / "dpu_accuracy.json"
    m = CentroidErrorModel.from_dpu_benchmark(path)
    assert m.k_nucleus == pytest.approx(DPU_BENCHMARK.k_nucleus, rel=1e-3)
    assert m.k_coma == pytest.approx(DPU_BENCHMARK.k_coma, rel=1e-3)
    import json

    rows = json.loads(path.read_text())["cob_error"]["rows"]
    ifov = math.radians(5.0) / 512
    for r in rows:
        if r["activity_pct"] == 0:
            pred = m.k_nucleus * 2.0 / r["range_km"]
            assert r["cob_error_px"] * ifov == pytest.approx(pred, rel=0.05)


def test_bias_against_geometry() -> None:
    """Validation Test Description: the bias σ falls as 1/range (10× closer: 10× larger,
    to 1e-6 with the pixel floor off), vanishes at zero phase down to the sub-pixel floor
    (floor_px · IFOV, exactly), and the loop's model has the coma term off while the
    nucleus is resolved (``unresolved_k`` = 0: equal to the nucleus term at activity 2)."""
    m = CentroidErrorModel(0.56, 2e-3, floor_px=0.0)
    a = math.radians(40)
    assert m.bias_rad(1000.0, a, 0.0, 1.6, 1e-4) == pytest.approx(
        10 * m.bias_rad(10000.0, a, 0.0, 1.6, 1e-4), rel=1e-6)
    assert IN_LOOP.bias_rad(1000.0, 0.0, 1.0, 1.6, 1e-4) == pytest.approx(
        IN_LOOP.floor_px * 1e-4, rel=1e-12)
    no_coma = CentroidErrorModel(IN_LOOP.k_nucleus, 0.0)
    resolved = CentroidErrorModel(IN_LOOP.k_nucleus, IN_LOOP.k_coma, coma_weight=0.0)
    assert resolved.bias_rad(1000.0, a, 2.0, 1.6, 1e-4) == no_coma.bias_rad(1000.0, a, 0.0,
                                                                             1.6, 1e-4)


def test_phase_angle_and_fields_of_the_demo_geometry() -> None:
    """Validation Test Description: the demo's Sun (−0.5, 0.866, 0) and closest approach at
    (0, 1000, 0) km give α = 30° (to 1e-12 rad); the LOS fields there carry τ = range/speed
    = 1000/70 s and the white σ = scatter_px · IFOV."""
    s = (-0.5, math.sqrt(3) / 2, 0.0)
    assert phase_angle_rad([0.0, 1000.0, 0.0], s) == pytest.approx(math.radians(30), abs=1e-12)
    f = IN_LOOP.los_fields([0.0, 1000.0, 0.0], [70.0, 0.0, 0.0], s, 1.0, 1.6, 1.7e-4)
    assert f["bias_tau_s"] == pytest.approx(1000 / 70)
    assert f["sigma_rad"] == pytest.approx(IN_LOOP.scatter_px * 1.7e-4)


def test_bad_parameters_are_refused() -> None:
    """Validation Test Description: a negative or non-finite coefficient is refused with an
    error naming the field."""
    with pytest.raises(ValueError, match="k_coma"):
        CentroidErrorModel(0.5, -1.0)
    with pytest.raises(ValueError, match="scatter_px"):
        CentroidErrorModel(0.5, 1e-3, scatter_px=math.nan)


@pytest.mark.parametrize("alpha_deg", [0.0, 10.0, 45.0, 90.0, 120.0, 170.0])
def test_lommel_seeliger_phase_against_surface_integration(alpha_deg: float) -> None:
    """Validation Test Description: the disc-integrated Lommel–Seeliger phase function equals
    the flux of a Lommel–Seeliger sphere, ∫ μ0 μ / (μ0 + μ) dA over the lit and visible
    surface, integrated in float64 on a 600 × 1200 latitude–longitude grid and divided by
    its value at opposition, to 2e-4 (the grid's error; 1e-7 at 1500 × 3000)."""
    n = 600
    th = (np.arange(n) + 0.5) / n * np.pi
    ph = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    T, P = np.meshgrid(th, ph, indexing="ij")
    nx, nz = np.sin(T) * np.cos(P), np.cos(T)
    dA = np.sin(T)

    def flux(a: float) -> float:
        mu, mu0 = nz, math.cos(a) * nz + math.sin(a) * nx
        ok = (mu > 0) & (mu0 > 0)
        return float(np.sum(np.where(ok, mu0 * mu / np.where(ok, mu0 + mu, 1.0), 0.0) * dA))

    a = math.radians(alpha_deg)
    assert lommel_seeliger_phase(a) == pytest.approx(flux(a) / flux(0.0), abs=2e-4)
    assert lommel_seeliger_phase(math.pi) == 0.0


def test_coma_share_of_a_small_nucleus() -> None:
    """Validation Test Description: the loop model's coma share is k_u / (n_px Φ_LS(α)) for
    a nucleus of n_px = 2R/(ρ·IFOV) pixels (exactly, to 1e-12), halves when the range halves,
    is 1 at most, and at the in-loop run it was fitted on (128², 5°, R = 1.62 km, 5087 km,
    α = 48.7°) gives 0.24 (measured 0.28; 0.13–0.19 / (n_px Φ) over both branches)."""
    ifov = math.radians(5.0) / 128
    a = math.radians(48.7)
    n_px = 2 * 1.62 / (5087.0 * ifov)
    w = IN_LOOP.coma_share(5087.0, a, 1.62, ifov)
    assert w == pytest.approx(IN_LOOP.unresolved_k / (n_px * lommel_seeliger_phase(a)),
                              rel=1e-12)
    assert w == pytest.approx(0.24, abs=0.01)
    assert IN_LOOP.coma_share(2543.5, a, 1.62, ifov) == pytest.approx(w / 2, rel=1e-12)
    assert IN_LOOP.coma_share(1e7, a, 1.62, ifov) == 1.0
    assert DPU_BENCHMARK.coma_share(5087.0, a, 1.62, ifov) == 1.0
