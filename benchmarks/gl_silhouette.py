"""GL against the float64 reference on the shipped scenes with the nucleus's light on, and
what the silhouette supersampling costs: this tree against a baseline tree in one run.

For each tree (this one, and ``--baseline DIR``, e.g. ``git worktree add /tmp/base HEAD~1``
or a ``git archive`` of it) and each shipped scene (campaigns/scenes/{far,mid,close,inside})
at 1024², stars off, per-pixel coma: the 99.9th percentile and the maximum of
|GL − ref|/ref over pixels above 1e-6 of the peak, the total-flux ratio − 1, and the warm
GL frame time (the fastest of ``--repeats`` frames in each of two alternated rounds). Then
the wall time of the command
``comet-hil render campaigns/scenes/close.yaml --backend gl --size 1024`` (a fresh process:
imports, context, first frame) in each tree, alternated ``--repeats`` times, and the ratios.
Prints a table; writes benchmarks/results/gl_silhouette.json.

Each tree is measured in its own subprocess (PYTHONPATH = the tree), so both run the same
interpreter and GL driver on the same load; on a shared machine compare the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("far", "mid", "close", "inside")

# Run inside a tree: GL vs reference per scene and the warm GL frame time (JSON on stdout).
_PROBE = r"""
import dataclasses, json, sys, time
from pathlib import Path
import numpy as np
from renderer.gl.frame import GLRenderer
from renderer.reference import render
from renderer.scene_yaml import load_scene
size, repeats = int(sys.argv[1]), int(sys.argv[2])
r = GLRenderer()
out = {}
for name in sys.argv[3:]:
    sc = load_scene(Path("campaigns/scenes") / f"{name}.yaml")
    fx = dataclasses.replace(sc.effects, coma_per_pixel=True, stars=False)
    sc = dataclasses.replace(sc, camera=sc.camera.with_size(size, size), effects=fx)
    ref = render(sc).radiance
    gl = r.render(sc).radiance.astype(np.float64)
    lit = ref > 1e-6 * ref.max()
    rel = np.abs(gl - ref)[lit] / ref[lit]
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter(); r.render(sc); ts.append(time.perf_counter() - t0)
    out[name] = {"p999": float(np.percentile(rel, 99.9)), "max": float(rel.max()),
                 "flux": float(gl.sum() / ref.sum() - 1.0), "gl_ms": 1e3 * float(np.min(ts))}
r.release()
print(json.dumps(out))
"""


def _env(tree: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(tree)}


def probe(tree: Path, size: int, repeats: int) -> dict[str, dict[str, float]]:
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, str(size), str(repeats), *SCENES],
        cwd=tree, env=_env(tree), capture_output=True, text=True, check=True,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def cli_wall_s(tree: Path, out: Path) -> float:
    """[s] wall time of ``comet-hil render close.yaml --backend gl --size 1024``."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "harness.cli", "render", "campaigns/scenes/close.yaml",
         "--backend", "gl", "--size", "1024", "--out", str(out)],
        cwd=tree, env=_env(tree), capture_output=True, check=True,
    )
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="the tree to compare against")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    trees = {"this": ROOT, "baseline": args.baseline.resolve()}
    # the trees alternate, twice; each scene's fastest frame of both rounds (the load only
    # ever adds time)
    acc: dict[str, dict[str, dict[str, float]]] = {}
    for _ in range(2):
        for k, t in trees.items():
            got = probe(t, 1024, args.repeats)
            for name, a in got.items():
                old = acc.setdefault(k, {}).get(name)
                if old is not None:
                    a["gl_ms"] = min(a["gl_ms"], old["gl_ms"])
                acc[k][name] = a
    walls: dict[str, list[float]] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for k, t in trees.items():
                walls[k].append(cli_wall_s(t, Path(tmp) / f"{k}.npy"))
    print(f"{'scene':8} {'tree':9} {'p99.9 rel':>10} {'max rel':>9} {'flux − 1':>10} {'GL ms':>7}")
    for name in SCENES:
        for k in trees:
            a = acc[k][name]
            print(f"{name:8} {k:9} {a['p999']:10.2e} {a['max']:9.3g} {a['flux']:10.2e} "
                  f"{a['gl_ms']:7.1f}")
    ratios = {n: acc["this"][n]["gl_ms"] / acc["baseline"][n]["gl_ms"] for n in SCENES}
    print("warm GL frame time, this / baseline: "
          + ", ".join(f"{n} {x:.2f}" for n, x in ratios.items()))
    med = {k: statistics.median(v) for k, v in walls.items()}
    print(f"comet-hil render close.yaml --backend gl --size 1024 (wall, median of "
          f"{args.repeats}): this {med['this']:.2f} s, baseline {med['baseline']:.2f} s, "
          f"ratio {med['this'] / med['baseline']:.2f}; load average {os.getloadavg()[0]:.1f}")
    result = {"accuracy_1024": acc, "warm_frame_ratio": ratios, "cli_wall_s": walls,
              "cli_wall_ratio": med["this"] / med["baseline"],
              "load_average_1min": os.getloadavg()[0], "baseline": str(trees["baseline"])}
    out = ROOT / "benchmarks" / "results" / "gl_silhouette.json"
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
