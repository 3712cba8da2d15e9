"""Benchmark: the float64 reference renderer's time per frame at 512² and 1024².

Renders the four example scenes (far, mid, close, inside) at each size, a few repeats
each, and prints the median ms/frame per layer configuration. Writes
benchmarks/results/render_reference.json. Times are wall-clock on this machine and only
comparable within one run.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import time
from pathlib import Path

from renderer.reference import render
from renderer.scene_yaml import load_scene
from renderer.stars import hipparcos

ROOT = Path(__file__).resolve().parent.parent
SCENES = ("far", "mid", "close", "inside")
SIZES = (512, 1024)
REPEATS = 3


def main() -> None:
    hipparcos()  # load the catalogue (and its cache) outside the timed region
    results: dict[str, dict[str, float]] = {}
    print(f"{'scene':8s} " + " ".join(f"{s:>10d}²" for s in SIZES) + "   [ms/frame, median of 3]")
    for name in SCENES:
        base = load_scene(ROOT / "campaigns" / "scenes" / f"{name}.yaml")
        row = {}
        for size in SIZES:
            scene = dataclasses.replace(base, camera=base.camera.with_size(size, size))
            render(scene)  # warm-up: mesh load, caches
            times = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                render(scene)
                times.append(time.perf_counter() - t0)
            row[f"ms_{size}"] = 1e3 * statistics.median(times)
        results[name] = row
        print(f"{name:8s} " + " ".join(f"{row[f'ms_{s}']:11.0f}" for s in SIZES))
    summary = {
        **{
            f"ms_per_frame_{size}": statistics.median(r[f"ms_{size}"] for r in results.values())
            for size in SIZES
        },
        "per_scene": results,
        "machine": platform.platform(),
        "python": platform.python_version(),
    }
    out = ROOT / "benchmarks" / "results" / "render_reference.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    medians = ", ".join(f"{summary[f'ms_per_frame_{s}']:.0f} ms at {s}²" for s in SIZES)
    print(f"median over scenes: {medians} → {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
