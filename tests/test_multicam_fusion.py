"""Validates the fused line of sight of several navigation cameras (gnc.filter.FusedNavFilter
in the closed loop of harness.orchestrator.loop): over seeded 70 km/s fly-by runs, the
NAVCAM and the wide-angle camera fused are no worse than the better of the two alone.

Reference: the same scenario flown with each navigation camera alone (with the same star
tracker): the fused estimate's LOS error against the true nucleus direction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.metrics import table_arrays
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.telemetry import read_rows
from harness.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"
_AS = 180.0 * 3600.0 / np.pi

# σ_px: each camera's centroid error including its CoB bias, in its own pixels (measured
# at 128²: NAVCAM 0.3 px bias + 0.3 px noise, the 30° camera 0.13 px of 6× coarser pixels
# but the same sign and 2.7× the angle: its weight must stay small)
NAV = {"name": "navcam", "role": "navcam",
       "dpu": {"link": "inprocess", "latency_ms": 50.0, "centroid_sigma_px": 0.5}}
WAC = {"name": "wac", "role": "wide", "fov_deg": 30.0,
       "dpu": {"link": "inprocess", "latency_ms": 80.0, "centroid_sigma_px": 1.5,
               "onboard_mag_limit": 5.0}}
ST = {"name": "startracker", "role": "star_tracker",
      "intrinsics": {"focal_length_mm": 50.0, "f_number": 1.2}, "fov_deg": 20.0,
      "size_px": 512, "rate_hz": 4.0, "boresight_B": [0.0, 0.866, -0.5],
      "camera": {"gain_e_per_dn": 2.0},
      "dpu": {"link": "inprocess", "latency_ms": 100.0, "onboard_mag_limit": 6.5}}


def _los_error_arcsec(out: Path, cameras: list[dict], seed: int) -> float:
    data = {
        "scene": str(SCENE),
        "seed": seed,
        "trajectory": {"v_rel_km_s": 70.0, "miss_km": 1000.0},
        "time": {"t_start_s": -31.0, "t_end_s": -28.5},
        "render": {"backend": "gl", "size_px": 128},
        "gnc": {"nav_sigma_r_km": 2.0},
        "cameras": cameras,
    }
    out.mkdir(parents=True)
    summary = Orchestrator(scenario_from_dict(data, str(out / "scenario.yaml")), out).run()
    assert summary.complete, summary.error
    los = table_arrays(read_rows(out / "telemetry.csv"))["los_err_rad"]
    return float(np.mean(los[len(los) // 2 :]) * _AS)  # after the 2 km prior has converged


@pytest.mark.slow
@pytest.mark.gl
def test_fused_los_no_worse_than_the_best_single_camera(tmp_path: Path) -> None:
    """Validation Test Description: for seeds 1, 2, 3 the 70 km/s fly-by at CA − 31 s is
    flown three times with the same 512², 20° star tracker: NAVCAM alone, the 30° wide-angle
    camera alone, and both fused. The fused estimate's mean LOS error (second half of the
    run) is at most the better single camera's + 5 % + 2″: the cameras' errors are mostly
    CoB biases of the same sign, so fusing cannot beat the better one by averaging, and the
    tolerance covers the run-to-run change of the star tracker's attitude error (≈ 3″); the
    wide-angle camera alone is clearly worse (its bias is 2.7× the NAVCAM's angle)."""
    for seed in (1, 2, 3):
        e_nav = _los_error_arcsec(tmp_path / f"nav{seed}", [NAV, ST], seed)
        e_wac = _los_error_arcsec(tmp_path / f"wac{seed}", [WAC, ST], seed)
        e_all = _los_error_arcsec(tmp_path / f"all{seed}", [NAV, WAC, ST], seed)
        best = min(e_nav, e_wac)
        print(f"seed {seed}: navcam {e_nav:.1f}″, wac {e_wac:.1f}″, fused {e_all:.1f}″")
        assert e_all <= 1.05 * best + 2.0, (seed, e_nav, e_wac, e_all)
        assert e_wac > e_nav
