"""A short scenario on the close-approach scene (campaigns/scenes/close.yaml) for the tests
that run the orchestrator for a few ticks: seed 7, 64² GL frames, an in-process DPU."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from harness.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"


def close_scenario(tmp: Path, t_end_s: float, **extra: Any) -> Any:
    """The scenario from t = −20 s to ``t_end_s`` at 10 Hz; ``extra`` adds or replaces
    top-level sections (written to ``tmp/scenario.yaml``'s folder as its source)."""
    data = {
        "scene": str(SCENE),
        "seed": 7,
        "time": {"t_start_s": -20.0, "t_end_s": t_end_s, "camera_rate_hz": 10.0},
        "render": {"backend": "gl", "size_px": 64},
        "dpu": {"link": "inprocess"},
        **extra,
    }
    return scenario_from_dict(data, str(tmp / "scenario.yaml"))
