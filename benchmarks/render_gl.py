"""Throughput of the GL renderer (coma + nucleus + stars, with readback) on this machine.

Prints frames/s at 512², 1024², 2048², the speed-up over the float64 numpy reference
(renderer.coma.coma_radiance, coma only) at 1024² in the same run, and the GL coma's max
relative error over the hard-case suite of tests/test_gl_coma.py. Writes
benchmarks/results/render_gl.json.

Scene: camera 1000 km from a 3 × 2 × 1.5 km ellipsoid nucleus (rasterised mesh, rays
ended at its surface), default five-bin coma, 300 stars.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from test_gl_coma import CASES, coma_only, max_rel_err, reference  # noqa: E402

from renderer.coma import coma_radiance  # noqa: E402
from renderer.coma_model import default_coma  # noqa: E402
from renderer.gl.frame import GLRenderer  # noqa: E402
from renderer.gl.star_pass import StarSplats  # noqa: E402
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Nucleus, Scene, Sun  # noqa: E402

SIZES = (512, 1024, 2048)
MIN_SECONDS = 1.5


def bench_scene(size: int) -> Scene:
    nuc = Nucleus(shape="ellipsoid", semi_axes_km=(3.0, 2.0, 1.5), radius_km=1.4)
    return Scene(
        pose=CameraPose.looking_at((1000.0, 50.0, 20.0)),
        camera=NAVCAM.with_size(size, size),
        sun=Sun(s_hat_N=(0.6, 0.8, 0.0)),
        comet=Comet(nucleus=nuc, coma=default_coma()),
        effects=Effects(stars=True),
    )


def bench_stars(size: int, rng: np.random.Generator) -> StarSplats:
    n = 300
    return StarSplats.of(rng.uniform(0, size - 1, n), rng.uniform(0, size - 1, n),
                         10.0 ** rng.uniform(-15, -12, n))


def fps(renderer: GLRenderer, scene: Scene, stars: StarSplats) -> float:
    renderer.render(scene, stars=stars, read_geometry=False)  # warm-up: shader compile
    n, t0 = 0, time.perf_counter()
    while True:
        renderer.render(scene, stars=stars, read_geometry=False)
        n += 1
        dt = time.perf_counter() - t0
        if dt >= MIN_SECONDS and n >= 3:
            return n / dt


def main() -> None:
    rng = np.random.default_rng(3)
    renderer = GLRenderer()
    result: dict[str, float] = {}
    print(f"{'size':>6} {'fps':>8} {'ms/frame':>9}")
    for size in SIZES:
        f = fps(renderer, bench_scene(size), bench_stars(size, rng))
        result[f"fps_{size}"] = f
        print(f"{size:>6} {f:8.1f} {1e3 / f:9.1f}")
    scene = bench_scene(1024)
    d_N = scene.camera.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    t0 = time.perf_counter()
    coma_radiance(scene.comet.coma, scene.sun, scene.pose.r_C, d_N, 1.4)
    t_ref = time.perf_counter() - t0
    result["reference_ms_1024"] = 1e3 * t_ref
    result["speedup_vs_reference_1024"] = t_ref * result["fps_1024"]
    errs = [max_rel_err(renderer.render(coma_only(s)).radiance, reference(s)) for _, s in CASES]
    result["max_rel_err_hard_cases"] = max(errs)
    renderer.release()
    print(f"numpy reference (coma only, float64) at 1024²: {1e3 * t_ref:.0f} ms/frame")
    print(f"speed-up GL (coma+nucleus+stars+readback) vs reference at 1024²: "
          f"{result['speedup_vs_reference_1024']:.1f}×")
    worst = result["max_rel_err_hard_cases"]
    print(f"max relative error over {len(CASES)} hard cases: {worst:.2e}")
    out = ROOT / "benchmarks" / "results" / "render_gl.json"
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
