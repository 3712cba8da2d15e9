"""What the GL silhouette supersampling costs, and how close it brings GL to the reference.

Cost: the warm GL frame (as the closed loop draws it: ``read_geometry=False``, the scene's
own coma settings, no stars) with the supersampling on and off
(``NucleusPass.supersample_silhouette``), alternated in one process, the fastest of
``--repeats`` each, at 512² and 1024², on the demo's NAVCAM geometry
(campaigns/scenarios/flyby.yaml: campaigns/scenes/close.yaml's 67P-like nucleus, a 1000 km
fly-by at 70 km/s) 30 s before closest approach (2 326 km) and at closest approach
(1 000 km), and on the ``inside`` scene (the limb across the frame: the most edge pixels of
the shipped scenes). With each: the plan (ss, edge pixels, tiles, sub-pixels, draws: the
indirect draw commands, up to two a tile, in one multi-draw call per atlas) and the peak of
Python-side allocations during the frame (tracemalloc: the edge mask's read-back, the face
lists; the GL side is the one fixed 2048 × 512 atlas, two RGBA32F targets + depth,
36 MiB, and the edge mask and list textures).

Accuracy (``--accuracy``): the four shipped scenes at 1024² with the nucleus's light on,
stars off, per-pixel coma: the 99.9th percentile and the maximum of |GL − ref|/ref over
pixels above 1e-6 of the peak and the total flux − 1 (the bounds of issue #18: 1e-4, 1e-3).

Prints tables; writes benchmarks/results/gl_silhouette.json and gl_silhouette.png. On a
shared machine compare the ratios (the load average is printed beside them).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this tree's packages, not an installed checkout's

from renderer.gl.frame import GLRenderer  # noqa: E402
from renderer.gl.nucleus_pass import NucleusPass, SupersamplePlan  # noqa: E402
from renderer.reference import render  # noqa: E402
from renderer.scene import CameraPose, Scene  # noqa: E402
from renderer.scene_yaml import load_scene  # noqa: E402

SCENES = ROOT / "campaigns" / "scenes"
GEOMETRIES = {  # camera position [km] in N, as in close.yaml's fly-by (nucleus at the origin)
    "navcam_2326km": (-2100.0, 1000.0, 0.0),
    "navcam_closest_1000km": (0.0, 1000.0, 0.0),
}


def _scene(name: str, size: int, r_km: tuple[float, float, float] | None) -> Scene:
    sc = load_scene(SCENES / f"{name}.yaml")
    sc = dataclasses.replace(sc, camera=sc.camera.with_size(size, size),
                             effects=dataclasses.replace(sc.effects, stars=False))
    if r_km is not None:
        sc = dataclasses.replace(sc, pose=CameraPose.looking_at(r_km, v_CN_N_km_s=(70.0, 0, 0)))
    return sc


def _plan(r: GLRenderer) -> tuple[SupersamplePlan | None, int]:
    passes = list(r._nucleus.values())  # the renderer's nucleus passes (one here)
    return (passes[0].last_plan, passes[0].last_draws) if passes else (None, 0)


def _frame(r: GLRenderer, sc: Scene, on: bool) -> tuple[float, int]:
    """[s] one warm frame, and [B] the peak of Python allocations during it."""
    NucleusPass.supersample_silhouette = on
    tracemalloc.start()
    t0 = time.perf_counter()
    r.render(sc, read_geometry=False)
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return dt, peak


def cost(r: GLRenderer, repeats: int) -> list[dict[str, object]]:
    rows = []
    cases = [(g, "close", r_km) for g, r_km in GEOMETRIES.items()] + [("inside", "inside", None)]
    for size in (512, 1024):
        for label, name, r_km in cases:
            sc = _scene(name, size, r_km)
            for on in (False, True):
                _frame(r, sc, on)  # warm: shaders, targets, the mesh level
            t: dict[bool, list[float]] = {False: [], True: []}
            mem: dict[bool, int] = {False: 0, True: 0}
            for _ in range(repeats):
                for on in (False, True):
                    dt, peak = _frame(r, sc, on)
                    t[on].append(dt)
                    mem[on] = max(mem[on], peak)
            NucleusPass.supersample_silhouette = True
            r.render(sc, read_geometry=False)
            plan, draws = _plan(r)
            rows.append({
                "geometry": label, "size": size,
                "off_ms": 1e3 * min(t[False]), "on_ms": 1e3 * min(t[True]),
                "ratio": min(t[True]) / min(t[False]),
                "off_peak_MiB": mem[False] / 2**20, "on_peak_MiB": mem[True] / 2**20,
                "ss": plan.ss if plan else None,
                "edge_pixels": plan.edge_pixels if plan else 0,
                "tiles": len(plan.tiles) if plan else 0,
                "sub_samples": plan.sub_samples if plan else 0, "draws": draws,
            })
    return rows


def accuracy(r: GLRenderer) -> dict[str, dict[str, float]]:
    NucleusPass.supersample_silhouette = True
    out = {}
    for name in ("far", "mid", "close", "inside"):
        sc = load_scene(SCENES / f"{name}.yaml")
        fx = dataclasses.replace(sc.effects, coma_per_pixel=True, stars=False)
        sc = dataclasses.replace(sc, camera=sc.camera.with_size(1024, 1024), effects=fx)
        ref = render(sc).radiance
        gl = r.render(sc).radiance.astype(np.float64)
        lit = ref > 1e-6 * ref.max()
        rel = np.abs(gl - ref)[lit] / ref[lit]
        out[name] = {"p999": float(np.percentile(rel, 99.9)), "max": float(rel.max()),
                     "flux": float(gl.sum() / ref.sum() - 1.0)}
    return out


def _plot(rows: list[dict[str, object]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    labels = [f"{r['geometry']}\n{r['size']}²" for r in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["off_ms"] for r in rows], 0.4, label="pixel centres")
    ax.bar(x + 0.2, [r["on_ms"] for r in rows], 0.4, label="silhouette supersampled")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("warm GL frame [ms]")
    ax.set_title(f"GL silhouette supersampling (llvmpipe, load {os.getloadavg()[0]:.1f})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--accuracy", action="store_true", help="also the 1024² accuracy rows")
    args = ap.parse_args()
    r = GLRenderer()
    load0 = os.getloadavg()[0]
    rows = cost(r, args.repeats)
    print(f"{'geometry':22} {'size':>5} {'off ms':>8} {'on ms':>8} {'ratio':>6} "
          f"{'peak MiB off/on':>16} {'ss':>3} {'edge px':>8} {'tiles':>6} {'sub-px':>9} "
          f"{'draws':>6}")
    for w in rows:
        print(f"{w['geometry']:22} {w['size']:5} {w['off_ms']:8.1f} {w['on_ms']:8.1f} "
              f"{w['ratio']:6.2f} {w['off_peak_MiB']:7.1f}/{w['on_peak_MiB']:<8.1f} "
              f"{w['ss'] or '-':>3} {w['edge_pixels']:8} {w['tiles']:6} {w['sub_samples']:9} "
              f"{w['draws']:6}")
    result: dict[str, object] = {"cost": rows, "load_average_1min": [load0, os.getloadavg()[0]]}
    if args.accuracy:
        acc = accuracy(r)
        print(f"{'scene':8} {'p99.9 rel':>10} {'max rel':>9} {'flux − 1':>10}")
        for name, a in acc.items():
            print(f"{name:8} {a['p999']:10.2e} {a['max']:9.3g} {a['flux']:10.2e}")
        result["accuracy_1024"] = acc
    r.release()
    print(f"load average {load0:.1f} → {os.getloadavg()[0]:.1f}")
    out = ROOT / "benchmarks" / "results" / "gl_silhouette.json"
    out.write_text(json.dumps(result, indent=2))
    _plot(rows, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
