"""What accuracy costs in time: coma methods against the float64 closed form, at 1024².

Scene: camera 8.3·10⁴ km from a 2 km nucleus (the seed paper's planes comparison range),
default five-bin coma, Sun abeam. Rows: analytic GL, analytic float64 reference, numeric
quadrature (renderer.quadrature, N ∈ {8, 32, 128, 512} samples per ray), planes
(renderer.planes, N ∈ {4, 16, 64, 256}, 256² textures). Errors: median and p99 relative
radiance error against the float64 closed form, "near" = rays passing within 20 nucleus
radii, "far" = the rest. The quadrature is timed and scored on a 16 384-ray subsample
(all near rays plus a random far sample) and its time scaled to 1024² rays. Planes'
ms/frame includes baking (the planes face one camera position). Writes
benchmarks/results/accuracy_vs_time.json and .png.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from renderer.coma import coma_radiance  # noqa: E402
from renderer.coma_model import default_coma  # noqa: E402
from renderer.gl.frame import GLRenderer  # noqa: E402
from renderer.planes import PlanesRenderer  # noqa: E402
from renderer.quadrature import quadrature_i_over_f  # noqa: E402
from renderer.radiometry import radiance_from_i_over_f  # noqa: E402
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Nucleus, Scene, Sun  # noqa: E402

SIZE = 1024
R_KM = 2.0
N_SUB = 16384


def stats(err: np.ndarray, near: np.ndarray) -> dict[str, float]:
    return {
        "near_median": float(np.median(err[near])), "near_p99": float(np.percentile(err[near], 99)),
        "far_median": float(np.median(err[~near])), "far_p99": float(np.percentile(err[~near], 99)),
    }


def timed(fn, repeats: int = 3) -> tuple[float, object]:
    out = fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    return (time.perf_counter() - t0) / repeats * 1e3, out


def main() -> None:
    scene = Scene(
        pose=CameraPose.looking_at((8.3e4, 0.0, 3e3)),
        camera=NAVCAM.with_size(SIZE, SIZE),
        sun=Sun(s_hat_N=(0.6, 0.8, 0.0)),
        comet=Comet(nucleus=Nucleus(radius_km=R_KM), coma=default_coma()),
        effects=Effects(nucleus=False, stars=False),
    )
    o = scene.pose.r_C
    d_N = scene.camera.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    near = np.linalg.norm(np.cross(o, d_N), axis=1) < 20 * R_KM
    coma, sun = scene.comet.coma, scene.sun
    t_ref0 = time.perf_counter()
    ref = coma_radiance(coma, sun, o, d_N, R_KM)
    rows: list[dict[str, object]] = []
    ms_ref = (time.perf_counter() - t_ref0) * 1e3
    rows.append({"method": "analytic float64 reference", "n": 0, "ms_frame": ms_ref,
                 **stats(np.zeros_like(ref), near)})
    gl = GLRenderer()
    ms, img = timed(lambda: gl.render(scene, read_geometry=False).radiance.ravel())
    rows.append({"method": "analytic GL (float32)", "n": 0, "ms_frame": ms,
                 **stats(np.abs(img - ref) / ref, near)})
    rng = np.random.default_rng(7)
    far_idx = rng.choice(np.flatnonzero(~near), N_SUB - int(near.sum()), replace=False)
    sub = np.concatenate([np.flatnonzero(near), far_idx])
    for n in (8, 32, 128, 512):
        t0 = time.perf_counter()
        q = radiance_from_i_over_f(
            quadrature_i_over_f(coma, sun, o, d_N[sub], R_KM, n_samples=n), sun.r_h_au
        )
        ms = (time.perf_counter() - t0) * 1e3 * (SIZE * SIZE) / sub.size
        rows.append({"method": "quadrature (subsample, time scaled)", "n": n, "ms_frame": ms,
                     **stats(np.abs(q - ref[sub]) / ref[sub], near[sub])})
    planes = PlanesRenderer(gl.ctx)
    for n in (4, 16, 64, 256):
        def frame(n: int = n) -> np.ndarray:
            planes.bake(scene, n, 256)
            return planes.render(scene).ravel()

        ms, img = timed(frame, repeats=1)
        rows.append({"method": "planes (bake + draw)", "n": n, "ms_frame": ms,
                     **stats(np.abs(img - ref) / ref, near)})
    print(f"{'method':38} {'N':>4} {'ms/frame':>10} {'near med':>9} {'near p99':>9} "
          f"{'far med':>9} {'far p99':>9}")
    for r in rows:
        print(f"{r['method']:38} {r['n']:>4} {r['ms_frame']:10.1f} {r['near_median']:9.2e} "
              f"{r['near_p99']:9.2e} {r['far_median']:9.2e} {r['far_p99']:9.2e}")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "accuracy_vs_time.json").write_text(
        json.dumps({"scene": "8.3e4 km, 1024², default coma", "near_pixels": int(near.sum()),
                    "rows": rows}, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in rows:
        label = f"{r['method']}" + (f" N={r['n']}" if r["n"] else "")
        err = max(float(r["near_p99"]), 1e-9)
        ax.scatter(r["ms_frame"], err, label=label)
    ax.set(xscale="log", yscale="log", xlabel="ms / frame at 1024²",
           ylabel="p99 relative error near nucleus (floor 1e-9)",
           title="Coma: accuracy vs time at 8.3·10⁴ km")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "accuracy_vs_time.png", dpi=120)
    planes.release()
    gl.release()


if __name__ == "__main__":
    main()
