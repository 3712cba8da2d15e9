"""Benchmark: frames per second of the whole closed loop in SIL lock-step, split by stage.

Runs the demo fly-by with its NAVCAM alone (campaigns/scenarios/flyby_navcam.yaml: 70 km/s,
1000 km, 67P-like nucleus, GL renderer, 10-bit display with dither, noisy NAVCAM, simulated
DPU, EKF, PD control, sampled dust) for a window around closest approach at 1024² (and
512²), with the DPU in-process — where the camera and DPU stages are timed separately — and
over the pty serial link, whose extra cost is the link stage. Prints a table and writes
benchmarks/results/closed_loop.json (loop_fps_1024, loop_fps_512, per-stage ms).

Several cameras (the demo, campaigns/scenarios/flyby.yaml, DPUs in-process): the NAVCAM alone,
NAVCAM + wide-angle camera, and all three with the star tracker, every camera at 512² so
the cost per camera compares: ``loop_fps_3cam`` is NAVCAM frames per wall second with all
three, ``multicam_scaling`` the ms per NAVCAM frame for 1, 2 and 3 cameras.
``--multicam-only`` runs just these and updates the JSON's multi-camera keys.
Wall-clock on this shared 2-core machine: compare ratios within one run.

``--display-ab N``: the display stage alone at 1024² (the demo's 10-bit temporal-dither
panel, auto gain, a rendered 1024² coma frame), the CPU driver and the GPU pass
(renderer.gl.display_pass) alternating N times in one process: wall and CPU ms medians,
the levels checked equal; stored under ``display_stage_ab_1024``.

``--old-tree PATH`` (e.g. ``git archive main | tar -x -C PATH``): the 1024² in-process case
is also run with that tree's code and this tree's, in alternating subprocesses
(``--rounds`` each), and the medians of fps and of each stage go under ``old_vs_new_1024``;
``tick_cpu_ms`` is the process's CPU time per tick (all its threads; in-process, the whole
loop's), steadier than wall time on a loaded machine. ``--compare-only`` runs just that.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# --code-root: run another tree's code (old_vs_new); otherwise this tree's
CODE = Path(sys.argv[sys.argv.index("--code-root") + 1]) if "--code-root" in sys.argv else ROOT
sys.path.insert(0, str(CODE))

from harness.metrics import table_arrays  # noqa: E402
from harness.orchestrator.dpu_session import InProcessDpu  # noqa: E402
from harness.orchestrator.loop import Orchestrator  # noqa: E402
from harness.orchestrator.telemetry import read_rows  # noqa: E402
from harness.scenario import load_scenario  # noqa: E402

SCENARIO = CODE / "campaigns" / "scenarios" / "flyby_navcam.yaml"
SCENARIO_3CAM = CODE / "campaigns" / "scenarios" / "flyby.yaml"
MULTICAM_SIZE = 512


class _TimedInProcess(InProcessDpu):
    """Records the camera and DPU stages of each in-process exchange."""

    def __init__(self, config) -> None:  # noqa: ANN001 - PipelineConfig
        super().__init__(config)
        self.camera_ms: list[float] = []
        self.dpu_ms: list[float] = []

    def exchange(self, frame_id, shown, t_mid_ns):  # noqa: ANN001, ANN201
        tm = super().exchange(frame_id, shown, t_mid_ns)
        self.camera_ms.append(self.pipeline.last_camera_ms)
        self.dpu_ms.append(self.pipeline.last_dpu_ms)
        return tm


def _run(size: int, link: str, frames: int, out: Path) -> dict[str, float]:
    sc = load_scenario(
        SCENARIO,
        {
            "render.size_px": size,
            "dpu.link": link,
            "time.t_start_s": -frames / 20.0,
            "time.t_end_s": frames / 20.0,
            "dust.sampled": True,
        },
    )
    orch = Orchestrator(sc, out)
    # CPU time of this process per tick (every thread: llvmpipe's, the prefetch pools'):
    # steadier than wall time on a shared machine; in-process it is the whole loop's
    tick_cpu_ms: list[float] = []
    tick = orch.tick

    def cpu_tick(*a, **k):  # noqa: ANN002, ANN003, ANN202
        c0 = time.process_time()
        rec = tick(*a, **k)
        tick_cpu_ms.append(1e3 * (time.process_time() - c0))
        return rec

    orch.tick = cpu_tick  # type: ignore[method-assign]
    timed: list[_TimedInProcess] = []
    if link == "inprocess":
        import harness.orchestrator.loop as loop_mod

        original = loop_mod.open_dpu_session

        def patched(link_kind, config, *a, **k):  # noqa: ANN001, ANN202
            d = _TimedInProcess(config)
            timed.append(d)
            return d

        loop_mod.open_dpu_session = patched
        try:
            t0 = time.perf_counter()
            summary = orch.run()
        finally:
            loop_mod.open_dpu_session = original
    else:
        t0 = time.perf_counter()
        summary = orch.run()
    wall = time.perf_counter() - t0
    if not summary.complete:
        raise RuntimeError(f"benchmark run failed: {summary.error}")
    t = table_arrays(read_rows(out / "timing.csv"))
    skip = 3  # warm-up: GL context, shader compile, mesh upload
    med = lambda k: float(statistics.median(t[k][skip:]))  # noqa: E731
    row = {
        "fps": (summary.frames - skip) / float(sum(t["tick_ms"][skip:]) / 1e3),
        "wall_s": wall,
        "render_ms": med("render_ms"),
        "display_ms": med("display_ms"),
        "dpu_exchange_ms": med("dpu_ms"),
        "gnc_ms": med("gnc_ms"),
        "tick_ms": med("tick_ms"),
        "tick_cpu_ms": float(statistics.median(tick_cpu_ms[skip:])),
    }
    if timed:
        row["camera_ms"] = float(statistics.median(timed[0].camera_ms[skip:]))
        row["dpu_ms"] = float(statistics.median(timed[0].dpu_ms[skip:]))
    return row


def _run_cameras(n_cameras: int, frames: int, out: Path) -> dict[str, float]:
    """The first ``n_cameras`` of the 3-camera scenario, all at 512², DPUs in-process."""
    import yaml

    data = yaml.safe_load(SCENARIO_3CAM.read_text())
    cams = [
        {**c, "size_px": MULTICAM_SIZE, "dpu": {**c.get("dpu", {}), "link": "inprocess"}}
        for c in data["cameras"][:n_cameras]
    ]
    sc = load_scenario(
        SCENARIO_3CAM,
        {
            "cameras": cams,
            "render.size_px": MULTICAM_SIZE,
            "dpu.link": "inprocess",
            "time.t_start_s": -frames / 20.0,
            "time.t_end_s": frames / 20.0,
        },
    )
    t0 = time.perf_counter()
    summary = Orchestrator(sc, out).run()
    wall = time.perf_counter() - t0
    if not summary.complete:
        raise RuntimeError(f"benchmark run failed: {summary.error}")
    t = table_arrays(read_rows(out / "timing.csv"))
    tel = table_arrays(read_rows(out / "telemetry.csv"))
    skip = 6  # warm-up ticks: GL context, shader compile, mesh upload per camera
    nav_frames = float(tel["cam_fired"][skip:].sum())
    loop_s = float(sum(t["tick_ms"][skip:]) / 1e3)
    return {
        "cameras": n_cameras,
        "fps": nav_frames / loop_s,
        "ms_per_navcam_frame": 1e3 * loop_s / nav_frames,
        "camera_frames_per_s": float(t["camera_frames"][skip:].sum()) / loop_s,
        "render_ms_per_tick": float(statistics.mean(t["render_ms"][skip:])),
        "dpu_ms_per_tick": float(statistics.mean(t["dpu_ms"][skip:])),
        "gnc_ms_per_tick": float(statistics.mean(t["gnc_ms"][skip:])),
        "wall_s": wall,
    }


def _multicam(frames: int, tmp: Path) -> dict[str, object]:
    rows = {n: _run_cameras(n, frames, tmp / f"cams{n}") for n in (1, 2, 3)}
    print(f"{'cameras (512²)':16s} {'NAVCAM fps':>10s} {'ms/frame':>9s} {'cam frames/s':>12s}")
    for n, r in rows.items():
        print(f"{n:<16d} {r['fps']:10.2f} {r['ms_per_navcam_frame']:9.1f} "
              f"{r['camera_frames_per_s']:12.2f}")
    base = rows[1]["ms_per_navcam_frame"]
    return {
        "loop_fps_3cam": rows[3]["fps"],
        "multicam_scaling": {
            str(n): {**r, "cost_vs_1cam": r["ms_per_navcam_frame"] / base}
            for n, r in rows.items()
        },
    }


def _display_ab(n: int) -> dict[str, object]:
    """The display stage (drive levels + the light shown), CPU driver vs GPU pass."""
    import resource

    import numpy as np

    from harness.orchestrator.chain import ImageChain
    from harness.scenario import DisplaySettings
    from renderer.coma_model import default_coma
    from renderer.gl.frame import GLRenderer
    from renderer.scene import NAVCAM, CameraPose, Comet, Nucleus, Scene, Sun

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    cam = NAVCAM.with_size(1024, 1024)
    scene = Scene(pose=CameraPose.looking_at((1000.0, 50.0, 20.0)), camera=cam,
                  sun=Sun(s_hat_N=(0.6, 0.8, 0.0)),
                  comet=Comet(nucleus=Nucleus(radius_km=2.0), coma=default_coma()))
    gl = GLRenderer()
    frame = gl.render(scene, read_geometry=False).radiance
    settings = DisplaySettings()
    cpu_chain = ImageChain(cam, settings, backend="reference", seed=1)
    gpu_chain = ImageChain(cam, settings, backend="gl", seed=1, gl_renderer=gl, gpu_display=True)
    gain = settings.headroom * settings.max_radiance / float(frame.max())
    times: dict[str, list[tuple[float, float]]] = {"cpu": [], "gpu": []}
    equal = True
    for i in range(n + 1):
        got = {}
        for name, chain in (("cpu", cpu_chain), ("gpu", gpu_chain)):
            chain.driver.scene_gain = gain
            c0, t0 = cpu(), time.perf_counter()
            drive = chain._drive_levels(frame)
            shown = chain._shown(drive, gain)
            if i:  # the first round compiles and allocates
                times[name].append((1e3 * (time.perf_counter() - t0), 1e3 * (cpu() - c0)))
            got[name] = (drive, shown)
        pairs = zip(got["cpu"], got["gpu"], strict=True)
        equal = equal and all(np.array_equal(a, b) for a, b in pairs)
    gpu_chain.close()
    gl.release()
    med = {f"{name}_{kind}_ms": statistics.median(t[j] for t in ts)
           for name, ts in times.items() for j, kind in enumerate(("wall", "cpu"))}
    return {**med, "levels_and_light_equal": equal, "rounds": n,
            "wall_speedup": med["cpu_wall_ms"] / med["gpu_wall_ms"],
            "cpu_time_speedup": med["cpu_cpu_ms"] / med["gpu_cpu_ms"],
            "load_average_1min": os.getloadavg()[0]}


def _old_vs_new(old_tree: Path, frames: int, rounds: int) -> dict[str, object]:
    """The 1024² cases (in-process and serial link) with the old tree's code and this
    tree's, alternating subprocesses: old, new, old, new, … per link."""
    import subprocess

    out: dict[str, object] = {"old_tree": str(old_tree), "rounds": rounds, "frames": frames}
    for link in ("inprocess", "serial"):
        runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
        loads = []
        for _ in range(rounds):
            for name, tree in (("old", old_tree), ("new", ROOT)):
                with tempfile.NamedTemporaryFile(suffix=".json") as f:
                    subprocess.run(
                        [sys.executable, __file__, "--code-root", str(tree), "--frames",
                         str(frames), "--row-json", f.name, "--row-link", link],
                        check=True, cwd=tree,
                    )
                    runs[name].append(json.loads(Path(f.name).read_text()))
                loads.append(os.getloadavg()[0])
        med = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
               for name, rs in runs.items()}
        out[link] = {
            **med,
            "fps_ratio_new_over_old": med["new"]["fps"] / med["old"]["fps"],
            "display_ms_ratio_old_over_new": med["old"]["display_ms"] / med["new"]["display_ms"],
            "load_average_1min": loads,
        }
    return out


def _print_old_vs_new(compare: dict) -> None:  # type: ignore[type-arg]
    for link in ("inprocess", "serial"):
        c = compare[link]
        loads = [round(x, 2) for x in c["load_average_1min"]]
        print(f"1024² {link}, old ({compare['old_tree']}) vs new, {compare['frames']} frames, "
              f"{compare['rounds']} rounds, load average {loads}:")
        for k in c["new"]:
            print(f"  {k:18s} old {c['old'][k]:8.2f}  new {c['new'][k]:8.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--multicam-only", action="store_true")
    p.add_argument("--old-tree", type=Path, help="a checkout of the old code (old_vs_new)")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--compare-only", action="store_true",
                   help="with --old-tree: only the old/new comparison (no results JSON)")
    p.add_argument("--compare-json", type=Path, help="with --compare-only: write it here")
    p.add_argument("--code-root", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--row-json", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--row-link", default="inprocess", help=argparse.SUPPRESS)
    p.add_argument("--display-ab", type=int, default=0, metavar="N")
    args = p.parse_args()
    out = ROOT / "benchmarks" / "results" / "closed_loop.json"
    if args.display_ab:
        ab = _display_ab(args.display_ab)
        print(json.dumps(ab, indent=1))
        old = json.loads(out.read_text()) if out.exists() else {}
        out.write_text(json.dumps({**old, "display_stage_ab_1024": ab}, indent=2) + "\n")
        return
    if args.row_json is not None:
        with tempfile.TemporaryDirectory() as tmp:
            row = _run(1024, args.row_link, args.frames, Path(tmp) / "run")
        args.row_json.write_text(json.dumps(row))
        return
    compare = _old_vs_new(args.old_tree, args.frames, args.rounds) if args.old_tree else None
    if compare is not None and args.compare_only:
        _print_old_vs_new(compare)
        if args.compare_json is not None:
            args.compare_json.write_text(json.dumps(compare, indent=2) + "\n")
        return
    if args.multicam_only:
        with tempfile.TemporaryDirectory() as tmp:
            multi = _multicam(args.frames, Path(tmp))
        old = json.loads(out.read_text()) if out.exists() else {}
        out.write_text(json.dumps({**old, **multi}, indent=2) + "\n")
        print(f"loop_fps_3cam = {multi['loop_fps_3cam']:.2f} → {out.relative_to(ROOT)}")
        return
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        multi = _multicam(args.frames, Path(tmp))
        for size, link in (
            (1024, "inprocess"),
            (1024, "serial"),
            (512, "inprocess"),
            (512, "serial"),
        ):
            results[f"{size}_{link}"] = _run(size, link, args.frames, Path(tmp) / f"{size}_{link}")
    print(
        f"{'case':16s} {'fps':>6s} {'render':>8s} {'display':>8s} {'camera':>8s} {'DPU':>8s} "
        f"{'link':>8s} {'GNC':>8s}   [median ms per frame]"
    )
    for size in (1024, 512):
        ip, se = results[f"{size}_inprocess"], results[f"{size}_serial"]
        link_ms = se["dpu_exchange_ms"] - ip["dpu_exchange_ms"]
        ip["link_ms"] = link_ms
        for name, r in ((f"{size}² in-process", ip), (f"{size}² serial", se)):
            print(
                f"{name:16s} {r['fps']:6.1f} {r['render_ms']:8.1f} {r['display_ms']:8.1f} "
                f"{ip.get('camera_ms', float('nan')):8.1f} {ip.get('dpu_ms', float('nan')):8.1f} "
                f"{(link_ms if r is se else 0.0):8.1f} {r['gnc_ms']:8.1f}"
            )
    summary = {
        "loop_fps_1024": results["1024_serial"]["fps"],
        "loop_fps_1024_inprocess": results["1024_inprocess"]["fps"],
        "loop_fps_512": results["512_serial"]["fps"],
        "stage_ms_1024": {
            "render": results["1024_inprocess"]["render_ms"],
            "display": results["1024_inprocess"]["display_ms"],
            "camera": results["1024_inprocess"]["camera_ms"],
            "dpu": results["1024_inprocess"]["dpu_ms"],
            "link": results["1024_inprocess"]["link_ms"],
            "gnc": results["1024_inprocess"]["gnc_ms"],
        },
        "cases": results,
        "frames_per_case": args.frames,
        "load_average_1min": os.getloadavg()[0],
        **multi,
    }
    if compare is not None:
        summary["old_vs_new_1024"] = compare
        _print_old_vs_new(compare)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"loop_fps_1024 = {summary['loop_fps_1024']:.1f} (serial link), "
        f"{summary['loop_fps_1024_inprocess']:.1f} in-process → {out.relative_to(ROOT)}"
    )


if __name__ == "__main__":
    main()
