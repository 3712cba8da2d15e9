"""The accuracy–cost report: every benchmark's table on one page, with Pareto plots.

``main(argv)`` (the ``comet-hil accuracy-report`` entry) reads ``benchmarks/results/*.json``
(accuracy_vs_time, render_gl, render_reference, integrator_accuracy, dpu_accuracy,
link_latency, effects; a missing file is listed as missing), plans the four example scenes
(campaigns/scenes/{far,mid,close,inside}.yaml) with :func:`harness.effects.plan_effects`
for the decision table, optionally measures each effect's cost when on (``--costs``: the
reference renderer at ``--cost-size``², effect on minus off, median of 3), and writes
``accuracy_report.md`` and ``accuracy_report.png`` into the results folder (plus a copy of
the plot to ``--plot-copy``, e.g. docs/images/accuracy_pareto.png).

A point is on the Pareto front when no other point of its table is both faster and more
accurate. Assumptions and limitations: the tables are as the benchmarks last wrote them
(times from whichever machine ran them); the decision table uses fixed exposures per scene
(stated in the table) on a 128² grid with NAVCAM's field.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["decision_table", "effect_costs_ms", "main", "pareto_front"]

_ROOT = Path(__file__).resolve().parents[2]
_NAMES = ("accuracy_vs_time", "render_gl", "render_reference", "integrator_accuracy",
          "dpu_accuracy", "link_latency", "effects")
# Exposures of the decision table [s]: a star-tracker-like exposure at range, short ones
# near the nucleus (the coma and the nucleus are bright there).
SCENE_EXPOSURES_S = {"far": 0.01, "mid": 0.01, "close": 2e-3, "inside": 2e-3}


def pareto_front(cost: list[float], error: list[float]) -> list[bool]:
    """True where no other point has both lower-or-equal cost and error (one strictly)."""
    c, e = np.asarray(cost, float), np.asarray(error, float)
    out = []
    for i in range(c.size):
        dominated = np.any((c <= c[i]) & (e <= e[i]) & ((c < c[i]) | (e < e[i])))
        out.append(not bool(dominated))
    return out


def _scene(name: str, size: int = 128):  # noqa: ANN202 - renderer.scene.Scene
    from renderer.scene import Effects
    from renderer.scene_yaml import load_scene

    s = load_scene(_ROOT / "campaigns" / "scenes" / f"{name}.yaml")
    undecided = Effects(**{f.name: None for f in dataclasses.fields(Effects)}
                        | {"coma": True, "nucleus": True})
    return dataclasses.replace(s, camera=s.camera.with_size(size, size), effects=undecided)


def decision_table() -> tuple[list[str], dict[str, dict[str, Any]]]:
    """Per example scene, each effect's decision record (planner defaults, no display)."""
    from dpu_interfaces.sim.camera import CameraModel
    from harness.effects import plan_effects

    out: dict[str, dict[str, Any]] = {}
    names: list[str] = []
    for scene_name, exp_s in SCENE_EXPOSURES_S.items():
        scene = _scene(scene_name)
        plan = plan_effects(scene, CameraModel(intrinsics=scene.camera), exp_s)
        out[scene_name] = {d.name: d.to_record() for d in plan.decisions}
        names = [d.name for d in plan.decisions]
    return names, out


def effect_costs_ms(size: int = 1024) -> dict[str, dict[str, float]]:
    """ms/frame of each renderer-side effect when on, at size², in the scene where it does
    work (reference renderer; on minus off, median of 3 after one warm-up)."""
    from dpu_interfaces.sim.camera import CameraModel
    from harness.effects.budget import read_noise_radiance
    from renderer.grains import GrainConfig
    from renderer.reference import render
    from renderer.tail import TailCache

    where = {"tail": "far", "grains": "inside", "shadow": "close", "nucleus_mesh": "close",
             "stars": "far", "aberration": "far"}
    out: dict[str, dict[str, float]] = {}
    for effect, scene_name in where.items():
        base = _scene(scene_name, size)
        off = dataclasses.replace(base.effects, **{effect: False})
        times = {}
        for state, fx in (("on", dataclasses.replace(off, **{effect: True})), ("off", off)):
            if effect == "aberration":
                fx = dataclasses.replace(fx, stars=True)
            scene = dataclasses.replace(base, effects=fx)
            cache = TailCache()
            exp_s = SCENE_EXPOSURES_S[scene_name]  # grains above the planner's threshold
            sigma = read_noise_radiance(CameraModel(intrinsics=scene.camera), exp_s)
            grains = GrainConfig(exposure_s=exp_s, noise_radiance=sigma)
            render(scene, tail_cache=cache, grain_config=grains)
            ts = []
            for _ in range(3):
                t0 = time.perf_counter()
                render(scene, tail_cache=cache if effect != "tail" else TailCache(),
                       grain_config=grains)
                ts.append((time.perf_counter() - t0) * 1e3)
            times[state] = float(np.median(ts))
        out[effect] = {"scene": scene_name, "on_ms": times["on"],  # type: ignore[dict-item]
                       "off_ms": times["off"], "cost_ms": times["on"] - times["off"]}
    return out


def _md_table(head: list[str], rows: list[list[Any]]) -> str:
    def f(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.3g}"
        return str(x)

    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(f(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def _sections(res: dict[str, Any]) -> list[str]:
    md: list[str] = []
    if (a := res.get("accuracy_vs_time")) is not None:
        rows = a["rows"]
        front = pareto_front([r["ms_frame"] for r in rows],
                             [max(r["far_p99"], r["near_p99"]) for r in rows])
        md += [f"### Coma column: method vs time ({a.get('scene', '')})", "",
               _md_table(["method", "n", "ms/frame", "near p99 rel. err", "far p99 rel. err",
                          "Pareto"],
                         [[r["method"], r["n"], r["ms_frame"], r["near_p99"], r["far_p99"],
                           "✓" if p else ""] for r, p in zip(rows, front, strict=True)]), ""]
    if (g := res.get("render_gl")) is not None and (r := res.get("render_reference")):
        md += ["### Renderers", "",
               _md_table(["renderer", "512² ms", "1024² ms", "max rel. err (hard cases)"],
                         [["reference float64", r["ms_per_frame_512"], r["ms_per_frame_1024"],
                           0.0],
                          ["GL float32", 1e3 / g["fps_512"], 1e3 / g["fps_1024"],
                           g["max_rel_err_hard_cases"]]]), ""]
    if (i := res.get("integrator_accuracy")) is not None:
        rows = i if isinstance(i, list) else i.get("rows", [])
        front = pareto_front([x["ms_per_call"] for x in rows],
                             [x["attitude_error_rad"] for x in rows])
        md += ["### Attitude integrator", "",
               _md_table(["setting", "ms/call", "attitude error [rad]", "Pareto"],
                         [[x["setting"], x["ms_per_call"], x["attitude_error_rad"],
                           "✓" if p else ""] for x, p in zip(rows, front, strict=True)]), ""]
    if (d := res.get("dpu_accuracy")) is not None:
        keys = [k for k, v in d.items() if isinstance(v, int | float)]
        md += ["### DPU", "", _md_table(["quantity", "value"], [[k, d[k]] for k in keys]), ""]
    if (link := res.get("link_latency")) is not None:
        md += ["### Links", "",
               _md_table(["path", "RTT median [µs]", "RTT p99 [µs]", "packets/s"],
                         [[x["path"], x["rtt_median_us"], x["rtt_p99_us"], x["packets_per_s"]]
                          for x in link["rows"]]), ""]
    if (e := res.get("effects")) is not None:
        keys = ("speedup_far", "speedup_overall", "max_diff_dn", "max_diff_dn_displayed",
                "max_display_flip_fraction", "max_centroid_diff_px",
                "max_centroid_diff_px_resegmented", "budget_dn", "budget_px")
        rows = [[k, e.get(k)] for k in keys if k in e]
        for key, name in (("closed_loop", "closed loop (reference)"),
                          ("closed_loop_gl", "closed loop (GL, the demo's)")):
            if (cl := e.get(key)) is not None:
                rows += [[f"{name} all-on ms/tick", cl["all_on"]],
                         [f"{name} planned ms/tick", cl["planned"]],
                         [f"{name} speed-up", cl["speedup"]]]
        if (fs := e.get("far_scene")) is not None:
            rows += [["far scene (10⁵ km) open-loop speed-up", fs["speedup"]],
                     ["far scene max ΔDN", fs["max_diff_dn"]]]
        gl_rows = (("closed_loop_gl_speedup", "closed loop (GL) over the fly-by speed-up"),
                   ("closed_loop_gl_speedup_far", "closed loop (GL) beyond 5000 km speed-up"),
                   ("closed_loop_gl_planning_ms", "closed loop (GL) planner ms/tick (median)"),
                   ("closed_loop_gl_planning_cpu_ms",
                    "closed loop (GL) planner CPU ms/tick (median)"))
        rows += [[name, e[key]] for key, name in gl_rows if key in e]
        if (gf := e.get("gl_frames")) is not None:
            rows += [["GL frames over the fly-by max ΔDN", gf["max_diff_dn"]],
                     ["GL frames over the fly-by max ΔCoB [px]", gf["max_centroid_diff_px"]]]
        if (pc := e.get("planner_cost")) is not None:
            rows += [[f"planner CPU ms/tick ({k}, median)", pc[f"{k}_ms_median"]]
                     for k in ("old", "fresh", "kept") if f"{k}_ms_median" in pc]
        md += ["### Effect planner over the demo fly-by", "", _md_table(["quantity", "value"],
                                                                      rows), ""]
    return md


def _plot(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axes[0]
    if (a := res.get("accuracy_vs_time")) is not None:
        for method in dict.fromkeys(r["method"] for r in a["rows"]):
            sel = [r for r in a["rows"] if r["method"] == method]
            err = [max(max(r["far_p99"], r["near_p99"]), 1e-16) for r in sel]
            ax.loglog([r["ms_frame"] for r in sel], err, "o-", label=method)
        ax.set(xlabel="ms / frame (1024²)", ylabel="p99 relative error",
               title="coma column: accuracy vs time")
        ax.legend(fontsize=7)
    ax = axes[1]
    if (i := res.get("integrator_accuracy")) is not None:
        rows = i if isinstance(i, list) else i.get("rows", [])
        for method in dict.fromkeys(x["method"] for x in rows):
            sel = [x for x in rows if x["method"] == method]
            ax.loglog([x["ms_per_call"] for x in sel],
                      [max(x["attitude_error_rad"], 1e-16) for x in sel], "o-", label=method)
        ax.set(xlabel="ms / call", ylabel="attitude error [rad]",
               title="attitude integrator: accuracy vs time")
        ax.legend(fontsize=7)
    ax = axes[2]
    if (e := res.get("effects")) is not None:
        fr = e["frames"]
        ax.plot([f["range_km"] for f in fr], [f["all_on_ms"] for f in fr], "o-", label="all on")
        ax.plot([f["range_km"] for f in fr], [f["planned_ms"] for f in fr], "s-",
                label="planned")
        ax.set_xscale("log")
        ax.set(xlabel="range [km]", ylabel=f"ms / frame ({e['grid_px']}²)",
               title=f"effect planner (max |ΔDN| {e['max_diff_dn']:.2g})")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="comet-hil accuracy-report",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=_ROOT / "benchmarks" / "results")
    ap.add_argument("--plot-copy", type=Path, default=None)
    ap.add_argument("--costs", action="store_true", help="measure each effect's cost")
    ap.add_argument("--cost-size", type=int, default=1024)
    args = ap.parse_args(argv)
    res: dict[str, Any] = {}
    missing = []
    for name in _NAMES:
        p = args.results / f"{name}.json"
        if p.exists():
            res[name] = json.loads(p.read_text())
        else:
            missing.append(name)
    md = ["# Accuracy and cost", "", "![Pareto plots](accuracy_report.png)", ""]
    md += _sections(res)
    names, table = decision_table()
    md += ["### Effect planner decisions for the example scenes (128², no display)", "",
           "Exposures: " + ", ".join(f"{k} {v:g} s" for k, v in SCENE_EXPOSURES_S.items())
           + ". ✓ runs, · skipped (bound ≤ 0.1 DN / 0.01 px), F forced by the scene;"
           " bound in DN.", ""]
    rows = []
    for n in names:
        row: list[Any] = [n]
        for scene in SCENE_EXPOSURES_S:
            d = table[scene][n]
            mark = "F" if d["forced"] else ("✓" if d["on"] else "·")
            b = d["bound_dn"]
            row.append(mark if b is None else f"{mark} {b:.2g}")
        rows.append(row)
    md += [_md_table(["effect", *SCENE_EXPOSURES_S], rows), ""]
    costs_path = args.results / "effect_costs.json"
    if args.costs:
        costs = effect_costs_ms(args.cost_size)
        costs_path.write_text(json.dumps({"size_px": args.cost_size, "effects": costs},
                                         indent=1))
    if costs_path.exists():
        c = json.loads(costs_path.read_text())
        md += [f"### Cost of each effect when on (reference renderer, {c['size_px']}²)", "",
               _md_table(["effect", "scene", "on [ms]", "off [ms]", "cost [ms/frame]"],
                         [[k, v["scene"], v["on_ms"], v["off_ms"], v["cost_ms"]]
                          for k, v in c["effects"].items()]), ""]
    if missing:
        md += ["Missing results: " + ", ".join(missing), ""]
    (args.results / "accuracy_report.md").write_text("\n".join(md))
    png = args.results / "accuracy_report.png"
    _plot(res, png)
    if args.plot_copy is not None:
        args.plot_copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(png, args.plot_copy)
    print("\n".join(md))
    return 0
