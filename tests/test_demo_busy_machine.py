"""The main job on a fresh, busy machine (issue #16): the demo's first 10 s from empty caches
with both cores taken by other CPU-bound processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "campaigns" / "scenarios" / "flyby.yaml"
T_START_S = -142.5  # flyby.yaml's time.t_start_s


@pytest.mark.slow
def test_demo_first_10_s_completes_from_empty_caches_on_loaded_cores(tmp_path: Path) -> None:
    """Validation Test Description: the shipped 3-camera demo scenario (flyby.yaml: three
    sim-DPU processes on pty serial links, GL renderer) run for its first 10 s of loop time
    (200 ticks) with COMET_HIL_CACHE, XDG_CACHE_HOME, MESA_SHADER_CACHE_DIR and the bytecode
    cache (PYTHONPYCACHEPREFIX) all pointing at empty folders, and two CPU-bound processes
    keeping both cores busy. It must complete: exit status 0, status.json 'complete' with 200
    ticks and no lost packet. Before #16 it stopped in the first tick with DpuLostError (the
    watchdog counted the time spent starting the other DPUs as the first DPU's silence)."""
    caches = {k: tmp_path / k.lower() for k in
              ("COMET_HIL_CACHE", "XDG_CACHE_HOME", "MESA_SHADER_CACHE_DIR", "PYTHONPYCACHEPREFIX")}
    for d in caches.values():
        d.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{k: str(v) for k, v in caches.items()})
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    out = tmp_path / "run"
    try:
        res = subprocess.run(
            [sys.executable, "-m", "harness.cli", "run", str(SCENARIO), "--out", str(out),
             "--set", f"time.t_end_s={T_START_S + 10.0}", "--quiet"],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500,
        )
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "complete" and status["frames"] == 200, status
    assert status["packets_lost"] == 0, status
