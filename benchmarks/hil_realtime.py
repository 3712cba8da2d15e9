"""Benchmark: the real-time HIL path — deadline misses and latencies at the demo's rates.

Runs the project's real-time loop (``mode: hil-realtime``: wall-clock paced, triggered
exposures, harness.orchestrator.loop) on the single-NAVCAM fly-by
(campaigns/scenarios/flyby_navcam.yaml: GL renderer, dithered display, noisy camera,
simulated DPU, EKF, PD control, sampled dust) near closest approach, with the frame marker
on (harness.display.frame_marker), for every case of

- image size 256², 512², 1024² (display and camera),
- camera rate 10, 30, 60 Hz,
- sink ``virtual`` (the frame handed to the simulated camera) and ``window`` (shown
  full-screen on an Xvfb screen of the image's size and read back from the X server, which
  the camera then sees — the HDMI path, harness.display.window_sink),
- link ``inprocess`` and ``serial`` (the sim-DPU process on a pty).

The display is 8-bit in every case (an Xvfb screen has 8 bits per channel; the sinks compare).

Figures per case, from the run's ``timing.csv`` and ``marker.csv``:

- ``miss_fraction``: in steady state, missed ticks / ticks, from the first tick that met
  its slot on (the first ticks may run late — the DPU's first frames, caches: that start-up
  transient is ``startup_late_ticks``; a case that never meets a slot has 1.0). A tick is
  missed when it ended after its wall-clock slot or when its frame was dropped: a tick that
  could only begin after its slot had passed shows nothing, as a bench's display keeps the
  previous frame, and the loop realigns to the schedule (harness.orchestrator.schedule.Pacer;
  one overrun costs two ticks, the late one and the dropped one). ``dropped_fraction``: the
  dropped ones, in steady state (over every tick if none met its slot); ``frames_dropped``:
  all of them in the run;
  ``miss_fraction_all_ticks`` counts every tick (the loop's own ``deadline_misses``);
- latency percentiles (p50, p99) [ms] of ``render_to_shown`` (render start to the sink's
  ``show`` returning), ``shown_to_telemetry`` (the sink's ``show`` to the DPU's telemetry in
  the harness) and ``display_to_exposure`` (the frame shown to the exposure that saw it,
  the frame read back from the camera's image by its marker);
- ``marker_read_fraction``: exposures whose marker was read (and named the frame triggered).

Key names in benchmarks/results/hil_realtime.json (``<what>`` one of the three latencies):

- ``miss_fraction_<size>_<rate>hz_<sink>_<link>`` (and ``miss_fraction_all_ticks_…``),
  ``latency_p50_ms_<what>_<size>_<rate>hz_<sink>_<link>`` and ``latency_p99_ms_…``;
- the reference configuration, the bench's stand-in (virtual sink, serial link), also
  without the suffix: ``miss_fraction_<size>_<rate>hz``, ``latency_p50_ms_<what>_<size>_
  <rate>hz``, ``latency_p99_ms_<what>_<size>_<rate>hz``;
- ``load_average_1m_start``/``_end``, ``cpu_count``, ``frames_per_case``/``duration_s``;
  ``cases`` holds each case's figures (and ``wall_s``, ``frames``) or its error.

``--frames`` sets the frames per case (default 50: 5 s at 10 Hz, 0.8 s at 60 Hz, a miss
fraction resolved to 1/50 at every rate); ``--duration`` the simulated seconds instead. A
real-time run takes its simulated time on the wall clock (the ticks it cannot hold are
dropped, not run late), plus start-up: the 36 cases' 50 frames each are 12 × (5 + 1.7 + 0.8)
s ≈ 1.5 minutes of ticks, and each case's start-up (the sim-DPU, the GL context).
Wall-clock figures on a shared machine: state the load average beside them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from harness.display.window_sink import xvfb_screen
from harness.metrics import table_arrays
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.telemetry import read_rows
from harness.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "campaigns" / "scenarios" / "flyby_navcam.yaml"
OUT = ROOT / "benchmarks" / "results" / "hil_realtime.json"
PLOT = ROOT / "docs" / "images" / "hil_realtime.png"  # the README's (results/*.png: ignored)
SIZES = (256, 512, 1024)
RATES_HZ = (10, 30, 60)
SINKS = ("virtual", "window")
LINKS = ("inprocess", "serial")
REFERENCE = ("virtual", "serial")  # the unsuffixed keys
LATENCIES = ("render_to_shown", "shown_to_telemetry", "display_to_exposure")
T_START_S = -30.0  # [s] from closest approach: the nucleus resolved, the coma bright


@contextmanager
def _screen(size: int) -> Iterator[str | None]:
    """An Xvfb screen of ``size``² for the window cases, or None if Xvfb is missing."""
    if shutil.which("Xvfb") is None:
        yield None
        return
    with xvfb_screen(size, size) as display:
        yield display


def _percentiles(values: np.ndarray) -> tuple[float, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan
    return float(np.percentile(v, 50)), float(np.percentile(v, 99))


def run_case(
    size: int, rate_hz: int, sink: str, link: str, duration_s: float, out: Path
) -> dict[str, Any]:
    """One real-time run; its figures (or its error)."""
    sc = load_scenario(
        SCENARIO,
        {
            "mode": "hil-realtime",
            "render.size_px": size,
            "time.camera_rate_hz": float(rate_hz),
            "time.t_start_s": T_START_S,
            "time.t_end_s": T_START_S + duration_s,
            "dpu.link": link,
            "display.bit_depth": 8,
            "display.frame_marker": True,
            "display.sink": sink,
        },
    )
    t0 = time.perf_counter()
    summary = Orchestrator(sc, out).run()
    row: dict[str, Any] = {"wall_s": time.perf_counter() - t0, "frames": summary.frames}
    if not summary.complete:
        return {**row, "error": summary.error}
    timing = table_arrays(read_rows(out / "timing.csv"))
    marker = table_arrays(read_rows(out / "marker.csv"))
    missed = np.asarray(timing["deadline_missed"], dtype=bool)
    met = np.flatnonzero(~missed)
    dropped = np.asarray(timing["dropped_frames"], dtype=float) > 0
    # the start-up transient: the first ticks (caches, the DPU's first frames) may run late
    # (their followers dropped); steady state is from the first tick that met its slot on
    # (a case that never does: every tick missed)
    row["startup_late_ticks"] = int(met[0]) if met.size else int(missed.size)
    row["miss_fraction"] = float(np.mean(missed[met[0] :])) if met.size else 1.0
    row["dropped_fraction"] = float(np.mean(dropped[met[0] :] if met.size else dropped))
    row["frames_dropped"] = summary.dropped_frames
    row["miss_fraction_all_ticks"] = float(np.mean(missed))
    row["marker_read_fraction"] = float(np.mean(marker["marker_frame_id"] == marker["frame_id"]))
    for what in LATENCIES:
        p50, p99 = _percentiles(np.asarray(marker[f"{what}_ms"], dtype=float))
        row[f"latency_p50_ms_{what}"], row[f"latency_p99_ms_{what}"] = p50, p99
    return row


def flat_keys(cases: dict[str, dict[str, Any]]) -> dict[str, float]:
    """The JSON's systematic keys from the per-case figures (see the module docstring).

    >>> c = {"512_10hz_virtual_serial": {"miss_fraction": 0.0, "latency_p50_ms_x": 1.0}}
    >>> for k in sorted(flat_keys(c)): print(k)
    latency_p50_ms_x_512_10hz
    latency_p50_ms_x_512_10hz_virtual_serial
    miss_fraction_512_10hz
    miss_fraction_512_10hz_virtual_serial
    """
    flat: dict[str, float] = {}
    for case, row in cases.items():
        size, rate, sink, link = case.split("_")
        for k, v in row.items():
            if k.startswith(("miss_fraction", "latency_")):
                flat[f"{k}_{case}"] = v
                if (sink, link) == REFERENCE:
                    flat[f"{k}_{size}_{rate}"] = v
    return flat


def _plot(cases: dict[str, dict[str, Any]], path: Path, load: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for sink in SINKS:
        for link in LINKS:
            for size in SIZES:
                ys = [
                    cases.get(f"{size}_{r}hz_{sink}_{link}", {}).get("miss_fraction", math.nan)
                    for r in RATES_HZ
                ]
                style = "-" if sink == "virtual" else "--"
                marker = "o" if link == "serial" else "s"
                axes[0].plot(RATES_HZ, ys, style, marker=marker, label=f"{size}² {sink} {link}")
    axes[0].set(
        xlabel="camera rate [Hz]",
        ylabel="deadline-miss fraction",
        title=f"deadline misses (load average {load:.1f})",
    )
    axes[0].legend(fontsize=6, ncol=2)
    ref = [f"{s}_{r}hz_{REFERENCE[0]}_{REFERENCE[1]}" for s in SIZES for r in RATES_HZ]
    x = np.arange(len(ref))
    for i, what in enumerate(LATENCIES):
        p50 = [cases.get(c, {}).get(f"latency_p50_ms_{what}", math.nan) for c in ref]
        p99 = [cases.get(c, {}).get(f"latency_p99_ms_{what}", math.nan) for c in ref]
        axes[1].bar(x + (i - 1) * 0.27, p50, 0.27, label=f"{what} p50")
        axes[1].scatter(x + (i - 1) * 0.27, p99, marker="_", s=80, color="k")
    axes[1].set_xticks(x, [c.rsplit("_", 2)[0] for c in ref], rotation=45, fontsize=7)
    axes[1].set(
        ylabel="latency [ms] (bar p50, tick p99)",
        yscale="symlog",
        title=f"latencies, {REFERENCE[0]} sink, {REFERENCE[1]} link",
    )
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=50, help="frames per case (default 50)")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per case instead (the same at every rate)",
    )
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--rates", type=int, nargs="+", default=list(RATES_HZ))
    p.add_argument("--sinks", nargs="+", default=list(SINKS), choices=SINKS)
    p.add_argument("--links", nargs="+", default=list(LINKS), choices=LINKS)
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args()
    # a SIGTERM unwinds (sim-DPU processes and Xvfb servers closed), as Ctrl-C does
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    cases: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            with _screen(size) as display:
                for sink in args.sinks:
                    for link in args.links:
                        for rate in args.rates:
                            case = f"{size}_{rate}hz_{sink}_{link}"
                            if sink == "window" and display is None:
                                cases[case] = {"error": "Xvfb is not installed"}
                                continue
                            try:
                                duration = args.duration or args.frames / rate
                                cases[case] = run_case(
                                    size, rate, sink, link, duration, Path(tmp) / case
                                )
                            except (OSError, ValueError, RuntimeError) as err:
                                cases[case] = {"error": f"{type(err).__name__}: {err}"}
                            _print_row(case, cases[case])
    load1 = os.getloadavg()[0]
    result: dict[str, Any] = {
        "frames_per_case": None if args.duration else args.frames,
        "duration_s": args.duration,
        "load_average_1m_start": load0,
        "load_average_1m_end": load1,
        "cpu_count": os.cpu_count(),
        "total_wall_s": time.perf_counter() - t0,
        **flat_keys(cases),
        "cases": cases,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, allow_nan=True) + "\n")
    _plot(cases, PLOT if args.out == OUT else args.out.with_suffix(".png"), max(load0, load1))
    print(
        f"load average (1 min) {load0:.1f} at the start, {load1:.1f} at the end; "
        f"{os.cpu_count()} CPUs → {args.out}"
    )


def _print_row(case: str, row: dict[str, Any]) -> None:
    if "error" in row:
        print(f"{case:28s} error: {row['error']}")
        return
    lat = "  ".join(
        f"{w[:12]:>12s} {row[f'latency_p50_ms_{w}']:7.1f}/{row[f'latency_p99_ms_{w}']:7.1f}"
        for w in LATENCIES
    )
    print(
        f"{case:28s} miss {row['miss_fraction']:5.2f} drop {row['dropped_fraction']:5.2f}"
        f"  marker {row['marker_read_fraction']:4.2f}"
        f"  p50/p99 ms: {lat}"
    )


if __name__ == "__main__":
    main()
