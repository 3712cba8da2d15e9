"""Entry points: run a scenario file into a run folder; run one campaign RunSpec.

``run_scenario`` is what ``comet-hil run`` and ``comet-hil demo`` call;
``run_spec`` is the campaign engine's default run function (harness.campaigns.runner).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from harness.campaigns.runner import RunResult, RunSpec
from harness.orchestrator.loop import Orchestrator, RunSummary
from harness.report import write_report
from harness.scenario import load_scenario

__all__ = ["run_scenario", "run_spec"]


def run_scenario(
    path: str | Path,
    out_dir: str | Path,
    overrides: dict[str, Any] | None = None,
    seed: int | None = None,
    progress: bool = False,
) -> tuple[RunSummary, Path]:
    """Run a scenario (with dotted-key overrides and a seed) and write its report."""
    ov = dict(overrides or {})
    if seed is not None:
        ov["seed"] = int(seed)
    scenario = load_scenario(path, ov)
    summary = Orchestrator(scenario, Path(out_dir), progress=progress).run()
    return summary, write_report(Path(out_dir))


def run_spec(spec: RunSpec) -> RunResult:
    """One campaign run: the spec's scenario, overrides and seed into ``spec.out_dir``."""
    try:
        summary, report = run_scenario(spec.scenario_path, spec.out_dir, spec.overrides, spec.seed)
    except (ValueError, OSError) as err:
        return RunResult(
            status="failed", metrics={}, artifacts={}, error=f"{type(err).__name__}: {err}"
        )
    metrics = json.loads((Path(spec.out_dir) / "metrics.json").read_text())
    clean = {
        k: float(v) for k, v in metrics.items() if isinstance(v, int | float) and math.isfinite(v)
    }
    artifacts = {p.stem: str(p) for p in Path(spec.out_dir).glob("fig_*.png")}
    artifacts["report"] = str(report)
    artifacts["telemetry"] = str(Path(spec.out_dir) / "telemetry.csv")
    if not summary.complete:
        return RunResult(
            status="failed", metrics=clean, artifacts=artifacts, error=summary.error or "incomplete"
        )
    return RunResult(status="succeeded", metrics=clean, artifacts=artifacts, error=None)
