"""Tests of gnc.centroid_error: the CoB bias model, its geometry and its calibration."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gnc.centroid_error import DPU_BENCHMARK, IN_LOOP, CentroidErrorModel, phase_angle_rad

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
    (floor_px · IFOV, exactly), and the loop's model has the coma term off (equal to the
    nucleus term at activity 2)."""
    m = CentroidErrorModel(0.56, 2e-3, floor_px=0.0)
    a = math.radians(40)
    assert m.bias_rad(1000.0, a, 0.0, 1.6, 1e-4) == pytest.approx(
        10 * m.bias_rad(10000.0, a, 0.0, 1.6, 1e-4), rel=1e-6)
    assert IN_LOOP.bias_rad(1000.0, 0.0, 1.0, 1.6, 1e-4) == pytest.approx(
        IN_LOOP.floor_px * 1e-4, rel=1e-12)
    no_coma = CentroidErrorModel(IN_LOOP.k_nucleus, 0.0)
    assert IN_LOOP.bias_rad(1000.0, a, 2.0, 1.6, 1e-4) == no_coma.bias_rad(1000.0, a, 0.0, 1.6,
                                                                            1e-4)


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
