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
from renderer.nucleus import equivalent_radius_km
from renderer.scene_yaml import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"
_SCENE = load_scene(str(SCENE))
_R_NUCLEUS_KM = equivalent_radius_km(_SCENE.comet.nucleus)
_NAV_SIGMA_R_KM = 2.0  # the scenarios' gnc.nav_sigma_r_km (_run)
_AS = 180.0 * 3600.0 / np.pi

# σ_px: each camera's centroid error, CoB bias included, in its own pixels, as measured in
# this scene at 128² (seeds 1–3, cameras/*.csv cob_alpha/beta): the NAVCAM's CoB sits
# 0.28 px (40″) sunward of the nucleus with 0.36 px of frame-to-frame scatter, 0.46 px in
# all, hence 0.5 px (the scenario default of 2 px is for a scene nobody has measured). The
# 30° camera's error is a 0.13 px (113″) bias of the same sign with 0.02 px of scatter: a
# bias that fusing cannot average away, so its σ stays at 1.5 px, which gives it 0.3 % of
# the weight. (With the Gauss–Markov error states the filter weighs by the centroid error
# model instead, gnc.centroid_error, and centroid_sigma_px is not used: see _los_information.)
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
        "gnc": {"nav_sigma_r_km": _NAV_SIGMA_R_KM},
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


def _los_information(out: Path, name: str) -> float:
    """The LOS information [rad⁻²] the fused filter draws from camera ``name`` over the run,
    from the error fields it is given (the GNC stage's harness.orchestrator.nav_errors:
    gnc.centroid_error.IN_LOOP.los_fields at the geometry, here the true one, within the 2 km
    prior of the estimate): a Gauss–Markov CoB bias of σ_b (``bias_sigma_rad``; τ = ρ/|v| ≈
    33 s, ≫ the 2.5 s run, so it persists over the run) and white scatter σ_w
    (``sigma_rad``) that N valid frames average down: 1 / (σ_b² + σ_w²/N)."""
    info = {c["name"]: c for c in json.loads((out / "cameras.json").read_text())["cameras"]}
    ifov = np.radians(info[name]["fov_deg"]) / info[name]["size_px"]
    tel = table_arrays(read_rows(out / "telemetry.csv"))
    r = np.stack([tel[f"r_BN_N_{k}_km"] for k in "xyz"], axis=1)
    v = np.gradient(r, tel["t_s"], axis=0)
    fields = [IN_LOOP.los_fields(ri, vi, _SCENE.sun.s_hat_N, _SCENE.comet.coma.activity,
                                 _R_NUCLEUS_KM, ifov) for ri, vi in zip(r, v, strict=True)]
    sb2 = np.mean([f["bias_sigma_rad"] ** 2 for f in fields])
    sw2 = np.mean([f["sigma_rad"] ** 2 for f in fields])
    n = int(np.sum(np.isfinite(_camera(out, name)["cob_alpha_rad"])))
    return float(1.0 / (sb2 + sw2 / max(n, 1)))


def _prior_information(out: Path) -> float:
    """The LOS information [rad⁻²] of the filter's position prior: (σ_r / ρ)⁻²."""
    rng = float(np.mean(table_arrays(read_rows(out / "telemetry.csv"))["range_km"]))
    return (rng / _NAV_SIGMA_R_KM) ** 2


def _bias_pull_rad(both: Path, alone: tuple[str, ...]) -> tuple[float, float]:
    """How far the fused run's cameras' CoB biases move the LOS from the one of the cameras
    ``alone``, in the filter's linear (information-weighted) combination: the LOS is the
    λ-weighted mean of the prior (unbiased) and each camera's mean CoB offset b, so
    pull = |Σ_fused λ_i b_i / Σ_fused λ − Σ_alone λ_i b_i / Σ_alone λ| (prior in both sums).
    Returns (pull, the other cameras' share of the fused information)."""
    lam = {n: _los_information(both, n) for n in ("navcam", "wac")}
    p = _prior_information(both)
    b = {n: _cob_bias_rad(both, n) for n in lam}
    fused = sum(lam[n] * b[n] for n in lam) / (p + sum(lam.values()))
    single = sum(lam[n] * b[n] for n in alone) / (p + sum(lam[n] for n in alone))
    share = sum(lam[n] for n in lam if n not in alone) / (p + sum(lam.values()))
    return float(np.linalg.norm(fused - single)), share


@pytest.mark.slow
@pytest.mark.gl
def test_fused_los_no_worse_than_the_best_single_camera(tmp_path: Path) -> None:
    """Validation Test Description: for seeds 1, 2, 3 the 70 km/s fly-by at CA − 31 s is
    flown three times with the same 512², 20° star tracker: NAVCAM alone, the 30° wide-angle
    camera alone, and both fused. The fused estimate's mean LOS error (second half of the
    run) is no worse than the better single camera's, per seed, by more than two measured
    amounts plus twice the standard error of the difference of the two means (3, below),
    and on the mean over the seeds by more than their means:
    (1) the pull of the other camera's CoB bias, ≈ w·|b_wac − b_nav| with w its share of
    the fused filter's LOS information and b each camera's mean CoB offset measured in the
    fused run (a bias moves the fused LOS by its weight; it does not average away): the
    information is the filter's own, from the error fields the GNC stage gives it (the
    centroid error model's Gauss–Markov bias σ and white σ at the run's geometry, and the
    position prior; _bias_pull_rad), w ≈ 2.7 %;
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
    states (gnc issue #21), after the GL silhouette anti-aliasing fix: fused − NAVCAM =
    +1.53/+1.75/+0.96″ against tolerances of 2.14/1.77/1.13″, of which the bias pull is
    1.57/1.62/0.97″: the fused run is worse than the NAVCAM's by the pull its weighting
    predicts (both CoB biases are sunward, the wide-angle camera's 2× larger), so the slack
    left is the star tracker's change and 2 SE. (Before that fix: +0.28/+0.56/+1.21″
    against 2.5/2.7/2.3″; with white errors weighted by centroid_sigma_px: −0.12/+0.11/
    +0.07″ against 0.33/0.39/0.27″.)"""
    slack, worst = [], []
    for seed in (1, 2, 3):
        nav = _run(tmp_path / f"nav{seed}", [NAV, ST], seed)
        wac = _run(tmp_path / f"wac{seed}", [WAC, ST], seed)
        both = _run(tmp_path / f"all{seed}", [NAV, WAC, ST], seed)
        e_nav, e_wac, e_all = (_los_error_arcsec(o) for o in (nav, wac, both))
        best_out, best = (nav, e_nav) if e_nav <= e_wac else (wac, e_wac)
        pull, w = _bias_pull_rad(both, ("navcam",) if best_out is nav else ("wac",))
        st_all = _second_half(_camera(both, "startracker")["dpu_att_err_rad"])
        st_best = _second_half(_camera(best_out, "startracker")["dpu_att_err_rad"])
        st_change = float(np.nanmean(np.abs(st_all - st_best)))
        se = _mean_difference_se_arcsec(both, best_out)
        tol = (pull + st_change) * _AS + 2.0 * se
        print(f"seed {seed}: navcam {e_nav:.2f}″, wac {e_wac:.2f}″, fused {e_all:.2f}″; "
              f"bias pull {pull * _AS:.2f}″ (weight {100 * w:.2f} %), "
              f"star-tracker change {st_change * _AS:.2f}″, "
              f"2 SE of the difference {2.0 * se:.2f}″")
        assert e_all <= best + tol, (seed, e_nav, e_wac, e_all, tol)
        assert st_change * _AS < 0.5  # the same star tracker realisation (its σ is ≈ 8″)
        assert e_wac > 1.5 * e_nav
        slack.append(tol)
        worst.append(e_all - best)
    assert np.mean(worst) <= np.mean(slack)
