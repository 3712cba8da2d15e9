"""Plots of the old-vs-new sections of render_gl.json and closed_loop.json (run after them).

Writes benchmarks/results/render_gl_old_vs_new.png (frames/s and CPU ms per frame of the
three key 1024² scenes) and closed_loop_old_vs_new.png (1024² loop fps and stage ms), each
an old/new bar pair per row, from the medians the benchmarks stored (``--old-tree``).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def bars(ax: plt.Axes, old: dict[str, float], new: dict[str, float], keys: list[str],
         title: str) -> None:
    """Old and new side by side for each key."""
    x = range(len(keys))
    ax.bar([i - 0.2 for i in x], [old[k] for k in keys], 0.4, label="old (main)")
    ax.bar([i + 0.2 for i in x], [new[k] for k in keys], 0.4, label="new (glfast)")
    ax.set_xticks(list(x), keys, rotation=20, fontsize=7)
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7)


def main() -> None:
    render = json.loads((RESULTS / "render_gl.json").read_text()).get("old_vs_new")
    if render:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        fps = [k for k in render["new"] if k.startswith("fps")]
        cpu = [k for k in render["new"] if k.startswith("cpu")]
        bars(axes[0], render["old"], render["new"], fps, "GL frames/s at 1024² (wall, loaded)")
        bars(axes[1], render["old"], render["new"], cpu, "CPU ms per frame (all threads)")
        fig.tight_layout()
        fig.savefig(RESULTS / "render_gl_old_vs_new.png", dpi=120)
    loop = json.loads((RESULTS / "closed_loop.json").read_text()).get("old_vs_new_1024")
    if loop:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        keys = ["fps", "render_ms", "display_ms", "camera_ms", "dpu_ms"]
        bars(ax, loop["old"], loop["new"], keys, "closed loop 1024² (in-process DPU)")
        fig.tight_layout()
        fig.savefig(RESULTS / "closed_loop_old_vs_new.png", dpi=120)


if __name__ == "__main__":
    main()
