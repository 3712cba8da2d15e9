"""What the results pages draw from a campaign's runs: each run's CoB error and its PSD read
back from the run's telemetry (the report's own reader and Welch estimate), overlaid for two
campaigns; the run's fly-by timeline (kicks, lock lost, reacquired, camera failures); and a
metric's history night by night against its threshold and baseline.

The error is |CoB − true nucleus centre| = hypot(α, β) [µrad], the quantity of the report's
Figure-12 panel pair; the PSD is the sum of the α and β Welch PSDs [µrad²/Hz], the quantity
``cob_error_psd_peak_urad2_hz`` takes the peak of (harness/metrics.py).

Assumptions and limitations: telemetry files over ``MAX_TELEMETRY_BYTES`` are not read for
the overlays (a long real-time run belongs to its own report); the timeline's mode changes
come from the telemetry's ``mode`` column (track / search / reacquire) and its events from
``events.jsonl`` (the first ``MAX_EVENTS`` lines).
"""

from __future__ import annotations

import io
import json
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.campaigns.store import RunView
from harness.metrics import table_arrays, welch_psd
from harness.orchestrator.telemetry import read_rows

__all__ = [
    "MAX_TELEMETRY_BYTES",
    "RunCurves",
    "TimelineMark",
    "history_png",
    "overlay_pngs",
    "run_curves",
    "run_span",
    "run_timeline",
]

MAX_TELEMETRY_BYTES = 50_000_000
MAX_EVENTS = 2000
_URAD = 1e6
# matplotlib (pyplot's state, the mathtext parser behind log-axis tick labels) is not
# thread-safe, and the service renders pages in worker threads: one figure at a time.
_MPL_LOCK = threading.Lock()
_MARKED = {"failed": "failure", "dust_hit": "failure", "recovered": "reacquired",
           "reacquired": "reacquired", "navigation_on": "reacquired"}


@dataclass(frozen=True, slots=True)
class RunCurves:
    """One run's CoB error against time and its PSD."""

    run_index: int
    label: str
    t_s: NDArray[np.float64]  # [s] from closest approach
    err_urad: NDArray[np.float64]  # [µrad], NaN where no CoB
    f_hz: NDArray[np.float64]  # [Hz]
    psd_urad2_hz: NDArray[np.float64]  # [µrad²/Hz], α + β


@dataclass(frozen=True, slots=True)
class TimelineMark:
    """Something that happened in a run's fly-by, at ``t_s`` from closest approach."""

    t_s: float
    kind: str  # "kick" | "failure" | "lock_lost" | "reacquired" | "event"
    text: str


def _run_dir(run: RunView) -> Path:
    return Path(run.out_dir)


def _scenario(run: RunView) -> dict[str, Any]:
    path = _run_dir(run) / "scenario.json"
    try:
        data = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _telemetry(run: RunView) -> dict[str, NDArray[Any]] | None:
    path = Path(run.artifacts.get("telemetry", _run_dir(run) / "telemetry.csv"))
    try:
        if not path.is_file() or path.stat().st_size > MAX_TELEMETRY_BYTES:
            return None
        cols = read_rows(path)
    except OSError:
        return None
    tel = table_arrays(cols) if cols else {}
    return tel if tel and "t_s" in tel and tel["t_s"].size else None


def run_curves(run: RunView) -> RunCurves | None:
    """The run's error and PSD curves, or None if it left no readable telemetry."""
    tel = _telemetry(run)
    if tel is None or "cob_alpha_rad" not in tel:
        return None
    if "cam_fired" in tel:  # loop ticks without an exposure carry no CoB
        fired = tel["cam_fired"] > 0.5
        tel = {k: v[fired] for k, v in tel.items()}
    rate = float(_scenario(run).get("time", {}).get("camera_rate_hz", 10.0))
    err = np.hypot(tel["cob_alpha_rad"], tel["cob_beta_rad"]) * _URAD
    f, pa, pb = welch_psd(tel, rate)
    return RunCurves(run.run_index, run.label, tel["t_s"], err, f, pa + pb)


def run_span(run: RunView) -> tuple[float, float] | None:
    """The run's simulated time span [s from closest approach], from its scenario."""
    t = _scenario(run).get("time", {})
    try:
        return float(t["t_start_s"]), float(t["t_end_s"])
    except (KeyError, TypeError, ValueError):
        return None


def run_timeline(run: RunView) -> list[TimelineMark]:
    """Kicks (from the scenario), mode changes (telemetry) and camera events, in time order."""
    marks = [
        TimelineMark(float(k["t_s"]), "kick", f"dust kick ΔL = {k.get('dL_Nms')} N m s")
        for k in _scenario(run).get("dust", {}).get("kicks", [])
        if isinstance(k, dict) and "t_s" in k
    ]
    tel = _telemetry(run)
    if tel is not None and "mode" in tel:
        previous = "track"
        for t, mode in zip(tel["t_s"], tel["mode"], strict=True):
            mode = str(mode)
            if mode != previous:
                if mode == "track":
                    marks.append(TimelineMark(float(t), "reacquired", f"{previous} → track"))
                elif previous == "track":
                    marks.append(TimelineMark(float(t), "lock_lost", f"track → {mode}"))
                previous = mode
    path = _run_dir(run) / "events.jsonl"
    if path.is_file():
        with open(path) as fh:
            for i, line in enumerate(fh):
                if i >= MAX_EVENTS:
                    break
                try:
                    ev = json.loads(line)
                    t = float(ev["t_s"])
                except (ValueError, KeyError, TypeError):
                    break  # the line being written when the run died
                name = str(ev.get("event", ""))
                text = f"{name} {ev.get('camera', '')}".strip()
                marks.append(TimelineMark(t, _MARKED.get(name, "event"), text))
    return sorted(marks, key=lambda m: m.t_s)


def _plt():  # noqa: ANN202 - matplotlib's pyplot module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    _plt().close(fig)
    return buf.getvalue()


def overlay_pngs(
    sets: Sequence[tuple[str, Sequence[RunCurves]]],
) -> dict[str, bytes]:
    """``errors`` and ``psd`` PNGs: every run of every campaign, one colour per campaign."""
    with _MPL_LOCK:
        return _overlay_pngs(sets)


def _overlay_pngs(sets: Sequence[tuple[str, Sequence[RunCurves]]]) -> dict[str, bytes]:
    plt = _plt()
    out: dict[str, bytes] = {}
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for i, (name, curves) in enumerate(sets):
        for j, c in enumerate(curves):
            ax.semilogy(c.t_s, c.err_urad, ".-", ms=3, lw=0.7, color=f"C{i}", alpha=0.7,
                        label=name if j == 0 else None)
    ax.set_xlabel("time from closest approach [s]")
    ax.set_ylabel("|CoB error| [µrad]")
    ax.set_title("CoB angular error against the true nucleus centre (every run)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    out["errors"] = _png(fig)
    fig, ax = plt.subplots(figsize=(8, 3.6))
    drawn = False
    for i, (name, curves) in enumerate(sets):
        for j, c in enumerate(curves):
            if c.f_hz.size > 1:
                ax.loglog(c.f_hz[1:], c.psd_urad2_hz[1:], color=f"C{i}", lw=0.9, alpha=0.7,
                          label=name if j == 0 else None)
                drawn = True
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD α+β [µrad²/Hz]")
    ax.set_title("CoB error power spectral density (Welch, every run)")
    ax.grid(alpha=0.3, which="both")
    if drawn:
        ax.legend(fontsize=8)
    out["psd"] = _png(fig)
    return out


def history_png(
    nights: Sequence[str],
    stats: Sequence[dict[str, Any]],
    metric: str,
    unit: str,
    check: Sequence[dict[str, Any] | None] | None = None,
) -> bytes:
    """One metric night by night: mean ± run-to-run σ, and where a threshold exists its
    statistic (pass green, fail red), the bound (dashed) and the baseline (dotted)."""
    with _MPL_LOCK:
        return _history_png(nights, stats, metric, unit, check)


def _history_png(
    nights: Sequence[str],
    stats: Sequence[dict[str, Any]],
    metric: str,
    unit: str,
    check: Sequence[dict[str, Any] | None] | None,
) -> bytes:
    plt = _plt()
    x = np.arange(len(nights))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    mean = np.array([s.get("mean") if s.get("mean") is not None else math.nan for s in stats])
    std = np.array([s.get("std") if s.get("std") is not None else 0.0 for s in stats])
    ax.errorbar(x, mean, yerr=std, marker="o", ms=4, capsize=3, color="C0",
                label="mean ± σ over runs")
    checks = list(check or [None] * len(nights))
    with_check = [(i, c) for i, c in enumerate(checks) if c is not None]
    if with_check:
        stat = with_check[-1][1]["stat"]
        for i, c in with_check:
            if c.get("value") is not None:
                ax.plot(i, c["value"], "D", ms=7, mfc="none", mew=1.5,
                        color="#1a7f37" if c["passed"] else "#c62828")
        ax.plot([], [], "D", mfc="none", color="0.3", label=f"{stat} (pass green / fail red)")
        bounds = [c["bound"] for _, c in with_check]
        ax.step([i for i, _ in with_check], bounds, where="mid", ls="--", color="#c62828",
                label=f"threshold {'≤' if with_check[-1][1]['direction'] == 'le' else '≥'}")
        base = [(i, c["baseline"]) for i, c in with_check if c.get("baseline") is not None]
        if base:
            ax.plot([i for i, _ in base], [b for _, b in base], ":", color="#1a7f37", lw=2,
                    label="baseline")
    ax.set_xticks(x, nights, rotation=30, ha="right", fontsize=7)
    ax.set_ylabel(f"{metric} [{unit}]" if unit else metric)
    ax.set_title(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _png(fig)
