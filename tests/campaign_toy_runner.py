"""A cheap but real run function for the campaign tests (``campaign_toy_runner:run_spec``).

It applies the run's overrides to a small scenario, renders a 32×32 coma I/F image with
:func:`renderer.coma.coma_i_over_f` (the closed-form renderer core) around the nucleus, adds
seeded multiplicative noise, and reports the peak and mean I/F. Knobs make it slow
(``knobs.sleep_s``), kill its own process (``knobs.crash``: once/always) or raise
(``knobs.fail``), to exercise backpressure, retries and restarts; ``knobs.child: true``
starts a child process (as a run's simulated DPU is) and writes its pid to ``child.pid``.

Assumptions and limitations: a test helper, not a campaign runner for real scenarios.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from harness.campaigns.overrides import apply_overrides
from harness.campaigns.runner import RunResult, RunSpec
from renderer.coma import coma_i_over_f
from renderer.coma_model import default_coma
from renderer.scene import NAVCAM, CameraPose, Sun


def render_i_over_f(afrho_cm: float, activity: float, size_px: int, range_km: float,
                    radius_km: float) -> np.ndarray:
    """The coma's I/F image (size, size) seen from ``range_km`` looking at the nucleus."""
    pose = CameraPose.looking_at((0.0, -range_km, 0.0))
    d_C = NAVCAM.with_size(size_px, size_px).ray_directions_C().reshape(-1, 3)
    d_N = d_C @ pose.dcm_CN  # rows: dcm_NC @ d_C
    sun = Sun(s_hat_N=(1.0, 0.0, 0.0))
    coma = default_coma(afrho_cm, activity)
    return coma_i_over_f(coma, sun, pose.r_C, d_N, radius_km).reshape(size_px, size_px)


def run_spec(spec: RunSpec) -> RunResult:
    scenario = apply_overrides(yaml.safe_load(Path(spec.scenario_path).read_text()),
                               spec.overrides)
    knobs = scenario.get("knobs", {})
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    crash = knobs.get("crash", "never")
    marker = out / ".crashed"
    if crash == "always" or (crash == "once" and not marker.exists()):
        marker.touch()
        os._exit(17)  # a hard crash: no exception, no cleanup
    if knobs.get("child"):
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
        (out / "child.pid").write_text(str(child.pid))
    if knobs.get("fail"):
        raise ValueError(f"run {spec.run_index} was told to fail")
    time.sleep(float(knobs.get("sleep_s", 0.0)))
    comet, camera = scenario["comet"], scenario["camera"]
    img = render_i_over_f(float(comet["afrho_cm"]), float(comet["activity"]),
                          int(camera["size_px"]), float(camera["range_km"]),
                          float(comet["radius_km"]))
    rng = np.random.default_rng(spec.seed)
    noisy = img * (1.0 + float(scenario["noise"]["rel_sigma"]) * rng.standard_normal(img.shape))
    np.save(out / "i_over_f.npy", img)
    metrics = {
        "peak_i_over_f": float(img.max()),
        "mean_i_over_f": float(img.mean()),
        "noisy_peak_i_over_f": float(noisy.max()),
    }
    (out / "metrics.json").write_text(json.dumps(metrics))
    if knobs.get("log_path"):
        with open(knobs["log_path"], "a") as f:
            f.write(f"{spec.run_index}\n")
    return RunResult(status="succeeded", metrics=metrics,
                     artifacts={"i_over_f": str(out / "i_over_f.npy")})
