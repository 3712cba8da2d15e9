"""The ``comet-hil`` command line: render a scene, run the demo, start the simulated DPU.

Each subcommand parses its arguments and calls one function in the package; no physics
lives here.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main"]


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


def _cmd_demo(args: argparse.Namespace) -> int:
    from harness.demo import run_demo

    report = run_demo(Path(args.out), size_px=args.size, n_frames=args.frames)
    print(f"demo report: {report}")
    return 0


def _cmd_sim_dpu(args: list[str]) -> int:
    from dpu_interfaces.sim.dpu_process import main as sim_dpu_main

    return sim_dpu_main(args)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="comet-hil", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render one scene file to .npy, .png or .fits")
    r.add_argument("scene", type=Path, help="scene YAML (e.g. campaigns/scenes/close.yaml)")
    r.add_argument("--backend", choices=("reference", "gl", "planes"), default="reference")
    r.add_argument("--out", type=Path, required=True, help="output file: .npy, .png or .fits")
    r.add_argument(
        "--size", type=int, default=None, help="render at N×N pixels, same field of view"
    )
    r.set_defaults(func=_cmd_render)

    d = sub.add_parser("demo", help="the main job: the shipped fly-by, rendered, with a report")
    d.add_argument("--out", type=Path, default=Path("runs/demo"))
    d.add_argument("--size", type=int, default=512, help="frame size in pixels (N×N)")
    d.add_argument("--frames", type=int, default=12, help="frames along the fly-by")
    d.set_defaults(func=_cmd_demo)

    sub.add_parser(
        "sim-dpu", help="run the simulated camera + DPU process (see --help)", add_help=False
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "sim-dpu":
        return _cmd_sim_dpu(argv[1:])
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, OSError) as err:
        print(f"comet-hil {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
