"""The ``comet-hil`` command line: the demo, closed-loop runs and reports, rendering, the
simulated DPU, campaigns and the service.

Each subcommand parses its arguments and calls one function in the package; no physics
lives here.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["main"]

DEMO_SCENARIO = Path(__file__).resolve().parent.parent / "campaigns" / "scenarios" / "flyby.yaml"


def _cmd_render(args: argparse.Namespace) -> int:
    from harness.image_io import write_frame
    from renderer.scene_yaml import load_scene

    scene = load_scene(args.scene)
    if args.size:
        import dataclasses

        scene = dataclasses.replace(scene, camera=scene.camera.with_size(args.size, args.size))
    t0 = time.perf_counter()
    if args.backend == "reference":
        from renderer.reference import render

        radiance = render(scene).radiance
    elif args.backend in ("gl", "planes"):
        from renderer.backends import render_with_backend

        radiance = render_with_backend(scene, args.backend)
    else:  # argparse's choices make this unreachable
        raise ValueError(args.backend)
    dt = time.perf_counter() - t0
    out = write_frame(args.out, radiance, header={"SCENE": scene.name, "BACKEND": args.backend})
    print(
        f"{scene.name}: {radiance.shape[1]}×{radiance.shape[0]} px, peak {radiance.max():.4g} "
        f"W m⁻² sr⁻¹ nm⁻¹, {args.backend} in {dt * 1e3:.0f} ms → {out}"
    )
    return 0


def _cmd_contact_sheet(args: argparse.Namespace) -> int:
    from harness.contact_sheet import write_contact_sheet

    report = write_contact_sheet(Path(args.out), size_px=args.size, n_frames=args.frames)
    print(f"contact sheet: {report}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from harness.orchestrator.run import run_scenario

    overrides = dict(_parse_set(s) for s in args.set)
    summary, report = run_scenario(
        args.scenario, args.out, overrides, args.seed, progress=not args.quiet
    )
    state = "complete" if summary.complete else f"INCOMPLETE ({summary.error})"
    fps = summary.frames / max(summary.wall_s, 1e-9)
    counted = f"{summary.frames} frames in {summary.wall_s:.0f} s ({fps:.1f} frames/s)"
    run_dir = summary.out_dir
    sc_json = run_dir / "scenario.json"
    declared = sc_json.exists() and json.loads(sc_json.read_text()).get("cameras")
    if declared and (run_dir / "cameras.json").exists():  # several: the summary counts ticks
        cams = json.loads((run_dir / "cameras.json").read_text()).get("cameras", [])
        counted = (
            f"{summary.frames} loop ticks in {summary.wall_s:.0f} s ({fps:.1f} ticks/s); "
            "camera frames " + ", ".join(f"{c['name']} {c['frames']}" for c in cams)
        )
    print(
        f"{counted}, {state}; packets lost {summary.packets_lost}, "
        f"late DPU frames {summary.late_frames}; report: {report}"
    )
    return 0 if summary.complete else 1


def _cmd_demo(args: argparse.Namespace) -> int:
    args.scenario = DEMO_SCENARIO
    args.set, args.seed = [], None
    return _cmd_run(args)


def _cmd_report(args: argparse.Namespace) -> int:
    from harness.report import write_report

    print(f"report: {write_report(args.run_dir)}")
    return 0


def _parse_set(text: str) -> tuple[str, object]:
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"--set expects KEY=VALUE (e.g. comet.activity=1.5), got {text!r}")
    return key.strip(), yaml.safe_load(value)


def _cmd_calibrate_display(args: argparse.Namespace) -> int:
    from harness.display.calibrate_bench import calibrate_scenario_display
    from harness.display.calibrate_geometry import SpotSettings

    spots = SpotSettings(spacing_px=args.spacing, n_frames=args.frames)
    cal = calibrate_scenario_display(args.scenario, args.out, args.camera, spots, args.seed)
    g = cal.geometry
    k1, k2, p1, p2, k3 = g.distortion
    print(
        f"{len(cal.spots_uv_px)} spots; focal {g.focal_px:.3f} px, axis ({g.cu_px:.3f}, "
        f"{g.cv_px:.3f}) px, roll {g.rotvec_rad[2] * 206264.806:.2f}″, k1 {k1:.4g}, k2 {k2:.4g}, "
        f"p1 {p1:.4g}, p2 {p2:.4g}, k3 {k3:.4g}; residual {cal.residual_arcsec_rms:.3f}″ rms "
        f"→ {args.out}"
    )
    return 0


def _cmd_sim_dpu(args: list[str]) -> int:
    from dpu_interfaces.sim.dpu_process import main as sim_dpu_main

    return sim_dpu_main(args)


def _image_side(text: str) -> int:
    """``--size``: a positive image side within the configured maximum, checked before any
    scene is loaded or frame allocated."""
    from renderer.scene import check_image_side

    try:
        n = int(text)
        if n < 8:
            raise ValueError(f"an image side must be ≥ 8 px, got {n}")
        check_image_side("--size", n)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err
    return n


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="comet-hil", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render one scene file to .npy, .png or .fits")
    r.add_argument("scene", type=Path, help="scene YAML (e.g. campaigns/scenes/close.yaml)")
    r.add_argument("--backend", choices=("reference", "gl", "planes"), default="reference")
    r.add_argument("--out", type=Path, required=True, help="output file: .npy, .png or .fits")
    r.add_argument(
        "--size", type=_image_side, default=None,
        help="render at N×N pixels, same field of view",
    )
    r.set_defaults(func=_cmd_render)

    d = sub.add_parser(
        "demo",
        help="the main job: a closed-loop 70 km/s fly-by with a NAVCAM, a wide-angle camera "
        "and a star tracker, each against its own simulated DPU",
    )
    d.add_argument("--out", type=Path, default=Path("runs/demo"))
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)

    run = sub.add_parser("run", help="run a closed-loop scenario into a run folder with its report")
    run.add_argument("scenario", type=Path)
    run.add_argument("--out", type=Path, required=True)
    run.add_argument("--seed", type=int, default=None)
    run.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="dotted-key override"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser("report", help="(re)write a run folder's report, complete or not")
    rep.add_argument("run_dir", type=Path)
    rep.set_defaults(func=_cmd_report)

    cs = sub.add_parser("contact-sheet", help="open-loop frames along the shipped fly-by")
    cs.add_argument("--out", type=Path, default=Path("runs/contact_sheet"))
    cs.add_argument("--size", type=int, default=512, help="frame size in pixels (N×N)")
    cs.add_argument("--frames", type=int, default=12, help="frames along the fly-by")
    cs.set_defaults(func=_cmd_contact_sheet)

    cd = sub.add_parser(
        "calibrate-display",
        help="geometric calibration of a camera's stimulator: show a grid of spots, centroid "
        "them in the camera's raw frames, fit the collimator (homography + distortion) and "
        "write the file that display.geometry_calibration names",
    )
    cd.add_argument("scenario", type=Path, help="scenario YAML (its display and camera)")
    cd.add_argument("--out", type=Path, required=True, help="calibration file to write (.json)")
    cd.add_argument("--camera", default=None, help="camera name (default: first navigation one)")
    cd.add_argument("--spacing", type=int, default=32, help="spot spacing [display px]")
    cd.add_argument("--frames", type=int, default=4, help="raw frames averaged")
    cd.add_argument("--seed", type=int, default=0)
    cd.set_defaults(func=_cmd_calibrate_display)

    for name in ("campaign", "serve", "accuracy-report"):
        sub.add_parser(name, help=f"see comet-hil {name} --help", add_help=False)
    sub.add_parser(
        "sim-dpu", help="run the simulated camera + DPU process (see --help)", add_help=False
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "sim-dpu":
        return _cmd_sim_dpu(argv[1:])
    if argv and argv[0] == "campaign":
        from harness.campaigns.cli import campaign_main

        return campaign_main(argv[1:])
    if argv and argv[0] == "accuracy-report":
        from harness.effects.report import main as accuracy_report_main

        return accuracy_report_main(argv[1:])
    if argv and argv[0] == "serve":
        from harness.service.cli import serve_main

        return serve_main(argv[1:])
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, OSError) as err:
        print(f"comet-hil {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
