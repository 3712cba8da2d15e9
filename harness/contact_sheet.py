"""A contact sheet of the shipped 70 km/s fly-by: what the camera sees, open loop.

The camera is pointed perfectly at the nucleus along the shipped trajectory; each frame is
rendered with the float64 reference renderer, and the frames (.npy), a contact sheet (PNG,
log stretch) and a short Markdown table (range, phase angle, peak radiance, the nucleus's
photocentre offset from the true centre) are written. It is the quick look at a scene
before a closed-loop run (``comet-hil contact-sheet``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from harness.image_io import log_stretch, write_frame
from harness.trajectory_csv import read_trajectory_csv
from renderer.reference import render
from renderer.scene import CameraPose, Scene
from renderer.scene_yaml import load_scene

__all__ = ["DEMO_SCENE", "DEMO_TRAJECTORY", "write_contact_sheet"]

_ROOT = Path(__file__).resolve().parent.parent
DEMO_TRAJECTORY = _ROOT / "campaigns" / "trajectories" / "demo_flyby_70kms.csv"
DEMO_SCENE = _ROOT / "campaigns" / "scenes" / "close.yaml"


def _frame_scene(base: Scene, r_km: np.ndarray, v_km_s: np.ndarray, size_px: int) -> Scene:
    pose = CameraPose.looking_at(r_km, (0.0, 0.0, 0.0), v_CN_N_km_s=tuple(float(c) for c in v_km_s))
    return dataclasses.replace(base, pose=pose, camera=base.camera.with_size(size_px, size_px))


def write_contact_sheet(out_dir: Path, size_px: int = 512, n_frames: int = 12) -> Path:
    """Render ``n_frames`` along the demo fly-by into ``out_dir``; return the report path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    traj = read_trajectory_csv(DEMO_TRAJECTORY)
    base = load_scene(DEMO_SCENE)
    times = np.linspace(traj.t_s[0], traj.t_s[-1], n_frames)
    rows = []
    stretched = []
    for k, t in enumerate(times):
        r, v = traj.state_at(float(t))
        scene = _frame_scene(base, r, v, size_px)
        frame = render(scene)
        write_frame(out_dir / f"frame_{k:03d}.npy", frame.radiance)
        stretched.append(log_stretch(frame.radiance))
        range_km = float(np.linalg.norm(r))
        phase_deg = math.degrees(math.acos(float(np.dot(r / range_km, scene.sun.s_hat))))
        row = {
            "frame": k,
            "t_s": float(t),
            "range_km": range_km,
            "phase_deg": phase_deg,
            "peak_W_m2_sr_nm": frame.peak,
            "stars": len(frame.stars),
        }
        if frame.nucleus is not None and frame.nucleus.flux_W_m2_nm > 0:
            cx, cy = scene.camera.principal_point_px
            row["photocentre_offset_px"] = float(
                np.hypot(frame.nucleus.centroid_px[0] - cx, frame.nucleus.centroid_px[1] - cy)
            )
        rows.append(row)
    sheet = out_dir / "contact_sheet.png"
    _contact_sheet(sheet, stretched, rows)
    (out_dir / "frames.json").write_text(json.dumps(rows, indent=2))
    report = out_dir / "report.md"
    lines = [
        "# comet-hil contact sheet: 70 km/s, 1000 km fly-by (open loop, perfect pointing)",
        "",
        f"Trajectory: `{DEMO_TRAJECTORY.relative_to(_ROOT)}`; scene template: "
        f"`{DEMO_SCENE.relative_to(_ROOT)}`; {size_px}×{size_px} px, reference renderer.",
        "",
        "![contact sheet](contact_sheet.png)",
        "",
        "| frame | t [s] | range [km] | phase [°] | peak [W m⁻² sr⁻¹ nm⁻¹] | stars "
        "| photocentre offset [px] |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r_ in rows:
        off = r_.get("photocentre_offset_px")
        lines.append(
            f"| {r_['frame']} | {r_['t_s']:.1f} | {r_['range_km']:.0f} | {r_['phase_deg']:.1f} | "
            f"{r_['peak_W_m2_sr_nm']:.3g} | {r_['stars']} | {'' if off is None else f'{off:.2f}'} |"
        )
    report.write_text("\n".join(lines) + "\n")
    return report


def _contact_sheet(path: Path, frames: list[np.ndarray], rows: list[dict[str, float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(frames)
    cols = min(4, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3 * cols, 3.2 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img, row in zip(axes.ravel(), frames, rows, strict=False):
        ax.imshow(img, cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"t = {row['t_s']:+.0f} s, {row['range_km']:.0f} km", fontsize=9)
    fig.suptitle("comet-hil fly-by, open loop (log stretch, 6 decades)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
