"""Builder of ``tests/data/tick_fixture.npz``: the demo's first 10 s, as the code before the
orchestrator refactor wrote them (tests/test_tick_fixture.py compares a fresh run with it).
The demo is ``campaigns/scenarios/flyby.yaml`` (three cameras, GL renderer, sampled dust)
with its DPUs in process (:data:`OVERRIDES`).

The fixture is the raw text of every deterministic table the run writes — ``telemetry.csv``,
``cameras/<name>.csv``, ``effects.jsonl``, ``events.jsonl``, ``metrics.json``,
``cameras.json`` and ``scenario.json`` — so a comparison can be exact (floats are written
with ``repr``). The wall-clock tables (``timing.csv``, ``status.json``) are left out;
``effects.jsonl`` is stored whole, and the test drops its per-plan wall and CPU times
(``planning_ms``, ``planning_cpu_ms``: ``_WALL_CLOCK_KEYS`` there) on both sides.

Regenerate it against the code whose behaviour is the reference, e.g. after merging a branch
that legitimately changes radiometry::

    git worktree add /tmp/orig <commit>
    cd /tmp/orig && PYTHONPATH=/tmp/orig /work/main/.venv/bin/python \\
        <repo>/tests/data/make_tick_fixture.py --out <repo>/tests/data/tick_fixture.npz

The script imports only ``harness.orchestrator.run.run_scenario``, which every version of the
code has, so it runs against the tree on ``PYTHONPATH`` whichever version that is.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

SCENARIO = "campaigns/scenarios/flyby.yaml"
#: the demo starts at t = -142.5 s; its first 10 s are 200 ticks at 20 Hz, 3 cameras
WINDOW_S = 10.0
T_START_S = -142.5
#: every camera's DPU in process: the same pipeline and packet round trip as the demo's pty
#: links, without three sim-DPU processes whose start-up races a 5 s watchdog on a loaded
#: machine (the links' own behaviour is tests/test_dpu_process.py's and the links tests')
OVERRIDES = {
    "dpu.link": "inprocess",
    "cameras[1].dpu.link": "inprocess",
    "cameras[2].dpu.link": "inprocess",
}
TABLES = (
    "telemetry.csv",
    "effects.jsonl",
    "events.jsonl",
    "metrics.json",
    "cameras.json",
    "scenario.json",  # not compared (it grows with the schema): the report reads it
)


def run_window(repo: Path, out_dir: Path) -> Path:
    """Run the demo scenario's first ``WINDOW_S`` seconds into ``out_dir``."""
    from harness.orchestrator.run import run_scenario

    summary, _ = run_scenario(
        repo / SCENARIO,
        out_dir,
        {"time.t_start_s": T_START_S, "time.t_end_s": T_START_S + WINDOW_S, **OVERRIDES},
    )
    if not summary.complete:
        raise RuntimeError(f"the fixture run did not complete: {summary.error}")
    return out_dir


def table_texts(run_dir: Path) -> dict[str, str]:
    """The deterministic tables of a run folder by relative path, as text."""
    texts = {name: (run_dir / name).read_text() for name in TABLES}
    for p in sorted((run_dir / "cameras").glob("*.csv")):
        texts[f"cameras/{p.name}"] = p.read_text()
    return texts


def environment() -> dict[str, str]:
    """What the fixture's floats depend on besides the code: the numeric libraries and the GL
    driver (their kernels differ in the last bits between versions, and the closed loop
    carries such differences on; the test compares exactly only in the same environment)."""
    import sys

    import cv2
    import moderngl
    import scipy

    ctx = moderngl.create_standalone_context(backend="egl")
    try:
        gl = f"{ctx.info['GL_RENDERER']} / {ctx.info['GL_VERSION']}"
    finally:
        ctx.release()
    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
        "moderngl": moderngl.__version__,
        "gl": gl,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="the .npz to write")
    ap.add_argument("--repo", type=Path, default=Path.cwd(), help="tree with campaigns/")
    ap.add_argument("--commit", default=None, help="the reference commit (default: git's HEAD)")
    args = ap.parse_args()
    commit = args.commit or subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=args.repo, capture_output=True, text=True, check=False
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        texts = table_texts(run_window(args.repo.resolve(), Path(tmp) / "run"))
    arrays = {k: np.frombuffer(v.encode(), dtype=np.uint8) for k, v in texts.items()}
    arrays["_commit"] = np.frombuffer(commit.encode(), dtype=np.uint8)
    env = json.dumps(environment(), sort_keys=True)
    arrays["_environment"] = np.frombuffer(env.encode(), dtype=np.uint8)
    np.savez_compressed(args.out, **arrays)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes) from commit {commit or '?'}")


if __name__ == "__main__":
    main()
