"""Reacquisition campaigns: each kicked run paired with its control run (same seed, no kick).

``runner: harness.campaigns.reacquisition:run_kick_pair`` in a campaign YAML makes every run
also run (once per seed and per set of non-kick overrides, shared by all the kicks that need
it) the same scenario without ``dust.kicks``, and adds the kick's response against it
(:func:`harness.metrics.kick_response`) to the run's metrics: ``lock_lost_s``,
``reacquisition_time_s``, ``peak_boresight_error_deg``, ``peak_pointing_offset_deg``,
``reacquired``, and the kick's size (``kick_dL_Nms``, ``kick_rate_deg_s`` = |I⁻¹ΔL|).

The response's thresholds belong to the method (like the control run), not to a scenario:
within :data:`WITHIN_DEG` of the control's attitude for :data:`HOLD_S`, reacquired within
:data:`LIMIT_S` of the kick. The control's own worst boresight error near closest approach
(``control_boresight_error_close_deg``) is reported with each run, so a campaign threshold can
fail a loop whose undisturbed tracking is already off.

Control runs live in ``<campaign folder>/controls/<key>/``, where the key hashes the
scenario path, the non-kick overrides and the seed; a file lock (``fcntl.flock``) makes the
first worker that needs one run it and the others wait for it and read it.

The campaign summary (:func:`write_summary`, ``scripts/reacquisition_summary.py``): success
rate, reacquisition time, lock lost and peak error per kick axis, size and time, over seeds,
as JSON, a Markdown table and a plot against the kick's angular impulse with the impulses of
dust grains (1–200 mg at 70 km/s on the shield's lever arm) marked on its axis.

Assumptions and limitations: one scripted kick per run (the first, ``dust.kicks[0]``); the
control shares the kicked run's random streams up to the kick (same seed, same scenario),
so before the kick the two runs are identical and after it they differ by the kick and by
the noise of frames that now look different; POSIX file locks (Linux, macOS).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gnc.dynamics import SpacecraftParams
from harness.campaigns.runner import RunResult, RunSpec
from harness.metrics import kick_response, table_arrays
from harness.orchestrator.components import AGILE
from harness.orchestrator.run import run_scenario, run_spec
from harness.orchestrator.telemetry import read_rows
from harness.report import write_report

__all__ = [
    "HOLD_S",
    "LIMIT_S",
    "WITHIN_DEG",
    "collect",
    "control_overrides",
    "grain_impulse_Nms",
    "markdown_table",
    "plot_summary",
    "run_kick_pair",
    "summarise",
    "write_summary",
]

WITHIN_DEG = 0.05  # [deg] "on the control's pointing": the undisturbed tracking error's size
HOLD_S = 1.0  # [s] … held for this long
LIMIT_S = 30.0  # [s] a reacquisition later than this is a failure


def control_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """The overrides of the control run: the kicked run's, without any kick."""
    kept = {k: v for k, v in overrides.items() if not k.startswith("dust.kicks")}
    kept["dust.kicks"] = []
    return kept


def grain_impulse_Nms(
    mass_kg: float, v_rel_km_s: float, lever_arm_m: float, beta: float = 1.0
) -> float:
    """Angular impulse |ΔL| = β m v ℓ [N m s] of a grain hitting ``lever_arm_m`` from the
    centre of mass perpendicular to its momentum (the largest a hit at that arm can give;
    DESIGN.md §7: ΔL = r × (β m v_rel)).

    >>> round(grain_impulse_Nms(10e-6, 70.0, 1.0), 3)  # 10 mg at 70 km/s, 1 m arm
    0.7
    """
    return beta * mass_kg * v_rel_km_s * 1e3 * lever_arm_m


def _key(spec: RunSpec, overrides: dict[str, Any]) -> str:
    text = json.dumps(
        {"scenario": str(Path(spec.scenario_path).resolve()), "overrides": overrides,
         "seed": spec.seed},
        sort_keys=True, default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _complete(folder: Path) -> bool:
    status = folder / "status.json"
    return status.exists() and json.loads(status.read_text()).get("state") == "complete"


def _control(spec: RunSpec) -> Path:
    """The control run's folder, run now unless another worker ran it already."""
    overrides = control_overrides(spec.overrides)
    folder = Path(spec.out_dir).parent / "controls" / _key(spec, overrides)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f"{folder.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not _complete(folder):
                run_scenario(spec.scenario_path, folder, overrides, spec.seed)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    if not _complete(folder):
        raise RuntimeError(f"the control run in {folder} did not complete (see its status.json)")
    return folder


def _kick(out_dir: Path) -> tuple[float, np.ndarray]:
    scenario = json.loads((out_dir / "scenario.json").read_text())
    kicks = scenario.get("dust", {}).get("kicks", [])
    if not kicks or kicks[0].get("dL_Nms") is None:
        raise ValueError(
            f"a reacquisition run expects dust.kicks[0] with dL_Nms; {out_dir}/scenario.json "
            f"has {kicks!r}"
        )
    return float(kicks[0]["t_s"]), np.asarray(kicks[0]["dL_Nms"], dtype=np.float64)


def run_kick_pair(spec: RunSpec) -> RunResult:
    """Campaign run function: the kicked run, its control, and the kick's response."""
    result = run_spec(spec)
    if result.status != "succeeded":
        return result
    try:
        control = _control(spec)
        out = Path(spec.out_dir)
        t_kick, dL = _kick(out)
        kicked_tel = table_arrays(read_rows(out / "telemetry.csv"))
        control_tel = table_arrays(read_rows(control / "telemetry.csv"))
        response = kick_response(
            kicked_tel, control_tel, t_kick, math.radians(WITHIN_DEG), HOLD_S, LIMIT_S
        )
    except (ValueError, OSError, RuntimeError) as err:
        return RunResult("failed", result.metrics, result.artifacts, f"{type(err).__name__}: {err}")
    scenario = json.loads((out / "scenario.json").read_text())
    params = AGILE if scenario.get("gnc", {}).get("spacecraft") == "agile" else SpacecraftParams()
    rate = np.linalg.solve(params.inertia, dL)
    paired = {
        **response.as_metrics(),
        "kick_dL_Nms": float(np.linalg.norm(dL)),
        "kick_rate_deg_s": math.degrees(float(np.linalg.norm(rate))),
        "kick_t_s": t_kick,
        "control_boresight_error_close_deg": float(
            json.loads((control / "metrics.json").read_text())["boresight_error_close_deg"]
        ),
    }
    (out / "reacquisition.json").write_text(
        json.dumps({**paired, "control_run": str(control)}, indent=2)
    )
    write_report(out)  # again: with the response to the kick
    metrics = {**result.metrics, **{k: v for k, v in paired.items() if math.isfinite(v)}}
    artifacts = {**result.artifacts, "control_telemetry": str(control / "telemetry.csv")}
    return RunResult("succeeded", metrics, artifacts, None)


# ---------------------------------------------------------------- campaign summary
GRAIN_MASSES_MG = (1.0, 10.0, 50.0, 100.0, 200.0)  # marked on the kick axis of the summary plot


def collect(campaign_dir: str | Path) -> list[dict[str, Any]]:
    """Every paired run's response (``run_*/reacquisition.json``) with its kick's axis."""
    rows = []
    for f in sorted(Path(campaign_dir).glob("run_*/reacquisition.json")):
        r = json.loads(f.read_text())
        _, dL = _kick(f.parent)
        r["axis"] = "xyz"[int(np.argmax(np.abs(dL)))]
        r["seed"] = json.loads((f.parent / "scenario.json").read_text()).get("seed")
        rows.append(r)
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (axis, kick size, kick time), over seeds: success rate (reacquired within the
    limit), mean reacquisition time of the runs that re-locked at all (also those beyond the
    limit: the table shows how late), mean lock lost, worst peak boresight error."""
    groups: dict[tuple[str, float, float], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["axis"], r["kick_dL_Nms"], r["kick_t_s"]), []).append(r)
    out = []
    for (axis, size, t), rs in sorted(groups.items()):
        times = [r["reacquisition_time_s"] for r in rs if math.isfinite(r["reacquisition_time_s"])]
        out.append({
            "axis": axis, "kick_dL_Nms": size, "kick_t_s": t, "runs": len(rs),
            "kick_rate_deg_s": rs[0]["kick_rate_deg_s"],
            "success_rate": float(np.mean([r["reacquired"] for r in rs])),
            "reacquisition_time_s": float(np.mean(times)) if times else math.nan,
            "lock_lost_s": float(np.mean([r["lock_lost_s"] for r in rs])),
            "peak_boresight_error_deg": float(max(r["peak_boresight_error_deg"] for r in rs)),
        })
    return out


def markdown_table(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (the README's)."""
    head = ("| axis | ΔL [N m s] | Δω [°/s] | kick t [s] | lock lost [s] | reacquisition [s] "
            "| peak error [°] | success |\n|---|---|---|---|---|---|---|---|\n")
    return head + "".join(
        f"| {s['axis']} | {s['kick_dL_Nms']:g} | {s['kick_rate_deg_s']:.3f} | {s['kick_t_s']:+g} "
        f"| {s['lock_lost_s']:.1f} | "
        + (f"{s['reacquisition_time_s']:.1f}" if math.isfinite(s["reacquisition_time_s"])
           else "never")
        + " "
        f"| {s['peak_boresight_error_deg']:.2f} | {s['success_rate']:.0%} |\n"
        for s in summary
    )


def plot_summary(
    summary: list[dict[str, Any]], path: str | Path, v_rel_km_s: float = 70.0,
    lever_arm_m: float = 0.77,
) -> Path:
    """Success rate and reacquisition time against the kick's angular impulse, one line per
    (axis, kick time), with the impulse of 1–200 mg grains at ``v_rel_km_s`` on a
    ``lever_arm_m`` arm (β = 1) marked on the axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_s) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    keys = sorted({(s["axis"], s["kick_t_s"]) for s in summary})
    for axis, t in keys:
        ss = [s for s in summary if s["axis"] == axis and s["kick_t_s"] == t]
        x = [s["kick_dL_Nms"] for s in ss]
        style = "-o" if axis == "y" else "--s"
        label = f"about {axis}_B, kick at {t:+g} s"
        ax_t.plot(x, [s["reacquisition_time_s"] for s in ss], style, label=label)
        ax_s.plot(x, [s["success_rate"] for s in ss], style, label=label)
    for m_mg in GRAIN_MASSES_MG:
        dl = grain_impulse_Nms(m_mg * 1e-6, v_rel_km_s, lever_arm_m)
        for ax in (ax_t, ax_s):
            ax.axvline(dl, color="0.7", lw=0.8, zorder=0)
        ax_t.annotate(f"{m_mg:g} mg", (dl, 1.0), xycoords=("data", "axes fraction"),
                      rotation=90, va="top", ha="right", fontsize=8, color="0.4")
    ax_t.axhline(LIMIT_S, color="r", ls=":", lw=1.0, label=f"limit {LIMIT_S:g} s")
    ax_t.set_xscale("log")
    ax_t.set_ylabel("reacquisition time [s]\n(kick → locked, within 0.05° of control)")
    ax_s.set_ylabel("success rate")
    ax_s.set_ylim(-0.05, 1.05)
    ax_s.set_xlabel(f"kick angular impulse |ΔL| [N m s]  (grey: grains at {v_rel_km_s:g} km/s, "
                    f"{lever_arm_m:g} m arm)")
    ax_t.legend(fontsize=7, ncol=2)
    ax_t.grid(alpha=0.3, which="both")
    ax_s.grid(alpha=0.3, which="both")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def write_summary(campaign_dir: str | Path, out_dir: str | Path | None = None) -> Path:
    """``reacquisition_summary.{json,md,png}`` of a campaign folder; returns the JSON's path."""
    out = Path(out_dir or campaign_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(collect(campaign_dir))
    if not summary:
        raise ValueError(f"no run_*/reacquisition.json under {campaign_dir}")
    (out / "reacquisition_summary.md").write_text(markdown_table(summary))
    plot_summary(summary, out / "reacquisition_summary.png")
    path = out / "reacquisition_summary.json"
    path.write_text(json.dumps(summary, indent=2))
    return path
