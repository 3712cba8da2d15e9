"""Planned effects vs all effects on, over the demo fly-by (per frame, and in the closed loop).

Each frame of ``campaigns/trajectories/demo_flyby_70kms.csv`` (every ``--stride``-th row)
becomes a scene like ``campaigns/scenes/close.yaml`` (the demo scenario's scene) with the
camera at the trajectory's position, pointed at the nucleus and turning with the line of
sight (ω = r × v / r²), on a
``--size``² grid with NAVCAM's field. The exposure fills ~70 % of the full well at the
scene's peak-radiance bound. The frame runs through ``harness.effects.frame_pipeline``
(reference renderer → 8-bit virtual display → simulated camera → CoB) twice: with every
switch on (tail, grains, shadow, mesh included), and with the switches the planner resolves
(``harness.effects.plan_effects``, default budget 0.1 DN / 0.01 px; its own time counts in
the planned run). Fairness: each arm keeps its own warm tail cache across frames, both arms
run once untimed on each frame, then ``--repeats`` times each in alternating order; the
median counts. ``closed_loop``: the Orchestrator (reference renderer, in-process DPU) for
one second at the fly-by's start, both arms, alternating, median tick time.

Prints a table per range band and writes ``benchmarks/results/effects.json`` with
``speedup_far`` (range > 5000 km), ``speedup_overall``, ``max_diff_dn`` (largest |ΔDN| of
the expected images through an ideal display — what the planner's bounds are on, see
``harness.effects.models``), ``max_diff_dn_displayed`` and ``max_display_flip_fraction``
(through the 8-bit display: pixels within the difference of a rounding edge land one step
apart), ``max_centroid_diff_px`` (largest CoB shift over the all-on frame's CoB pixels,
``harness.effects.frame_pipeline.centroid_shift_px``; ``..._resegmented``: the DPU's CoB
re-thresholded on each frame, which also counts the pixels that toggle across its
threshold), ``budget_dn``, ``budget_px``, plus per-frame rows; ``closed_loop`` (reference
renderer) and ``closed_loop_gl`` (the demo's GL renderer, 2 s) give the closed loop's ms
per tick in both arms, and ``far_scene`` the open-loop frame of the 10⁵ km example scene.

Size and stride: the default grid is the demo's (``campaigns/scenarios/flyby.yaml``,
``render.size_px: 512``) because the planner's decisions depend on the pixel scale: at
128² the far-range nucleus is sub-pixel and its shadow on the coma under the budget, so
the planner drops the mesh and the shadow; at 512² the nucleus spans ~3 px and both stay
on. Every 10th trajectory row (18 frames) keeps the run to a few minutes at 512² (a frame
takes ~1 s per arm in the reference renderer, ×(1 + repeats) per arm).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dpu_interfaces.sim.camera import CameraModel  # noqa: E402
from harness.effects import EffectPlan, ErrorBudget, plan_effects  # noqa: E402
from harness.effects.frame_pipeline import (  # noqa: E402
    FrameOutput,
    centroid_shift_px,
    display_for_exposure,
    run_frame,
    saturation_radiance,
)
from harness.effects.scene_bounds import (  # noqa: E402
    coma_peak_radiance,
    field_geometry,
    nucleus_peak_radiance,
)
from harness.trajectory_csv import read_trajectory_csv  # noqa: E402
from renderer.scene import CameraPose, Effects, Scene  # noqa: E402
from renderer.scene_yaml import load_scene  # noqa: E402
from renderer.tail import TailCache  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
FAR_KM = 5000.0
ALL_ON = Effects(**{f.name: True for f in dataclasses.fields(Effects)})
PLANNED = Effects(**{f.name: None for f in dataclasses.fields(Effects)} | {"coma": True,
                                                                            "nucleus": True})


def frame_scene(template: Scene, r_km: np.ndarray, v_km_s: np.ndarray, size: int) -> Scene:
    pose = CameraPose.looking_at(r_km, (0.0, 0.0, 0.0), v_CN_N_km_s=tuple(v_km_s))
    return dataclasses.replace(template, pose=pose, camera=template.camera.with_size(size, size))


def exposure_for(scene: Scene, model: CameraModel) -> float:
    geom = field_geometry(scene)
    peak = coma_peak_radiance(scene, geom) + nucleus_peak_radiance(scene, geom)
    return float(np.clip(0.7 * saturation_radiance(model, 1.0) / max(peak, 1e-30), 1e-4, 0.5))


def los_rate_C(scene: Scene, r: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
    omega_N = np.cross(r, v) / float(r @ r)
    w = scene.pose.dcm_CN @ omega_N
    return float(w[0]), float(w[1]), float(w[2])


def _timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time [ms] of ``repeats`` calls and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), out


def _arms(
    base: Scene,
    budget: ErrorBudget,
    caches: dict[str, TailCache],
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gl: object | None = None,
) -> tuple[float, Callable[[], FrameOutput], Callable[[], tuple[EffectPlan, FrameOutput]]]:
    """The frame's exposure and its two arms: every effect on, and the planner's choice (its
    own time included), each with its own tail cache; ``gl``: a GLRenderer to render with
    instead of the reference."""
    model = CameraModel(intrinsics=base.camera)
    exp_s = exposure_for(base, model)
    display = display_for_exposure(model, exp_s)
    full_scene = dataclasses.replace(base, effects=ALL_ON)
    scene = dataclasses.replace(base, effects=PLANNED)

    def all_on(ideal: bool = False) -> FrameOutput:
        return run_frame(full_scene, model, exp_s, ALL_ON, omega, display,
                         tail_cache=caches["all"], ideal=ideal, gl_renderer=gl)

    def planned(ideal: bool = False) -> tuple[EffectPlan, FrameOutput]:
        plan = plan_effects(scene, model, exp_s, budget, omega_CN_C_rad_s=omega, display=display)
        out = run_frame(plan.apply(scene), plan.camera_model(model), exp_s, plan.effects,
                        omega, display, tail_cache=caches["plan"],
                        coma_tolerance=plan.coma_tolerance_radiance, ideal=ideal,
                        gl_renderer=gl)
        return plan, out

    return exp_s, all_on, planned


def _differences(full: FrameOutput, got: FrameOutput, budget: ErrorBudget) -> dict:
    """The planner's budget is on the expected image through an ideal display
    (``max_diff_dn``); through the 8-bit display both frames are re-rounded, and the pixels
    within the difference of a rounding edge land one drive step apart (reported, not
    budgeted: harness.effects.models)."""
    assert full.ideal_dn is not None and got.ideal_dn is not None
    shown = np.abs(got.expected_dn - full.expected_dn)
    return {
        "max_diff_dn": float(np.max(np.abs(got.ideal_dn - full.ideal_dn))),
        "max_diff_dn_displayed": float(np.max(shown)),
        "display_flip_fraction": float(np.count_nonzero(shown > budget.dn)) / shown.size,
    }


def run(size: int, stride: int, budget: ErrorBudget, repeats: int) -> dict:
    traj = read_trajectory_csv(ROOT / "campaigns/trajectories/demo_flyby_70kms.csv")
    template = load_scene(ROOT / "campaigns/scenes/close.yaml")  # the demo fly-by's scene
    caches = {"all": TailCache(), "plan": TailCache()}  # warm across frames, one per arm
    rows = []
    for n, i in enumerate(range(0, len(traj.t_s), stride)):
        r, v = traj.r_BN_N_km[i], traj.v_BN_N_km_s[i]
        base = frame_scene(template, r, v, size)
        omega = los_rate_C(base, r, v)
        exp_s, all_on, planned = _arms(base, budget, caches, omega)

        # Warm both arms' caches on this frame (the untimed run also gives the images
        # through an ideal display), then time them in alternating order.
        full_ideal, (_, got_ideal) = all_on(ideal=True), planned(ideal=True)
        if n % 2 == 0:
            t_all, full = _timed(all_on, repeats)
            t_plan, (plan, got) = _timed(planned, repeats)
        else:
            t_plan, (plan, got) = _timed(planned, repeats)
            t_all, full = _timed(all_on, repeats)
        diff = _differences(full_ideal, got_ideal, budget)
        dc = centroid_shift_px(full.expected_dn, got.expected_dn)
        dc_dpu = math.hypot(got.cob_px[0] - full.cob_px[0], got.cob_px[1] - full.cob_px[1])
        rows.append({
            "t_s": float(traj.t_s[i]),
            "range_km": float(np.linalg.norm(r)),
            "exposure_s": exp_s,
            "all_on_ms": t_all,
            "planned_ms": t_plan,
            "planning_ms": plan.planning_ms,
            "all_on_stages_ms": full.timings_ms,
            "planned_stages_ms": got.timings_ms,
            **diff,
            "centroid_diff_px": dc,
            "centroid_diff_px_resegmented": dc_dpu,
            "skipped": list(plan.skipped),
        })
        print(f"t={traj.t_s[i]:7.1f} s  {rows[-1]['range_km']:8.0f} km  all-on {t_all:6.0f} ms"
              f"  planned {t_plan:6.0f} ms  |ΔDN| {diff['max_diff_dn']:.3g} (displayed "
              f"{diff['max_diff_dn_displayed']:.3g}, {100 * diff['display_flip_fraction']:.2g} "
              f"% of pixels)  ΔCoB {dc:.3g} px  "
              f"skipped {','.join(plan.skipped)}", flush=True)
    return summarise(rows, budget, size, stride)


def closed_loop(size: int, repeats: int, window_s: float = 1.0,
                backend: str = "reference", t_start_s: float = -142.5,
                quiet: bool = False) -> dict:
    """Median tick time [ms] of the closed loop (Orchestrator, ``backend`` renderer — the
    demo's is "gl" — in-process DPU) over ``window_s`` from ``t_start_s`` (default: the
    fly-by's start, 10⁴ km), all effects on vs planned (the planner's own time counts: it
    runs inside the tick; ``planning_ms`` is its median from effects.jsonl)."""
    import tempfile

    import yaml

    from harness.orchestrator.loop import Orchestrator
    from harness.scenario import load_scenario

    scene_yaml = yaml.safe_load((ROOT / "campaigns/scenes/close.yaml").read_text())
    out: dict[str, list[float]] = {"all_on": [], "planned": []}
    stages: dict[str, dict[str, float]] = {}
    planning: list[float] = []
    planning_cpu: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for arm, fx in (("all_on", ALL_ON), ("planned", PLANNED)):
            d = dict(scene_yaml, effects={f.name: getattr(fx, f.name)
                                          for f in dataclasses.fields(Effects)})
            (Path(tmp) / f"{arm}.yaml").write_text(yaml.safe_dump(d))
        for k in range(repeats):
            arms = ("all_on", "planned") if k % 2 == 0 else ("planned", "all_on")
            for arm in arms:
                ov = {"scene": str(Path(tmp) / f"{arm}.yaml"), "render.backend": backend,
                      "render.size_px": size, "dpu.link": "inprocess",
                      "time.t_start_s": t_start_s, "time.t_end_s": t_start_s + window_s}
                sc = load_scenario(ROOT / "campaigns/scenarios/flyby_navcam.yaml", ov)
                run_dir = Path(tmp) / f"run_{arm}_{k}"
                Orchestrator(sc, run_dir).run()
                lines = (run_dir / "timing.csv").read_text().splitlines()
                head = lines[0].split(",")
                rows = [dict(zip(head, ln.split(","), strict=True)) for ln in lines[2:]]
                out[arm].append(float(np.median([float(r["tick_ms"]) for r in rows])))
                stages[arm] = {c: float(np.median([float(r[c]) for r in rows]))
                               for c in ("render_ms", "display_ms", "dpu_ms", "gnc_ms")}
                if arm == "planned":
                    log = (run_dir / "effects.jsonl").read_text().splitlines()
                    recs = [json.loads(ln) for ln in log[1:]]
                    planning += [r["planning_ms"] for r in recs]
                    planning_cpu += [r["planning_cpu_ms"] for r in recs
                                     if r.get("planning_cpu_ms") is not None]
    res: dict = {arm: float(np.median(v)) for arm, v in out.items()}
    res["speedup"] = res["all_on"] / res["planned"]
    res["stages_ms"] = stages
    res["backend"] = backend
    res["planning_ms"] = float(np.median(planning)) if planning else None
    res["planning_cpu_ms"] = float(np.median(planning_cpu)) if planning_cpu else None
    res["planning_cpu_ms_p95"] = (float(np.percentile(planning_cpu, 95)) if planning_cpu
                                  else None)
    if quiet:
        return res
    print(f"closed loop at 10⁴ km ({size}², {backend}): all-on {res['all_on']:.0f} ms/tick, "
          f"planned {res['planned']:.0f} ms/tick, speed-up {res['speedup']:.2f}")
    return res


# Window starts along the fly-by [s from closest approach]: five beyond 5000 km (r(t) =
# √((70 t)² + 1000²) > 5000 km for t < −70 s), five nearer.
FLYBY_WINDOWS_S = (-142.5, -125.0, -107.5, -90.0, -75.0, -55.0, -35.0, -18.0, -6.0, 2.0)


def _flyby_range_km(t_s: float) -> float:
    return math.hypot(70.0 * t_s, 1000.0)  # campaigns/scenarios/flyby_navcam.yaml


def closed_loop_flyby(size: int, repeats: int, window_s: float = 1.0,
                      backend: str = "gl") -> dict:
    """The closed loop over the fly-by: ``closed_loop`` in each window of
    ``FLYBY_WINDOWS_S`` (both arms alternating in each), summed: ``speedup`` (all-on /
    planned tick time over every window) and ``speedup_far`` (the windows beyond 5000 km).
    """
    rows = []
    for t0 in FLYBY_WINDOWS_S:
        res = closed_loop(size, repeats, window_s, backend, t_start_s=t0, quiet=True)
        rows.append({"t_start_s": t0, "range_km": _flyby_range_km(t0 + window_s / 2),
                     "all_on_ms": res["all_on"], "planned_ms": res["planned"],
                     "planning_ms": res["planning_ms"],
                     "planning_cpu_ms": res["planning_cpu_ms"],
                     "planning_cpu_ms_p95": res["planning_cpu_ms_p95"],
                     "stages_ms": res["stages_ms"]})
        print(f"closed loop ({backend}, {size}²) t={t0:7.1f} s {rows[-1]['range_km']:7.0f} km:"
              f" all-on {res['all_on']:5.1f} ms/tick, planned {res['planned']:5.1f} ms/tick "
              f"(planner {res['planning_ms']:.2f} ms, its CPU {res['planning_cpu_ms']:.2f} ms)",
              flush=True)
    far = [r for r in rows if r["range_km"] > FAR_KM]

    def speedup(sel: list[dict]) -> float:
        return sum(r["all_on_ms"] for r in sel) / sum(r["planned_ms"] for r in sel)

    out = {"speedup": speedup(rows), "speedup_far": speedup(far),
           "planning_ms_median": float(np.median([r["planning_ms"] for r in rows])),
           "planning_cpu_ms_median": float(np.median([r["planning_cpu_ms"] for r in rows])),
           "planning_cpu_ms_p95_max": max(r["planning_cpu_ms_p95"] for r in rows),
           "window_s": window_s, "backend": backend, "windows": rows}
    print(f"closed loop over the fly-by ({backend}): speed-up {out['speedup']:.2f}, beyond "
          f"{FAR_KM:.0f} km {out['speedup_far']:.2f}, planner {out['planning_ms_median']:.2f}"
          f" ms/tick (median; its CPU {out['planning_cpu_ms_median']:.2f} ms, the windows' "
          f"largest p95 {out['planning_cpu_ms_p95_max']:.2f} ms)")
    return out


def gl_frames_within_budget(size: int, budget: ErrorBudget) -> dict:
    """Open-loop GL frames at each window's start (``FLYBY_WINDOWS_S``): the planned frame
    (EffectPlanner's choice, the reduced-rate coma included) against the all-on frame
    through an ideal display, as ``run`` does with the reference renderer."""
    from renderer.gl.frame import GLRenderer

    gl = GLRenderer()
    template = load_scene(ROOT / "campaigns/scenes/close.yaml")
    rows = []
    try:
        for t0 in FLYBY_WINDOWS_S:
            r = np.array([70.0 * t0, 1000.0, 0.0])
            v = np.array([70.0, 0.0, 0.0])
            base = frame_scene(template, r, v, size)
            caches = {"all": TailCache(), "plan": TailCache()}
            _, all_on, planned = _arms(base, budget, caches, los_rate_C(base, r, v), gl=gl)
            full, (plan, got) = all_on(ideal=True), planned(ideal=True)
            diff = _differences(full, got, budget)
            rows.append({"t_s": t0, "range_km": float(np.linalg.norm(r)), **diff,
                         "centroid_diff_px": centroid_shift_px(full.expected_dn,
                                                               got.expected_dn),
                         "skipped": list(plan.skipped)})
            print(f"GL frame t={t0:7.1f} s: |ΔDN| {diff['max_diff_dn']:.3g} (budget "
                  f"{budget.dn}), ΔCoB {rows[-1]['centroid_diff_px']:.3g} px, skipped "
                  f"{','.join(plan.skipped)}", flush=True)
    finally:
        gl.release()
    centroid = [r["centroid_diff_px"] for r in rows if math.isfinite(r["centroid_diff_px"])]
    return {"max_diff_dn": max(r["max_diff_dn"] for r in rows),
            "max_centroid_diff_px": max(centroid) if centroid else None,
            "budget_dn": budget.dn, "budget_px": budget.px, "frames": rows}


def far_scene(size: int, budget: ErrorBudget, repeats: int) -> dict:
    """The 10⁵ km example scene (``campaigns/scenes/far.yaml``: unresolved nucleus) open
    loop, all-on vs planned, alternating, median of ``repeats`` — where the planner may drop
    the mesh and the shadow, unlike the demo fly-by's 10⁴ km start."""
    base = load_scene(ROOT / "campaigns/scenes/far.yaml")
    base = dataclasses.replace(base, camera=base.camera.with_size(size, size))
    _, all_on, planned = _arms(base, budget, {"all": TailCache(), "plan": TailCache()})

    full_ideal, (_, got_ideal) = all_on(ideal=True), planned(ideal=True)
    t_all, full = _timed(all_on, repeats)
    t_plan, (plan, got) = _timed(planned, repeats)
    res = {"all_on_ms": t_all, "planned_ms": t_plan, "speedup": t_all / t_plan,
           **_differences(full_ideal, got_ideal, budget), "skipped": list(plan.skipped)}
    print(f"far scene (10⁵ km, {size}², reference, open loop): all-on {t_all:.0f} ms, planned "
          f"{t_plan:.0f} ms, speed-up {res['speedup']:.2f}, |ΔDN| {res['max_diff_dn']:.3g}, "
          f"skipped {','.join(plan.skipped)}")
    return res


def summarise(rows: list[dict], budget: ErrorBudget, size: int, stride: int) -> dict:
    far = [r for r in rows if r["range_km"] > FAR_KM]
    near = [r for r in rows if r["range_km"] <= FAR_KM]

    def speedup(sel: list[dict]) -> float:
        return sum(r["all_on_ms"] for r in sel) / sum(r["planned_ms"] for r in sel)

    centroid = [r["centroid_diff_px"] for r in rows if math.isfinite(r["centroid_diff_px"])]
    out = {
        "speedup_far": speedup(far),
        "speedup_overall": speedup(rows),
        "max_diff_dn": max(r["max_diff_dn"] for r in rows),
        "max_diff_dn_displayed": max(r["max_diff_dn_displayed"] for r in rows),
        "max_display_flip_fraction": max(r["display_flip_fraction"] for r in rows),
        "max_centroid_diff_px": max(centroid) if centroid else None,
        "max_centroid_diff_px_resegmented": max(r["centroid_diff_px_resegmented"] for r in rows),
        "budget_dn": budget.dn,
        "budget_px": budget.px,
        "grid_px": size,
        "stride": stride,
        "far_range_km": FAR_KM,
        "frames": rows,
    }
    print()
    print(f"{'band':<16}{'frames':>7}{'all-on [ms]':>13}{'planned [ms]':>14}{'speed-up':>10}")
    for name, sel in (("far > 5000 km", far), ("near ≤ 5000 km", near), ("overall", rows)):
        if sel:
            a = sum(r["all_on_ms"] for r in sel) / len(sel)
            p = sum(r["planned_ms"] for r in sel) / len(sel)
            print(f"{name:<16}{len(sel):>7}{a:>13.0f}{p:>14.0f}{a / p:>10.2f}")
    print(f"max |ΔDN| {out['max_diff_dn']:.3g} (budget {budget.dn}), max ΔCoB "
          f"{out['max_centroid_diff_px']:.3g} px (budget {budget.px}; the DPU's estimator "
          f"re-thresholded on each frame {out['max_centroid_diff_px_resegmented']:.3g} px)")
    return out


_PLANNER_FRAMES = """
import dataclasses, time, numpy as np
from dpu_interfaces.sim.camera import CameraModel
from harness.effects.frame_pipeline import display_for_exposure, saturation_radiance
from harness.effects.scene_bounds import coma_peak_radiance, field_geometry, nucleus_peak_radiance
from gnc.dust import DustImpactParams, grain_bins
from renderer.nucleus import equivalent_radius_km
from renderer.scene import CameraPose, Effects
from renderer.scene_yaml import load_scene

def planner_frames(root, size, starts, ticks):
    template = load_scene(root + "/campaigns/scenes/close.yaml")
    fx = Effects(**{f.name: None for f in dataclasses.fields(Effects)} | {"coma": True,
                                                                        "nucleus": True})
    # the loop's context (PlanStage.frame): its sampled dust (one for the run) and frame
    # interval too
    dust = DustImpactParams(grain_bins(template.comet.coma),
                            R_nucleus_km=equivalent_radius_km(template.comet.nucleus),
                            R_max_km=template.comet.coma.R_max_km)
    out = []
    for t0 in starts:
        for k in range(ticks):
            t = t0 + 0.1 * k
            r, v = np.array([70.0 * t, 1000.0, 0.0]), np.array([70.0, 0.0, 0.0])
            pose = CameraPose.looking_at(r, (0.0, 0.0, 0.0), v_CN_N_km_s=tuple(v))
            scene = dataclasses.replace(template, pose=pose, effects=fx,
                                        camera=template.camera.with_size(size, size))
            model = CameraModel(intrinsics=scene.camera)
            geom = field_geometry(scene)
            peak = coma_peak_radiance(scene, geom) + nucleus_peak_radiance(scene, geom)
            exp = float(np.clip(0.7 * saturation_radiance(model, 1.0) / peak, 1e-4, 0.5))
            omega = tuple(scene.pose.dcm_CN @ (np.cross(r, v) / float(r @ r)))
            out.append((scene, model, exp, {"omega_CN_C_rad_s": omega,
                                            "display": display_for_exposure(model, exp),
                                            "frame_interval_s": 0.1, "dust": dust}))
    return out

def time_plans(plan, frames):
    # the planning thread's CPU time: on a loaded machine the wall time counts the waits
    ms = []
    for scene, model, exp, ctx in frames:
        t0 = time.thread_time()
        plan(scene, model, exp, **ctx)
        ms.append((time.thread_time() - t0) * 1e3)
    return ms
"""


def planner_cost(size: int, ticks: int = 20, old_tree: Path | None = None) -> dict:
    """The planner's CPU time per tick [ms] over ``ticks`` ticks of 0.1 s in each fly-by
    window:
    from scratch (``plan_effects``) and with the bounds kept (``EffectPlanner.plan``), and
    — with ``old_tree`` — the from-scratch planner of that checkout (and its EffectPlanner,
    if it has one), in a subprocess on the same frames in the same run (the first tick of
    each arm, which loads the catalogue, is dropped)."""
    import subprocess

    from harness.effects import EffectPlanner

    ns: dict = {}
    exec(_PLANNER_FRAMES, ns)  # noqa: S102 - the same frame code runs in the old tree too
    frames = ns["planner_frames"](str(ROOT), size, FLYBY_WINDOWS_S, ticks)
    fresh = ns["time_plans"](lambda *a, **k: plan_effects(*a, ErrorBudget(), **k), frames)
    planner = EffectPlanner(ErrorBudget())
    kept = ns["time_plans"](planner.plan, frames)
    out = {"fresh_ms_median": float(np.median(fresh[1:])),
           "fresh_ms_mean": float(np.mean(fresh[1:])),
           "kept_ms_median": float(np.median(kept[1:])),
           "kept_ms_mean": float(np.mean(kept[1:])),
           "kept_ms_p95": float(np.percentile(kept[1:], 95)),
           "kept_ms_max": float(np.max(kept[1:])),
           # full shadow maps vs ticks its witness pixels answered (EffectPlanner)
           "kept_recomputed": planner.recomputed, "ticks": len(frames)}
    if old_tree is not None:
        code = (_PLANNER_FRAMES + "\nimport json, sys\n"
                "from harness.effects import ErrorBudget, plan_effects\n"
                f"frames = planner_frames({str(old_tree)!r}, {size}, {FLYBY_WINDOWS_S!r}, "
                f"{ticks})\n"
                "ms = time_plans(lambda *a, **k: plan_effects(*a, ErrorBudget(), **k), frames)\n"
                "try:\n"
                "    from harness.effects import EffectPlanner\n"
                "    kept = time_plans(EffectPlanner(ErrorBudget()).plan, frames)\n"
                "except ImportError:  # a tree before the EffectPlanner\n"
                "    kept = None\n"
                "print(json.dumps([ms, kept]))\n")
        env = dict(os.environ, PYTHONPATH=str(old_tree))
        res = subprocess.run([sys.executable, "-c", code], env=env, cwd=old_tree,
                             capture_output=True, text=True, check=True)
        old, old_kept = json.loads(res.stdout.strip().splitlines()[-1])
        out["old_tree"] = str(old_tree)
        out["old_ms_median"] = float(np.median(old[1:]))
        out["old_ms_mean"] = float(np.mean(old[1:]))
        if old_kept is not None:  # that tree's EffectPlanner, on the same frames
            out["old_kept_ms_median"] = float(np.median(old_kept[1:]))
            out["old_kept_ms_mean"] = float(np.mean(old_kept[1:]))
    print("planner per tick [ms] (median / mean): " + ", ".join(
        f"{k} {out[k + '_ms_median']:.2f} / {out[k + '_ms_mean']:.2f}"
        for k in ("old", "old_kept", "fresh", "kept") if k + "_ms_median" in out)
        + f" (kept p95 {out['kept_ms_p95']:.2f}, max {out['kept_ms_max']:.2f}; "
        f"{out['kept_recomputed']})", flush=True)
    return out


def _gl_results(size: int, loop_repeats: int, old_tree: Path | None = None) -> dict:
    """The GL keys of effects.json: the fly-by's closed loop and its frames."""
    cost = planner_cost(size, old_tree=old_tree)
    flyby = closed_loop_flyby(size, loop_repeats)
    return {
        "planner_cost": cost,
        "closed_loop_gl_speedup": flyby["speedup"],
        "closed_loop_gl_speedup_far": flyby["speedup_far"],
        "closed_loop_gl_planning_ms": flyby["planning_ms_median"],
        "closed_loop_gl_planning_cpu_ms": flyby["planning_cpu_ms_median"],
        "closed_loop_gl_flyby": flyby,
        "gl_frames": gl_frames_within_budget(size, ErrorBudget()),
        "load_average_1min": os.getloadavg()[0],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--stride", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--loop-repeats", type=int, default=2)
    ap.add_argument("--gl-only", action="store_true",
                    help="re-run only the GL closed loop over the fly-by and the GL frames, "
                         "updating those keys of the existing effects.json")
    ap.add_argument("--old-tree", type=Path, default=None,
                    help="a checkout of the code before the EffectPlanner, whose from-scratch "
                         "planner is timed on the same frames in the same run")
    args = ap.parse_args(argv)
    if args.gl_only:
        path = RESULTS / "effects.json"
        out = json.loads(path.read_text()) if path.exists() else {}
        out.update(_gl_results(args.size, args.loop_repeats, args.old_tree))
        path.write_text(json.dumps(out, indent=1))
        return 0
    out = run(args.size, args.stride, ErrorBudget(), args.repeats)
    out["closed_loop"] = closed_loop(args.size, args.loop_repeats)
    out["closed_loop_gl"] = closed_loop(args.size, args.loop_repeats, 2.0, backend="gl")
    out["far_scene"] = far_scene(args.size, ErrorBudget(), args.repeats)
    out.update(_gl_results(args.size, args.loop_repeats, args.old_tree))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "effects.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
