"""Validates the fused line of sight of several navigation cameras (gnc.filter.FusedNavFilter
in the closed loop of harness.orchestrator.loop): over seeded 70 km/s fly-by runs, the
NAVCAM and the wide-angle camera fused are no worse than the better of the two alone.

Reference: the same scenario flown with each navigation camera alone (with the same star
tracker): the fused estimate's LOS error against the true nucleus direction.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gnc.centroid_error import IN_LOOP
from harness.metrics import table_arrays
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.telemetry import read_rows
from harness.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"
_AS = 180.0 * 3600.0 / np.pi

# σ_px: each camera's centroid error, CoB bias included, in its own pixels, as measured in
# this scene at 128² (seeds 1–3, cameras/*.csv cob_alpha/beta): the NAVCAM's CoB sits
# 0.28 px (40″) sunward of the nucleus with 0.36 px of frame-to-frame scatter, 0.46 px in
# all, hence 0.5 px (the scenario default of 2 px is for a scene nobody has measured). The
# 30° camera's error is a 0.13 px (113″) bias of the same sign with 0.02 px of scatter: a
# bias that fusing cannot average away, so its σ stays at 1.5 px, which gives it 0.3 % of
# the weight. (With the Gauss–Markov error states the filter weighs by the centroid error
# model instead, gnc.centroid_error, and centroid_sigma_px is not used: see _sigma_rad.)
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


def _run(out: Path, cameras: list[dict], seed: int) -> Path:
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
    return out


def _second_half(a: np.ndarray) -> np.ndarray:
    return a[len(a) // 2 :]  # after the 2 km prior has converged


def _los_error_arcsec(out: Path) -> float:
    los = table_arrays(read_rows(out / "telemetry.csv"))["los_err_rad"]
    return float(np.mean(_second_half(los)) * _AS)


def _mean_difference_se_arcsec(a: Path, b: Path, batches: int = 8) -> float:
    """Standard error of the mean per-tick difference of two runs' LOS errors (second
    half), by batch means: the frames' errors are correlated over seconds, so the spread of
    the means of ``batches`` contiguous blocks, not of single ticks, is what the difference
    of the two means carries (Law & Kelton's batch-means estimator)."""
    la = _second_half(table_arrays(read_rows(a / "telemetry.csv"))["los_err_rad"])
    lb = _second_half(table_arrays(read_rows(b / "telemetry.csv"))["los_err_rad"])
    d = (la - lb)[np.isfinite(la - lb)]
    means = np.array([np.mean(c) for c in np.array_split(d, batches)])
    return float(np.std(means, ddof=1) / np.sqrt(batches) * _AS)


def _camera(out: Path, name: str) -> dict[str, np.ndarray]:
    return table_arrays(read_rows(out / "cameras" / f"{name}.csv"))


def _cob_bias_rad(out: Path, name: str) -> np.ndarray:
    cam = _camera(out, name)
    return np.array([np.nanmean(cam["cob_alpha_rad"]), np.nanmean(cam["cob_beta_rad"])])


def _sigma_rad(out: Path, cam: dict) -> float:
    """The camera's LOS σ as the filter weighs it: the centroid error model's white scatter
    and sub-pixel-phase error in quadrature, in its own pixels (gnc.centroid_error.IN_LOOP;
    the nucleus's photocentre bias is an angle, the same for both cameras)."""
    info = {c["name"]: c for c in json.loads((out / "cameras.json").read_text())["cameras"]}
    c = info[cam["name"]]
    sigma_px = float(np.hypot(IN_LOOP.scatter_px, IN_LOOP.floor_px))
    return sigma_px * np.radians(c["fov_deg"]) / c["size_px"]


@pytest.mark.slow
@pytest.mark.gl
def test_fused_los_no_worse_than_the_best_single_camera(tmp_path: Path) -> None:
    """Validation Test Description: for seeds 1, 2, 3 the 70 km/s fly-by at CA − 31 s is
    flown three times with the same 512², 20° star tracker: NAVCAM alone, the 30° wide-angle
    camera alone, and both fused. The fused estimate's mean LOS error (second half of the
    run) is no worse than the better single camera's, per seed, by more than two measured
    amounts plus twice the standard error of the difference of the two means (3, below),
    and on the mean over the seeds by more than their means:
    (1) the pull of the other camera's CoB bias, w·|b_wac − b_nav| with w = σ_nav²/(σ_nav² +
    σ_wac²) its weight in the fused update and b each camera's mean CoB offset measured in
    the fused run (a bias moves the fused LOS by its weight; it does not average away);
    (2) the change of the star tracker's attitude error between the fused and the single
    run (mean |Δ| per frame of its dpu_att_err): the LOS is referred to the star tracker's
    attitude, whose realisation differs when the pointing differs; (3) the two arms point
    slightly differently, so their NAVCAM images (and CoB errors) differ tick by tick: the
    difference of the two mean errors is itself an estimate, with a standard error measured
    by batch means of the per-tick difference. The wide-angle camera
    alone is clearly worse (its bias is 2.8× the NAVCAM's angle).

    The arms are comparable by construction: every camera's noise is seeded by its name
    (harness.orchestrator.loop) and drawn as common random numbers (dpu_interfaces.sim.
    camera), so adding the wide-angle camera leaves the NAVCAM's and the star tracker's
    noise as they were, and only the slightly different pointing changes their images: the
    star tracker's per-frame attitude errors agree across the arms to 0.02–0.12″, asserted
    < 0.5″ (its own error is ≈ 8″). Measured with the Gauss–Markov CoB-bias and attitude
    states (gnc issue #21): fused − NAVCAM = +0.28/+0.56/+1.21″ against tolerances of
    2.5/2.7/2.3″ (with white errors weighted by centroid_sigma_px: −0.12/+0.11/+0.07″
    against 0.33/0.39/0.27″)."""
    slack, worst = [], []
    for seed in (1, 2, 3):
        nav = _run(tmp_path / f"nav{seed}", [NAV, ST], seed)
        wac = _run(tmp_path / f"wac{seed}", [WAC, ST], seed)
        both = _run(tmp_path / f"all{seed}", [NAV, WAC, ST], seed)
        e_nav, e_wac, e_all = (_los_error_arcsec(o) for o in (nav, wac, both))
        best_out, best = (nav, e_nav) if e_nav <= e_wac else (wac, e_wac)
        s_nav, s_wac = _sigma_rad(both, NAV), _sigma_rad(both, WAC)
        w = s_nav**2 / (s_nav**2 + s_wac**2) if best_out is nav else s_wac**2 / (
            s_nav**2 + s_wac**2)
        pull = w * np.linalg.norm(_cob_bias_rad(both, "wac") - _cob_bias_rad(both, "navcam"))
        st_all = _second_half(_camera(both, "startracker")["dpu_att_err_rad"])
        st_best = _second_half(_camera(best_out, "startracker")["dpu_att_err_rad"])
        st_change = float(np.nanmean(np.abs(st_all - st_best)))
        se = _mean_difference_se_arcsec(both, best_out)
        tol = (pull + st_change) * _AS + 2.0 * se
        print(f"seed {seed}: navcam {e_nav:.2f}″, wac {e_wac:.2f}″, fused {e_all:.2f}″; "
              f"bias pull {pull * _AS:.2f}″, star-tracker change {st_change * _AS:.2f}″, "
              f"2 SE of the difference {2.0 * se:.2f}″")
        assert e_all <= best + tol, (seed, e_nav, e_wac, e_all, tol)
        assert st_change * _AS < 0.5  # the same star tracker realisation (its σ is ≈ 8″)
        assert e_wac > 1.5 * e_nav
        slack.append(tol)
        worst.append(e_all - best)
    assert np.mean(worst) <= np.mean(slack)
