"""The run report: figures (PNG) and one HTML page per run folder, complete or not.

Figures follow the seed paper's: the CoB and brightest-pixel angular errors α/β against
the true nucleus centre through the fly-by (its Figure 12), their PSD (Welch), the shutter
response, the ROI strip stitched along the fly-by with the centroid marked and scaled by
flux (its Figure 11), the pointing error with modes, kicks and impacts, and the navigation
errors with their 3σ bounds. A run whose ``status.json`` is not ``complete`` (killed,
crashed, or still running) gets a report of what it has, marked INCOMPLETE at the top.

A run with several cameras starts with a summary: each camera's CoB error (and how often it
stays inside the nucleus's angular radius), the error of the LOS it gave the filter, its DPU's
attitude error (median and 90th percentile: a rare false star identification swamps an RMS),
beside the fused estimate's LOS and attitude errors, and the figure of them; then a table per
camera (role, rate, field, frames, CoB and LOS errors, DPU attitude error, gating counts) and
the events — each camera failure (scripted or a dust hit on its aperture), the pointing
hand-over, the camera that carried navigation on and each reacquisition — marked in red in a
table and on that figure.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from harness.metrics import (
    RunMetrics,
    camera_metrics,
    compute_metrics,
    table_arrays,
    welch_psd,
)
from harness.orchestrator.telemetry import read_rows

__all__ = ["write_report"]


def _plt():  # noqa: ANN202 - matplotlib's pyplot module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig_errors(tel: dict[str, Any], path: Path) -> None:
    plt = _plt()
    t = tel["t_s"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for ax, key, name in ((axes[0], "alpha", "α (camera x)"), (axes[1], "beta", "β (camera y)")):
        ax.plot(
            t,
            tel[f"bright_{key}_rad"] * 1e6,
            ".",
            ms=2,
            color="0.6",
            label="brightest rendered pixel",
        )
        ax.plot(
            t, tel[f"cob_{key}_rad"] * 1e6, ".", ms=2, color="C0", label="DPU centre of brightness"
        )
        ax.set_ylabel(f"{name} [µrad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("time from closest approach [s]")
    fig.suptitle("Angular error against the true nucleus centre")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_psd(tel: dict[str, Any], rate_hz: float, path: Path) -> bool:
    f, pa, pb = welch_psd(tel, rate_hz)
    if f.size < 2:
        return False
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.loglog(f[1:], pa[1:], label="α")
    ax.loglog(f[1:], pb[1:], label="β")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD [µrad²/Hz]")
    ax.set_title("CoB error power spectral density (Welch)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _fig_shutter(tel: dict[str, Any], path: Path) -> None:
    plt = _plt()
    t = tel["t_s"]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.semilogy(t, tel["exposure_s"] * 1e3, color="C1", label="exposure")
    ax.set_ylabel("exposure [ms]")
    ax.set_xlabel("time from closest approach [s]")
    ax2 = ax.twinx()
    ax2.plot(t, tel["range_km"], color="0.5", lw=0.8)
    ax2.set_ylabel("range [km]", color="0.5")
    ax.set_title("Automatic shutter response through the fly-by")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_pointing(tel: dict[str, Any], kicks: list[float], path: Path) -> None:
    plt = _plt()
    t = tel["t_s"]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.semilogy(
        t,
        np.degrees(np.maximum(tel["boresight_error_rad"], 1e-9)),
        color="C2",
        label="boresight error",
    )
    modes = tel["mode"]
    for m, colour in (("search", "C3"), ("reacquire", "C4"), ("handover", "C1")):
        sel = modes == m
        if sel.any():
            ax.plot(
                t[sel],
                np.degrees(np.maximum(tel["boresight_error_rad"][sel], 1e-9)),
                ".",
                ms=3,
                color=colour,
                label=m,
            )
    for tk in kicks:
        ax.axvline(tk, color="k", ls="--", lw=0.8)
    imp = tel["impacts"] > 0
    if imp.any():
        ax.plot(
            t[imp],
            np.full(imp.sum(), ax.get_ylim()[0] * 1.5),
            "|",
            color="C5",
            label="dust impacts",
        )
    ax.set_ylabel("[deg]")
    ax.set_xlabel("time from closest approach [s]")
    ax.set_title("Pointing: boresight to true nucleus (kicks dashed)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_nav(tel: dict[str, Any], path: Path) -> None:
    plt = _plt()
    t = tel["t_s"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
    for ax, c in zip(axes, "xyz", strict=True):
        s3 = 3 * tel[f"nav_sigma_N_{c}_km"]
        ax.fill_between(t, -s3, s3, color="C0", alpha=0.2, label="±3σ")
        ax.plot(t, tel[f"nav_err_N_{c}_km"], color="C0", lw=1, label="error")
        ax.set_ylabel(f"{c} [km]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Navigation filter: relative position error and 3σ bounds")
    axes[-1].set_xlabel("time from closest approach [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_nees(tel: dict[str, Any], path: Path) -> bool:
    """NEES of the [r, v] estimate with its two-sided 95 % χ²(6) band, and each position
    axis's error/σ with ±3 (navigation consistency, gnc issue #21)."""
    if "nav_nees" not in tel:
        return False
    from scipy.stats import chi2

    plt = _plt()
    t = tel["t_s"]
    lo, hi = chi2.ppf([0.025, 0.975], 6)
    q = np.asarray(tel["nav_nees"], dtype=np.float64)
    inside = float(np.mean((q > lo) & (q < hi)))
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a0.fill_between(t, lo, hi, color="C2", alpha=0.2, label="95 % χ²(6) band")
    a0.semilogy(t, np.maximum(q, 1e-3), color="C0", lw=1, label=f"NEES ({inside:.0%} inside)")
    a0.set_ylabel("NEES [r, v]")
    a0.legend(fontsize=8)
    a0.grid(alpha=0.3)
    a0.set_title("Navigation consistency: NEES and error/σ per axis")
    for i, c in enumerate("xyz"):
        a1.plot(t, tel[f"nav_err_N_{c}_km"] / tel[f"nav_sigma_N_{c}_km"], color=f"C{i}", lw=1,
                label=c)
    for y in (-3, 3):
        a1.axhline(y, color="k", lw=0.8, ls="--")
    a1.set_ylabel("error / σ")
    a1.set_xlabel("time from closest approach [s]")
    a1.legend(fontsize=8, ncol=3)
    a1.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _fig_roi_strip(run: Path, path: Path, max_tiles: int = 24) -> bool:
    files = sorted((run / "rois").glob("roi_*.npz"))
    if not files:
        return False
    step = max(1, math.ceil(len(files) / max_tiles))
    files = files[::step]
    plt = _plt()
    fig, axes = plt.subplots(1, len(files), figsize=(1.2 * len(files), 1.6), squeeze=False)
    for ax, f in zip(axes[0], files, strict=True):
        d = np.load(f)
        crop = d["crop"]
        peak = float(crop.max())
        img = np.log10(np.clip(crop, peak * 1e-4, None)) if peak > 0 else crop
        ax.imshow(img, cmap="gray")
        ox, oy = d["origin"]
        tx, ty = d["truth"]
        ax.plot(tx - ox, ty - oy, "+", color="lime", ms=6)
        cx, cy = d["cob"]
        if np.isfinite(cx):
            ax.plot(
                cx - ox,
                cy - oy,
                "o",
                mfc="none",
                color="red",
                ms=4 + 2 * math.log10(max(peak, 1e-12) / 1e-12) / 4,
            )
        ax.set_title(f.stem.split("_")[1].lstrip("0") or "0", fontsize=6)
        ax.axis("off")
    fig.suptitle("ROI strip: displayed frames around the nucleus (+ truth, ○ CoB)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _read_events(run: Path) -> list[dict[str, Any]]:
    path = run / "events.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break  # the line being written when the run died
    return out


def _fig_cameras(
    tel: dict[str, Any],
    cams: dict[str, dict[str, Any]],
    roles: dict[str, str],
    events: list[dict[str, Any]],
    path: Path,
) -> None:
    """Top: each navigation camera's LOS error and the fused estimate's; bottom (when a star
    tracker solved): each star tracker's DPU attitude error and the attitude estimate's."""
    plt = _plt()
    trackers = {n: c for n, c in cams.items() if roles.get(n) == "star_tracker"
                and np.isfinite(c["dpu_att_err_rad"]).any()}
    att_est = tel.get("att_err_rad")
    two = bool(trackers) or (att_est is not None and np.isfinite(att_est).any())
    fig, axes = plt.subplots(2 if two else 1, 1, figsize=(9, 6.5 if two else 4), sharex=True,
                             squeeze=False)
    ax = axes[0, 0]
    for i, (name, c) in enumerate(cams.items()):
        los = c["los_err_rad"]
        if np.isfinite(los).any():
            ax.semilogy(c["t_s"], np.maximum(los, 1e-9) * 1e6, ".", ms=3, color=f"C{i}",
                        label=f"{name} LOS measurement")
    ax.semilogy(tel["t_s"], np.maximum(tel["los_err_rad"], 1e-9) * 1e6, color="k", lw=1.2,
                label="fused estimate")
    for a in axes[:, 0]:
        for e in events:
            if e["event"] in ("failed", "dust_hit"):
                a.axvline(e["t_s"], color="red", lw=1.0)
            elif e["event"] in ("reacquired", "navigation_on", "guide_switch"):
                a.axvline(e["t_s"], color="green", lw=0.8, ls="--")
    for e in events:
        if e["event"] in ("failed", "dust_hit"):
            ax.text(e["t_s"], ax.get_ylim()[1], f" {e['camera']} failed", color="red",
                    fontsize=7, va="top", rotation=90)
        elif e["event"] in ("reacquired", "navigation_on", "guide_switch"):
            ax.text(e["t_s"], ax.get_ylim()[0], f" {e['event']}: {e['camera']}", color="green",
                    fontsize=7, va="bottom", rotation=90)
    ax.set_ylabel("LOS error [µrad]")
    ax.set_title("Each camera's nucleus LOS and the fused estimate against the truth")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    if two:
        ax2 = axes[1, 0]
        names = list(cams)
        for name, c in trackers.items():
            att = np.degrees(c["dpu_att_err_rad"]) * 3600.0
            ax2.semilogy(c["t_s"], np.maximum(att, 1e-3), ".", ms=4, zorder=3,
                         color=f"C{names.index(name)}", label=f"{name} DPU attitude")
        if att_est is not None and np.isfinite(att_est).any():
            ax2.semilogy(tel["t_s"], np.maximum(np.degrees(att_est) * 3600.0, 1e-3), color="k",
                         lw=0.8, label="attitude estimate")
        ax2.set_ylabel("attitude error [″]")
        ax2.grid(alpha=0.3, which="both")
        ax2.legend(fontsize=7)
    axes[-1, 0].set_xlabel("time from closest approach [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _nucleus_radius_km(scenario: dict[str, Any]) -> float | None:
    """The run's nucleus equal-volume radius [km], from its resolved scenario (None: unknown)."""
    from harness.orchestrator.components import scene_for_scenario
    from harness.scenario import scenario_from_dict
    from renderer.config_yaml import ConfigError
    from renderer.nucleus import equivalent_radius_km

    if not scenario:
        return None
    try:
        return equivalent_radius_km(scene_for_scenario(scenario_from_dict(scenario)).comet.nucleus)
    except (ConfigError, OSError, ValueError):  # scene moved or edited since the run
        return None


def _angle_arcsec(x: float) -> str:
    """An attitude error: arcseconds, or degrees once it is a false solution's tens of degrees."""
    if not math.isfinite(x):
        return "–"
    return f"{x:.3g}″" if x < 3600.0 else f"{x / 3600.0:.3g}°"


def _summary_html(info: dict[str, Any], values: dict[str, float],
                  nucleus_radius_km: float | None, figure: str | None) -> str:
    """The top of a multi-camera report: each camera's errors beside the fused estimate's."""
    def f(key: str, fmt: str = ".4g") -> str:
        x = values.get(key, math.nan)
        return "–" if not math.isfinite(x) else format(x, fmt)

    head = "".join(f"<th>{h}</th>" for h in (
        "", "role", "rate, field, px", "frames", "CoB error RMS / max [µrad]",
        "CoB inside the nucleus", "LOS error RMS: run / near CA [µrad]",
        "DPU attitude error median / p90 (solutions, used by the filter)"))
    rows = []
    best: tuple[float, str] | None = None
    for c in info.get("cameras", []):
        n = c["name"]
        inside = values.get(f"{n}.cob_inside_nucleus_fraction", math.nan)
        los = values.get(f"{n}.los_error_rms_urad", math.nan)
        if c["role"] != "star_tracker" and math.isfinite(los) and (best is None or los < best[0]):
            best = (los, n)
        cells = [
            f"<b>{html.escape(n)}</b>", html.escape(c["role"]),
            f"{c['rate_hz']:g} Hz, {c['fov_deg']:.3g}°, {c['size_px']}²", f"{c['frames']}",
            f"{f(n + '.cob_error_rms_urad')} / {f(n + '.cob_error_max_urad')}",
            "–" if not math.isfinite(inside) else f"{100 * inside:.1f} % of frames",
            f"{f(n + '.los_error_rms_urad')} / {f(n + '.los_error_close_urad')}",
            f"{_angle_arcsec(values.get(n + '.dpu_attitude_error_median_arcsec', math.nan))} / "
            f"{_angle_arcsec(values.get(n + '.dpu_attitude_error_p90_arcsec', math.nan))} "
            f"({f(n + '.dpu_attitude_solutions', '.0f')}, {c.get('attitude_updates', 0)})",
        ]
        rows.append("<tr>" + "".join(f"<td>{x}</td>" for x in cells) + "</tr>")
    fused = [
        "<b>fused estimate</b>", "filter", "", "", "", "",
        f"<b>{f('fused_los_error_rms_urad')} / {f('fused_los_error_close_urad')}</b>",
        "attitude estimate RMS "
        f"<b>{_angle_arcsec(values.get('attitude_error_rms_arcsec', math.nan))}</b>",
    ]
    rows.append("<tr style='background:#eef'>" + "".join(f"<td>{x}</td>" for x in fused)
                + "</tr>")
    notes = []
    fused_los = values.get("fused_los_error_rms_urad", math.nan)
    if best is not None and math.isfinite(fused_los):
        notes.append(f"Fused LOS error {fused_los:.4g} µrad RMS against {best[0]:.4g} µrad for "
                     f"the best single camera ({html.escape(best[1])}): "
                     f"{fused_los / best[0]:.2f}×.")
    if nucleus_radius_km is not None:
        notes.append(f"\"Inside the nucleus\": the CoB is closer to the true centre than the "
                     f"nucleus's angular radius R/range (R = {nucleus_radius_km:.3g} km, the "
                     f"equal-volume radius; the seed paper's criterion).")
    notes.append("A DPU attitude solution counts when the DPU reports one; the filter takes "
                 "the star trackers' and gates outliers, so a rare false star identification "
                 "shows in the p90 or the RMS below, not in the attitude estimate.")
    return (
        "<h2>Summary: each camera and the fused estimate</h2>"
        "<table border='1' cellpadding='3' style='border-collapse:collapse'>"
        f"<tr>{head}</tr>{''.join(rows)}</table>"
        + "".join(f"<p>{x}</p>" for x in notes)
        + (f"<img src='{figure}' style='max-width:100%'>" if figure else "")
    )


def _cameras_html(info: dict[str, Any], values: dict[str, float],
                  events: list[dict[str, Any]]) -> str:
    keys = ("frames", "frames_up", "cob_valid_fraction", "cob_error_rms_urad",
            "los_error_rms_urad", "dpu_attitude_error_rms_arcsec", "star_lock_fraction")
    head = "".join(f"<th>{html.escape(k)}</th>" for k in
                   ("camera", "role", "rate [Hz]", "FOV [°]", "px", "accepted", "rejected",
                    "no report", *keys))
    rows = []
    for c in info.get("cameras", []):
        n = c["name"]
        cells = [html.escape(n), html.escape(c["role"]), f"{c['rate_hz']:g}",
                 f"{c['fov_deg']:.3g}", str(c["size_px"]), str(c["accepted"]),
                 str(c["rejected"]), str(c["no_report"])]
        cells += [f"{values.get(f'{n}.{k}', math.nan):.4g}" for k in keys]
        rows.append("<tr>" + "".join(f"<td>{x}</td>" for x in cells) + "</tr>")
    ev_rows = "".join(
        f"<tr style='color:{'#c00' if e['event'] in ('failed', 'dust_hit') else '#060'}'>"
        f"<td>{e['t_s']:.3f}</td><td>{html.escape(e['event'])}</td>"
        f"<td>{html.escape(e['camera'])}</td><td>"
        + html.escape(", ".join(f"{k}={v}" for k, v in e.items()
                                if k not in ("t_s", "event", "camera")))
        + "</td></tr>"
        for e in events
    )
    return (
        "<h2>Camera details</h2>"
        "<table border='1' cellpadding='3' style='border-collapse:collapse'>"
        f"<tr>{head}</tr>{''.join(rows)}</table>"
        f"<p>Pointing camera at the end: {html.escape(str(info.get('guide_camera')))}.</p>"
        "<h2>Events: failures and reacquisitions</h2>"
        + ("<table border='1' cellpadding='3' style='border-collapse:collapse'>"
           "<tr><th>t [s]</th><th>event</th><th>camera</th><th>detail</th></tr>"
           f"{ev_rows}</table>" if events else "<p>No camera failed.</p>")
    )


_MODE_EVENTS = ("lock_lost", "handover", "search", "search_again", "reacquiring", "relocked")


def _reacquisition_html(run: Path, events: list[dict[str, Any]], have_event_table: bool) -> str:
    """The pointing mode's lock-loss and reacquisition events and, for a run paired with a
    control run (``reacquisition.json``, harness/campaigns/reacquisition.py), the kick's
    response to it."""
    out = ""
    mode_events = [e for e in events if e["event"] in _MODE_EVENTS]
    if mode_events and not have_event_table:
        rows = "".join(
            f"<tr><td>{e['t_s']:.3f}</td><td>{html.escape(e['event'])}</td><td>"
            + html.escape(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                    for k, v in e.items() if k not in ("t_s", "event")))
            + "</td></tr>"
            for e in mode_events
        )
        out += ("<h2>Events: lock loss, search and reacquisition</h2>"
                "<table border='1' cellpadding='3' style='border-collapse:collapse'>"
                f"<tr><th>t [s]</th><th>event</th><th>detail</th></tr>{rows}</table>")
    paired = run / "reacquisition.json"
    if paired.exists():
        r = json.loads(paired.read_text())
        rows = "".join(
            f"<tr><td>{html.escape(k)}</td><td style='text-align:right'>"
            f"{v:.4g}</td></tr>" if isinstance(v, float) else
            f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
            for k, v in r.items()
        )
        out += ("<h2>Kick against the control run (same seed, no kick)</h2>"
                "<table border='1' cellpadding='3' style='border-collapse:collapse'>"
                f"{rows}</table>")
    return out


def _read_json(path: Path, default: dict[str, Any]) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.exists() else default


def _loop_figures(
    run: Path, tel: dict[str, Any], rate: float, kicks: list[float]
) -> list[tuple[str, str]]:
    """The loop table's figures, each (file name, caption)."""
    figs: list[tuple[str, str]] = []
    _fig_errors(tel, run / "fig_errors.png")
    figs.append(("fig_errors.png", "CoB and brightest-pixel angular errors (seed paper Fig. 12)"))
    if _fig_psd(tel, rate, run / "fig_psd.png"):
        figs.append(("fig_psd.png", "PSD of the CoB error"))
    _fig_shutter(tel, run / "fig_shutter.png")
    figs.append(("fig_shutter.png", "Shutter response"))
    if _fig_roi_strip(run, run / "fig_roi_strip.png"):
        figs.append(("fig_roi_strip.png", "ROI strip (seed paper Fig. 11)"))
    _fig_pointing(tel, kicks, run / "fig_pointing.png")
    figs.append(("fig_pointing.png", "Pointing and reacquisition"))
    _fig_nav(tel, run / "fig_nav.png")
    figs.append(("fig_nav.png", "Navigation errors with 3σ bounds"))
    if _fig_nees(tel, run / "fig_nees.png"):
        figs.append(("fig_nees.png", "Navigation consistency: NEES with its 95 % band"))
    return figs


def _cameras_section(
    run: Path, scenario: dict[str, Any], tel: dict[str, Any], metrics: RunMetrics,
    events: list[dict[str, Any]],
) -> tuple[str, dict[str, int]]:
    """Several cameras: their metrics (added to ``metrics``), summary and tables as HTML,
    and each camera's frame count."""
    info = json.loads((run / "cameras.json").read_text())
    r_nuc = _nucleus_radius_km(scenario)
    cam_frames = {c["name"]: int(c["frames"]) for c in info.get("cameras", [])}
    cams = {}
    for c in info.get("cameras", []):
        path = run / "cameras" / f"{c['name']}.csv"
        if path.exists():
            cols_c = read_rows(path)
            if cols_c:
                cams[c["name"]] = table_arrays(cols_c)
                metrics.values.update(camera_metrics(cams[c["name"]], c["name"], r_nuc))
    fig_cams = None
    if cams and "los_err_rad" in tel:
        roles = {c["name"]: c["role"] for c in info.get("cameras", [])}
        _fig_cameras(tel, cams, roles, events, run / "fig_cameras.png")
        fig_cams = "fig_cameras.png"  # shown in the summary at the top
    section = _summary_html(info, metrics.values, r_nuc, fig_cams) + _cameras_html(
        info, metrics.values, events
    )
    return section, cam_frames


def _target_metrics(run: Path, metrics: RunMetrics) -> None:
    """The target's visibility (``target.json``, harness.orchestrator.visibility) into
    ``metrics``: the navigation cameras' pooled fractions, and each camera's when several."""
    target = _read_json(run / "target.json", {})
    metrics.values.update(
        {k: float(v) for k, v in target.get("navigation", {}).items()}
    )
    cams = target.get("cameras", {})
    if len(cams) > 1:
        for name, c in cams.items():
            metrics.values.update({
                f"{name}.{k}": float(c[k])
                for k in ("target_in_field_fraction", "target_detectable_fraction",
                          "lock_on_target_fraction")
            })


def _target_banner(status: dict[str, Any], metrics: RunMetrics) -> str:
    """A warning at the top when the run warned that the target was never seen: its
    ``lock_fraction`` is then the DPU's lock state on something else, not a lock."""
    warnings = [str(w) for w in status.get("warnings", [])]
    if not warnings:
        return ""
    on = metrics.values.get("lock_on_target_fraction")
    lock = metrics.values.get("lock_fraction")
    lock_text = ""
    if lock is not None:
        lock_text = (
            f" The DPU reported lock on {lock:.0%} of the frames (lock_fraction), "
            f"on the comet on {on:.0%} (lock_on_target_fraction): that is not a lock "
            "on the target." if on is not None else ""
        )
    items = "".join(f"<li>{html.escape(w)}</li>" for w in warnings)
    return (
        "<div style='background:#fed;padding:8px;border:2px solid #c60'>"
        "<b>WARNING: NO LOCK ON THE TARGET</b><ul>" + items + "</ul>" + html.escape(lock_text)
        + "</div>"
    )


def _page(
    run: Path, scenario: dict[str, Any], status: dict[str, Any], metrics: RunMetrics,
    figs: list[tuple[str, str]], cameras_html: str, cam_frames: dict[str, int],
) -> str:
    complete = status.get("state") == "complete"
    frames_text = f"{status.get('frames', 0)} frames"
    if cam_frames:  # several cameras: the status counts loop ticks
        frames_text = f"{status.get('frames', 0)} loop ticks, camera frames " + ", ".join(
            f"{html.escape(n)} {k}" for n, k in cam_frames.items()
        )
    banner = (
        ""
        if complete
        else f"<p style='background:#fdd;padding:8px;border:1px solid #c00'><b>INCOMPLETE RUN</b> "
        f"(state: {html.escape(str(status.get('state')))}, {status.get('frames', 0)} frames"
        f"{'; ' + html.escape(str(status.get('error'))) if status.get('error') else ''}). "
        "The figures show the telemetry written up to the stop.</p>"
    )
    banner += _target_banner(status, metrics)
    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td style='text-align:right'>{v:.6g}</td></tr>"
        for k, v in metrics.values.items()
    )
    fig_html = "".join(
        f"<h2>{html.escape(cap)}</h2><img src='{name}' style='max-width:100%'>"
        for name, cap in figs
    )
    name = html.escape(str(scenario.get("name", run.name)))
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>comet-hil run {name}</title></head>"
        f"<body style='font-family:sans-serif;max-width:1000px;margin:auto'>"
        f"<h1>comet-hil closed-loop run: {name}</h1>{banner}"
        f"<p>Seed {scenario.get('seed')}, mode {html.escape(str(scenario.get('mode')))}, "
        f"DPU link {html.escape(str(scenario.get('dpu', {}).get('link')))}, renderer "
        f"{html.escape(str(scenario.get('render', {}).get('backend')))} at "
        f"{scenario.get('render', {}).get('size_px')} px, {frames_text}, "
        f"packets lost {status.get('packets_lost', 0)}, "
        f"late DPU frames {status.get('late_frames', 0)}, "
        f"deadline misses {status.get('deadline_misses', 0)}.</p>"
        f"{cameras_html}"
        "<h2>Metrics</h2><table border='1' cellpadding='3' style='border-collapse:collapse'>"
        f"{rows}</table>"
        f"{fig_html}</body></html>"
    )


def write_report(run: Path) -> Path:
    """(Re)write ``run/report.html`` and its figures from what the run folder holds (tables
    with the current or the old column names, harness.orchestrator.records)."""
    run = Path(run)
    status = _read_json(run / "status.json", {"state": "unknown"})
    scenario = _read_json(run / "scenario.json", {})
    rate = float(scenario.get("time", {}).get("camera_rate_hz", 10.0))
    kicks = [float(k["t_s"]) for k in scenario.get("dust", {}).get("kicks", [])]
    cols = read_rows(run / "telemetry.csv") if (run / "telemetry.csv").exists() else {}
    tel = table_arrays(cols) if cols else {}
    figs: list[tuple[str, str]] = []
    metrics = RunMetrics({})
    if tel and tel["t_s"].size > 0:
        metrics = compute_metrics(tel, rate, kicks, int(status.get("packets_lost", 0)))
        figs = _loop_figures(run, tel, rate, kicks)
    events = _read_events(run)
    cameras_html = ""
    cam_frames: dict[str, int] = {}
    if (run / "cameras.json").exists() and (run / "cameras").is_dir() and tel:
        cameras_html, cam_frames = _cameras_section(run, scenario, tel, metrics, events)
    _target_metrics(run, metrics)
    (run / "metrics.json").write_text(json.dumps(metrics.values, indent=2))
    cameras_html += _reacquisition_html(run, events, bool(cameras_html))
    out = run / "report.html"
    out.write_text(_page(run, scenario, status, metrics, figs, cameras_html, cam_frames))
    return out
