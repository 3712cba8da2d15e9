"""Benchmark: the display, camera and DPU stages of the closed loop, one by one, at 1024².

Records one closed-loop tick's inputs for every frame of two short runs of the demo's
NAVCAM alone (campaigns/scenarios/flyby_navcam.yaml, GL renderer, in-process DPU):
``close`` — the benchmark window of ``benchmarks/closed_loop.py`` around closest approach
(1000 km, the nucleus resolved, a bright coma) — and ``far`` — the start of the fly-by (10⁴
km, a point-like nucleus, millisecond exposures). It then replays them through the stages this
benchmark covers, timing each: the smear (``SimulatedCamera.smear``), the display driver
(``DisplayDriver.drive_levels``), the virtual sink (``VirtualDisplaySink.show``), the camera
(``SimulatedCamera.expose``) and the DPU (``SimulatedDpu.process``, state carried frame to
frame as in the loop). Prints a table of median ms per frame and writes
benchmarks/results/chain_stages.json. Wall-clock on this shared 2-core machine: compare
within one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import harness.orchestrator.loop as loop_mod
from dpu_interfaces.sim.pipeline import _intrinsics, build_pipeline
from harness.orchestrator.chain import ImageChain
from harness.orchestrator.dpu_session import InProcessDpu
from harness.orchestrator.loop import Orchestrator
from harness.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "campaigns" / "scenarios" / "flyby_navcam.yaml"
WINDOWS = {"close": (-1.0, 1.0), "far": (-142.5, -140.5)}


def _record(t_start_s: float, t_end_s: float, tmp: Path) -> tuple[list[dict[str, Any]], Any]:
    """Run the loop over the window; return each tick's stage inputs and the DPU config."""
    sc = load_scenario(
        SCENARIO,
        {
            "render.size_px": 1024,
            "dpu.link": "inprocess",
            "time.t_start_s": t_start_s,
            "time.t_end_s": t_end_s,
            "dust.sampled": True,
        },
    )
    orch = Orchestrator(sc, tmp)
    orch.configure()
    ticks: list[dict[str, Any]] = []
    chain = orch.units[0].chain  # the NAVCAM's image chain
    chain_frame = chain.frame

    def frame(scene, omega, exposure_s, smear=True, quantise=True, **kw):  # noqa: ANN001, ANN003, ANN202
        out = chain_frame(scene, omega, exposure_s, smear=smear, quantise=quantise, **kw)
        ticks.append(
            {
                "radiance": out.radiance.astype(np.float32),
                "omega": np.asarray(omega, dtype=np.float64),
                "exposure_s": float(exposure_s),
                "smear": smear,
                "quantise": quantise,
            }
        )
        return out

    class _Recording(InProcessDpu):
        def exchange(self, frame_id, shown, t_mid_ns):  # noqa: ANN001, ANN202
            ticks[-1].update(shown=np.array(shown), t_mid_ns=int(t_mid_ns))
            return super().exchange(frame_id, shown, t_mid_ns)

    configs: list[Any] = []

    def session(link_kind, config, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        configs.append(config)
        return _Recording(config)

    chain.frame = frame  # type: ignore[method-assign]
    original = loop_mod.open_dpu_session
    loop_mod.open_dpu_session = session
    try:
        summary = orch.run()
    finally:
        loop_mod.open_dpu_session = original
    if not summary.complete:
        raise RuntimeError(f"recording run failed: {summary.error}")
    return ticks, configs[0]


def _replay(ticks: list[dict[str, Any]], config: Any, chain: Any) -> dict[str, list[float]]:
    """Time each stage on the recorded inputs (the DPU's state carried as in the loop)."""
    pipe = build_pipeline(config)
    ms: dict[str, list[float]] = {k: [] for k in ("smear", "drive", "sink", "camera", "dpu")}
    s = chain.settings
    for k, tk in enumerate(ticks):
        t0 = time.perf_counter()
        img = tk["radiance"]
        if tk["smear"]:
            img = chain._smearer.smear(img, tk["exposure_s"], tk["omega"])
        t1 = time.perf_counter()
        peak = float(np.max(img))
        chain.driver.scene_gain = s.headroom * s.max_radiance / peak if peak > 0 else 1.0
        drive = chain.driver.drive_levels(img.astype(np.float64))
        t2 = time.perf_counter()
        chain.sink.show(drive)
        t3 = time.perf_counter()
        exposure_s = pipe.dpu.next_exposure_s
        frame = pipe.camera.expose(tk["shown"], exposure_s, tk["t_mid_ns"])
        t4 = time.perf_counter()
        pipe.dpu.process(k, frame.image_dn, tk["t_mid_ns"], exposure_s)
        t5 = time.perf_counter()
        for name, a, b in (
            ("smear", t0, t1),
            ("drive", t1, t2),
            ("sink", t2, t3),
            ("camera", t3, t4),
            ("dpu", t4, t5),
        ):
            ms[name].append(1e3 * (b - a))
    ms["lis_attempts"] = [float(pipe.dpu.lis_attempts)]
    return ms


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2, help="replays of each recording")
    args = p.parse_args()
    results: dict[str, dict[str, float]] = {}
    for name, (t0, t1) in WINDOWS.items():
        with tempfile.TemporaryDirectory() as tmp:
            ticks, config = _record(t0, t1, Path(tmp) / name)
            display = load_scenario(SCENARIO, {"render.size_px": 1024}).display
            runs = [
                _replay(ticks, config, ImageChain(_intrinsics(config), display, "gl", seed=3))
                for _ in range(args.repeats)
            ]
        skip = 2  # the first frames: acquisition from the initial exposure
        row = {
            k: float(min(statistics.median(r[k][skip:]) for r in runs))
            for k in ("smear", "drive", "sink", "camera", "dpu")
        }
        row["display"] = row["smear"] + row["drive"] + row["sink"]
        row["lis_attempts"] = runs[0]["lis_attempts"][0]
        row["frames"] = float(len(ticks))
        results[name] = row
    print(
        f"{'window':8s} {'smear':>7s} {'drive':>7s} {'sink':>7s} {'display':>8s} "
        f"{'camera':>7s} {'DPU':>7s} {'LIS':>5s}   [median ms per frame, 1024²]"
    )
    for name, r in results.items():
        print(
            f"{name:8s} {r['smear']:7.1f} {r['drive']:7.1f} {r['sink']:7.1f} {r['display']:8.1f} "
            f"{r['camera']:7.1f} {r['dpu']:7.1f} {int(r['lis_attempts']):3d}/{int(r['frames'])}"
        )
    out = ROOT / "benchmarks" / "results" / "chain_stages.json"
    out.write_text(json.dumps({"stage_ms_1024": results}, indent=2) + "\n")
    print(f"→ {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
