"""Throughput of the GL renderer (coma + nucleus + stars, with readback) on this machine.

Prints frames/s at 512², 1024², 2048², the speed-up over the float64 numpy reference
(renderer.coma.coma_radiance, coma only) at 1024² in the same run, and the GL coma's max
relative error over the hard-case suite of tests/test_gl_coma.py. At 1024² it also prints
each stage's wall time (GL queue drained between stages, GLRenderer.render's pass_ms), the
process CPU time per frame (llvmpipe's threads included: on a shared machine this, over
the cores free, bounds the frame rate), and the frame rate with three jets and with the
67P-like mesh (self-shadowed), and — with ``coma_per_pixel`` off, the coma at a reduced
rate within 1e-4 of the frame's peak (renderer.gl.coma_reduced) — the plain and 67P frame
rates again. Writes benchmarks/results/render_gl.json.

``--only-key-rows`` measures just those rows (old vs new with ``--old-tree``), ``--out``
sends the JSON elsewhere than benchmarks/results/render_gl.json.

``--old-tree PATH`` (e.g. ``git archive main | tar -x -C PATH``): the three key rows
(``fps_1024``, ``fps_1024_jets3``, ``fps_1024_67p_shadowed``, with the process CPU time per
frame) are also measured with that tree's code, in subprocesses alternating with this
tree's, ``--rounds`` times each, and the medians and ratios go under ``old_vs_new``. On this
shared machine the wall-clock rates follow the load; the CPU time per frame (llvmpipe's
threads included) is the steadier figure, and 2000 / it the rate two free cores would give.
The 67P row also records its per-stage medians (``pass_ms_1024_67p_shadowed``).
``--key-only`` measures only those rows (with ``--old-tree``, only old_vs_new) and writes
them to ``--out`` (default: print only), not to benchmarks/results/render_gl.json.

Scene: camera 1000 km from a 3 × 2 × 1.5 km ellipsoid nucleus (rasterised mesh, rays
ended at its surface), default five-bin coma, 300 stars.
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# --code-root: import the renderer (and the test helpers) from another tree (old_vs_new)
CODE = Path(sys.argv[sys.argv.index("--code-root") + 1]) if "--code-root" in sys.argv else ROOT
sys.path[:0] = [str(CODE), str(CODE / "tests")]

from test_gl_coma import CASES, coma_only, max_rel_err, reference  # noqa: E402

from renderer.coma import coma_radiance  # noqa: E402
from renderer.coma_model import default_coma  # noqa: E402
from renderer.gl.frame import GLRenderer  # noqa: E402
from renderer.gl.star_pass import StarSplats  # noqa: E402
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Jets, JetSource, Nucleus, Scene, Sun  # noqa: E402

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


def fps(renderer: GLRenderer, scene: Scene, stars: StarSplats,
        coma_tolerance: float | None = None) -> float:
    kw = {"read_geometry": False, "coma_tolerance": coma_tolerance}
    renderer.render(scene, stars=stars, **kw)  # warm-up: shader compile
    n, t0 = 0, time.perf_counter()
    while True:
        renderer.render(scene, stars=stars, **kw)
        n += 1
        dt = time.perf_counter() - t0
        if dt >= MIN_SECONDS and n >= 3:
            return n / dt


def cpu_s() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def breakdown(renderer: GLRenderer, scene: Scene, stars: StarSplats, n: int = 15):
    """Median per-stage ms over n frames, and CPU ms per frame (no draining)."""
    runs: list[dict[str, float]] = []
    for _ in range(n):
        d: dict[str, float] = {}
        renderer.render(scene, stars=stars, read_geometry=False, pass_ms=d)
        runs.append(d)
    med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    c0 = cpu_s()
    for _ in range(n):
        renderer.render(scene, stars=stars, read_geometry=False)
    return med, 1e3 * (cpu_s() - c0) / n


def key_scenes(size: int = 1024) -> dict[str, Scene]:
    """The plain scene, with three jets, and the 67P-like mesh at 60 km (self-shadowed)."""
    scene = bench_scene(size)
    sources = tuple(JetSource(lat_deg=la, lon_deg=lo, half_angle_deg=h)
                    for la, lo, h in ((30.0, 0.0, 15.0), (-40.0, 120.0, 25.0), (70.0, 250.0, 8.0)))
    jets = Jets(strength=10.0, sources=sources)
    jet_scene = dataclasses.replace(
        scene, comet=dataclasses.replace(scene.comet, jets=jets),
        effects=dataclasses.replace(scene.effects, jets=True))
    mesh_scene = dataclasses.replace(
        scene, pose=CameraPose.looking_at((60.0, 10.0, 5.0)),
        comet=dataclasses.replace(scene.comet, nucleus=Nucleus(shape="mesh", mesh="67p-like")))
    return {"fps_1024": scene, "fps_1024_jets3": jet_scene, "fps_1024_67p_shadowed": mesh_scene}


def key_rows(n_cpu: int = 5) -> dict[str, float]:
    """fps and CPU ms per frame of the key scenes with the code this process imported."""
    renderer = GLRenderer()
    stars = bench_stars(1024, np.random.default_rng(3))
    out: dict[str, float] = {}
    for key, sc in key_scenes().items():
        out[key] = fps(renderer, sc, stars)
        c0 = cpu_s()
        for _ in range(n_cpu):
            renderer.render(sc, stars=stars, read_geometry=False)
        out[key.replace("fps", "cpu_ms")] = 1e3 * (cpu_s() - c0) / n_cpu
        if key == "fps_1024_67p_shadowed":
            med, _ = breakdown(renderer, sc, stars, n=n_cpu)
            out.update({f"pass_ms_1024_67p_shadowed.{k}": v for k, v in med.items()})
    renderer.release()
    return out


def old_vs_new(old_tree: Path, rounds: int) -> dict[str, object]:
    """The key rows with the old tree's code and this tree's, alternating subprocesses."""
    import statistics
    import subprocess
    import tempfile

    runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    loads = []
    for _ in range(rounds):
        for name, tree in (("old", old_tree), ("new", ROOT)):
            with tempfile.NamedTemporaryFile(suffix=".json") as f:
                subprocess.run([sys.executable, __file__, "--code-root", str(tree),
                                "--key-rows-json", f.name], check=True, cwd=tree)
                runs[name].append(json.loads(Path(f.name).read_text()))
            loads.append(os.getloadavg()[0])
    med = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
           for name, rs in runs.items()}
    ratios = {k: med["new"][k] / med["old"][k] for k in med["new"] if k.startswith("fps")}
    ratios.update({k: med["old"][k] / med["new"][k] for k in med["new"]
                   if k.startswith(("cpu", "pass_ms")) and med["new"][k] > 0})
    return {"old_tree": str(old_tree), "rounds": rounds, "old": med["old"], "new": med["new"],
            "speedup_new_over_old": ratios, "load_average_1min": loads}


def _print_compare(rows: dict) -> None:
    if "old" not in rows:
        for k, v in rows["new"].items():
            print(f"  {k:44s} {v:8.2f}")
        print(f"load average {rows['load_average_1min']:.2f}")
        return
    print(f"old ({rows['old_tree']}) vs new, medians of {rows['rounds']} alternating "
          f"subprocess rounds (load average {rows['load_average_1min']}):")
    for k in rows["new"]:
        up = rows["speedup_new_over_old"].get(k)
        print(f"  {k:44s} old {rows['old'][k]:8.2f}  new {rows['new'][k]:8.2f}"
              + (f"  speed-up {up:5.2f}×" if up is not None else ""))


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-tree", type=Path, help="a checkout of the old code (old_vs_new)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--key-only", "--only-key-rows", action="store_true",
                    help="only the key rows (old_vs_new with --old-tree), to --out")
    ap.add_argument("--out", type=Path, help="where to write the JSON (default: "
                    "benchmarks/results/render_gl.json; --key-only: nowhere)")
    ap.add_argument("--code-root", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--key-rows-json", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.key_rows_json is not None:
        args.key_rows_json.write_text(json.dumps(key_rows()))
        return
    compare = old_vs_new(args.old_tree, args.rounds) if args.old_tree else None
    if args.key_only:
        rows = compare if compare is not None else {"new": key_rows(),
                                                    "load_average_1min": os.getloadavg()[0]}
        _print_compare(rows)
        if args.out is not None:
            args.out.write_text(json.dumps(rows, indent=2) + "\n")
        return
    rng = np.random.default_rng(3)
    renderer = GLRenderer()
    result: dict[str, float] = {}
    print(f"{'size':>6} {'fps':>8} {'ms/frame':>9}")
    for size in SIZES:
        f = fps(renderer, bench_scene(size), bench_stars(size, rng))
        result[f"fps_{size}"] = f
        print(f"{size:>6} {f:8.1f} {1e3 / f:9.1f}")
    scene = bench_scene(1024)
    stars = bench_stars(1024, rng)
    med, cpu_ms = breakdown(renderer, scene, stars)
    result["pass_ms_1024"] = med
    result["cpu_ms_per_frame_1024"] = cpu_ms
    result["cpu_count"] = os.cpu_count() or 0
    result["load_average_1min"] = os.getloadavg()[0]
    print("1024² stages [ms]: " + ", ".join(f"{k} {v:.2f}" for k, v in med.items()))
    print(f"CPU per frame (all threads): {cpu_ms:.1f} ms on {result['cpu_count']} cores, "
          f"load average {result['load_average_1min']:.2f}")
    scenes = key_scenes()
    jet_scene = scenes["fps_1024_jets3"]
    result["fps_1024_jets3"] = fps(renderer, jet_scene, stars)
    mesh_scene = scenes["fps_1024_67p_shadowed"]
    result["fps_1024_67p_shadowed"] = fps(renderer, mesh_scene, stars)
    print(f"1024² with 3 jets: {result['fps_1024_jets3']:.1f} fps; 67P-like mesh at 60 km, "
          f"self-shadowed: {result['fps_1024_67p_shadowed']:.1f} fps")
    # The coma at a reduced rate (coma_per_pixel off, renderer.gl.coma_reduced) within 1e-4
    # of each frame's peak: the planner's choice wherever its budget allows.
    errs_reduced = []
    for key, sc in (("fps_1024_reduced", scene), ("fps_1024_67p_shadowed_reduced", mesh_scene)):
        per_pixel = renderer.render(sc, stars=stars, read_geometry=False).radiance
        tol = 1e-4 * float(per_pixel.max())
        reduced = dataclasses.replace(sc, effects=dataclasses.replace(sc.effects,
                                                                      coma_per_pixel=False))
        got = renderer.render(reduced, stars=stars, read_geometry=False,
                              coma_tolerance=tol).radiance
        errs_reduced.append(float(np.max(np.abs(got.astype(np.float64) - per_pixel))) / tol)
        result[key] = fps(renderer, reduced, stars, coma_tolerance=tol)
    result["max_err_reduced_over_tolerance"] = max(errs_reduced)
    print(f"1024², coma at a reduced rate (tolerance 1e-4 of the peak, largest error "
          f"{max(errs_reduced):.2f} of it): {result['fps_1024_reduced']:.1f} fps; 67P-like "
          f"mesh: {result['fps_1024_67p_shadowed_reduced']:.1f} fps")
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
    if compare is not None:
        result["old_vs_new"] = compare
        _print_compare(compare)
    out = args.out or ROOT / "benchmarks" / "results" / "render_gl.json"
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
