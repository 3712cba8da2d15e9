"""Navigation consistency through the whole image chain: Monte Carlo closed-loop fly-bys.

Usage: ``python benchmarks/nav_consistency.py [--runs N] [--out PATH] [--size PX]
[--rate HZ] [--errors gauss_markov white ...] [--speeds 15 70]``

For each fly-by speed (15 and 70 km/s, 1000 km miss, the demo's scene) and each navigation
error model, N seeded closed-loop runs of the single-NAVCAM campaign scenario
(``campaigns/scenarios/campaign_flyby.yaml``: render (GL) → display → camera → DPU (in
process) → filter → guidance → control), from CA − 75 s to CA + 60 s at 4 Hz, dust
impacts off (they move the boresight, not the filter's consistency). Each run's initial
estimate is drawn from the filter's prior (seeded), so the NEES of the [r, v]
estimate is χ²(6) if the filter is consistent.

Metrics per model (all runs of both speeds pooled), written to
``benchmarks/results/nav_consistency.json``:

- ``nees_inside_fraction_ca``: share of the (run, tick) pairs within ±60 s of CA whose NEES
  lies inside the two-sided 95 % χ²(6) band [1.24, 14.45] (0.95 for a consistent filter);
- ``nees_inside_fraction_all``: the same over every tick after the first 10 s (the prior's
  first update);
- ``nees_mean_ca``: the mean NEES near CA (6 for a consistent filter);
- ``nav_err_over_sigma_max_p95``: the 95th percentile over runs of each run's largest
  |error| / σ of a position axis within ±60 s of CA;
- ``final_position_error_km_median``: median over runs of the position error at the end;
- ``fused_los_error_close_urad_median``: median over runs of the fused LOS error's RMS
  where the range is below twice its minimum (the metric of harness.metrics).

Each run prints (and ``nav_err_over_sigma_max_at`` keeps) where its largest error/σ happens:
the axis, the time from CA and the range — where to look for what the filter does not model.

Assumptions and limitations: one camera, no star tracker (the LOS is referred to the
truth perturbed by the scenario's attitude knowledge σ, white); the demo's three-camera
chain is checked separately (README, navigation consistency).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness.metrics import table_arrays  # noqa: E402
from harness.orchestrator.loop import Orchestrator  # noqa: E402
from harness.orchestrator.telemetry import read_rows  # noqa: E402
from harness.scenario import load_scenario  # noqa: E402

SCENARIO = ROOT / "campaigns" / "scenarios" / "campaign_flyby.yaml"
RESULTS = ROOT / "benchmarks" / "results"
WINDOWS_S = {15.0: (-75.0, 60.0), 70.0: (-75.0, 60.0)}
CA_HALF_S = 60.0
BAND = tuple(float(b) for b in chi2.ppf([0.025, 0.975], 6))


def _run(v_km_s: float, seed: int, errors: str, size_px: int, rate_hz: float,
         tmp: Path) -> dict[str, np.ndarray]:
    t0, t1 = WINDOWS_S[v_km_s]
    sc = load_scenario(
        SCENARIO,
        {
            "seed": seed,
            "trajectory.v_rel_km_s": v_km_s,
            "time.t_start_s": t0,
            "time.t_end_s": t1,
            "time.camera_rate_hz": rate_hz,
            "render.size_px": size_px,
            "dust.sampled": False,
        },
    )
    out = tmp / f"{errors}_{v_km_s:g}_{seed}"
    summary = Orchestrator(sc, out, nav_errors=errors).run()
    if not summary.complete:
        raise RuntimeError(f"run {out} did not complete: {summary.error}")
    return table_arrays(read_rows(out / "telemetry.csv"))


def _los_close_rms(tel: dict[str, np.ndarray]) -> float:
    rng = tel["range_km"]
    close = rng < 2.0 * float(np.min(rng))
    return float(np.sqrt(np.mean(tel["los_err_rad"][close] ** 2))) * 1e6


def summarise(tels: list[dict[str, np.ndarray]]) -> dict[str, float]:
    inside_ca, inside_all, nees_ca, eos, final, los = [], [], [], [], [], []
    where: list[list[object]] = []
    for tel in tels:
        t, q = tel["t_s"], tel["nav_nees"]
        ca = np.abs(t) <= CA_HALF_S
        settled = t >= t[0] + 10.0
        ok = (q > BAND[0]) & (q < BAND[1])
        inside_ca.append(ok[ca])
        inside_all.append(ok[settled])
        nees_ca.append(q[ca])
        e = np.stack([tel[f"nav_err_N_{c}_km"] / tel[f"nav_sigma_N_{c}_km"] for c in "xyz"], 1)
        eos.append(float(np.max(np.abs(e[ca]))))
        i = int(np.argmax(np.max(np.abs(np.where(ca[:, None], e, 0.0)), axis=1)))
        where.append([float(t[i]), "xyz"[int(np.argmax(np.abs(e[i])))],
                      float(tel["range_km"][i])])
        final.append(float(tel["nav_err_km"][-1]))
        los.append(_los_close_rms(tel))
    return {
        "runs": len(tels),
        "nees_inside_fraction_ca": float(np.mean(np.concatenate(inside_ca))),
        "nees_inside_fraction_all": float(np.mean(np.concatenate(inside_all))),
        "nees_mean_ca": float(np.mean(np.concatenate(nees_ca))),
        "nav_err_over_sigma_max_p95": float(np.percentile(eos, 95)),
        "nav_err_over_sigma_max_median": float(np.median(eos)),
        "final_position_error_km_median": float(np.median(final)),
        "fused_los_error_close_urad_median": float(np.median(los)),
        "nav_err_over_sigma_max_per_run": eos,
        "nav_err_over_sigma_max_at": where,  # [t − t_CA [s], axis, range [km]] of each run's
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100, help="runs per speed and model")
    ap.add_argument("--out", type=Path, default=RESULTS / "nav_consistency.json")
    ap.add_argument("--size", type=int, default=128, help="image size [px]")
    ap.add_argument("--rate", type=float, default=4.0, help="camera rate [Hz]")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    ap.add_argument("--errors", nargs="+", default=["white", "gauss_markov"],
                    choices=["white", "gauss_markov"])
    ap.add_argument("--speeds", nargs="+", type=float, default=sorted(WINDOWS_S),
                    choices=sorted(WINDOWS_S), help="fly-by speeds [km/s] (default: all)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs must be ≥ 1, got {args.runs}")
    result: dict[str, object] = {
        "runs_per_speed": args.runs,
        "size_px": args.size,
        "camera_rate_hz": args.rate,
        "speeds_km_s": sorted(args.speeds),
        "windows_s": {f"{v:g}": w for v, w in WINDOWS_S.items()},
        "nees_band_95": BAND,
    }
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = str(args.keep) if args.keep is not None else tmp_dir
        for errors in args.errors:
            tels: list[dict[str, np.ndarray]] = []
            per_speed: dict[str, dict[str, float]] = {}
            t_wall = time.perf_counter()
            for v in sorted(args.speeds):
                runs = []
                for k in range(args.runs):
                    runs.append(_run(v, 1000 + k, errors, args.size, args.rate, Path(tmp)))
                    one = summarise(runs[-1:])
                    t_at, axis, rng_at = one["nav_err_over_sigma_max_at"][0]  # type: ignore[index]
                    # where each run's worst error/σ happens: the place to look for its cause
                    print(f"{errors} {v:g} km/s seed {1000 + k}: error/σ max "
                          f"{one['nav_err_over_sigma_max_median']:.2f} on {axis} at CA "
                          f"{t_at:+.2f} s ({rng_at:.0f} km), NEES inside "
                          f"{one['nees_inside_fraction_ca']:.3f}", flush=True)
                per_speed[f"{v:g}"] = summarise(runs)
                tels += runs
            res = summarise(tels)
            res["per_speed"] = per_speed  # type: ignore[assignment]
            res["wall_s"] = time.perf_counter() - t_wall
            result[errors] = res
            print(f"\n{errors}: {args.runs} runs per speed, {args.size}² at {args.rate:g} Hz")
            print(f"{'metric':36} {'all':>9} " + " ".join(f"{k + ' km/s':>10}" for k in per_speed))
            v_key = next(iter(per_speed))
            for key, val in res.items():
                if isinstance(val, float) and key != "wall_s" and key in per_speed[v_key]:
                    cells = " ".join(f"{per_speed[k][key]:10.3f}" for k in per_speed)
                    print(f"{key:36} {val:9.3f} {cells}")
    for errors in args.errors:
        if not math.isfinite(float(result[errors]["nees_mean_ca"])):  # type: ignore[index]
            raise RuntimeError(f"{errors}: NEES not finite")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
