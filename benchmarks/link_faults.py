"""Benchmark: the serial link under faults, end to end into the sim-DPU process.

Byte streams written from dpu_interfaces/PROTOCOL.md (not from the decoder's code): ``--packets``
framed Pings (default 10⁵), with garbage between packets (5 % of gaps: 1–64 random bytes, half
of them holding a sync marker and a self-consistent Telemetry header that claims up to 2 kB),
truncated packets (1 %: a TriggerExposure cut inside its body), and 1 % of all bytes replaced by
a different random byte. They go through a pty null modem into a ``comet-hil sim-dpu`` process
(the test double processor), which answers every Ping it decodes with a Pong; the harness side
reads them with the real SerialLink under a SupervisedLink (5 s watchdog; the stream's Pings
are the heartbeat).

Figures (benchmarks/results/link_faults.json):
- ``intact_recovered_fraction``: Pongs for the Pings whose bytes were not touched / those Pings;
- ``corrupt_accepted``: Pongs that echo no Ping as sent (a corrupted packet passed the CRC),
  beside ``corrupt_accepted_expected``: the packets hit by more than a 16-bit burst × 2⁻¹⁶
  (CRC-16-CCITT detects every error burst of ≤ 16 bits; beyond that ~2⁻¹⁶ pass);
- ``max_stall_s``, ``median_stall_s``, ``p95_stall_s``: over ``--stall-trials`` (50) trials of
  a truncated packet (a telemetry packet with 50 stars, 868 bytes claimed, cut after 80)
  followed at once by a good Ping, the time from the Ping's write to its Pong, less the median
  round trip of a healthy Ping, beside the bound: inter-byte time-out + one packet's
  transmission time at 921 600 Bd. The decoder's deadline is the read's arrival + the
  time-out + the bytes still missing × the byte time, i.e. the bound less the time of the
  bytes already read (1.15 ms here), and the buffered Ping comes out at that deadline; what
  the stall adds to it is the OS waking the sim-DPU's read (~0.1–0.3 ms on a quiet machine)
  and scheduling on a loaded one: the median says what the design costs, the max says how
  loaded the machine was (the load averages at start and end are written beside them);
- ``dpu_lost_events_healthy_dpu``: watchdog firings of the SupervisedLink (expected 0).
Wall-clock figures on this shared 2-core machine are noisy; the load is written with them.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import serial

from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import DEFAULT_INTER_BYTE_TIMEOUT_S, SerialLink
from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink
from dpu_interfaces.protocol import (
    ASM,
    DpuMode,
    LockedStar,
    LockState,
    Ping,
    Pong,
    Telemetry,
    TriggerExposure,
    encode_packet,
    frame,
)
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results" / "link_faults.json"
TOKEN0 = 1 << 31  # benchmark tokens, apart from the supervisor's own heartbeat tokens
BAUD = 921_600
BATCH = 400  # packets per write before draining the answers (keeps the pty buffers small)


_CUT_TM = Telemetry(
    frame_id=1, t_mid_ns=0, exposure_time_us=1, gain_e_per_dn=1.0, mode=DpuMode.TRACK,
    lock_state=LockState.STARS_LOCKED, q_CN=(0.0, 0.0, 0.0, 1.0), q_valid=True,
    stars=tuple(LockedStar(i, 1.0, 1.0, 1.0) for i in range(50)),
)


def _seq(i: int) -> int:
    return (8192 + i) % 16384


def _bad_tm_header(rng: np.random.Generator) -> bytes:
    """A sync marker and a Telemetry header whose length agrees with its star/NSO counts."""
    n_s, n_n = int(rng.integers(20, 100)), int(rng.integers(0, 32))
    total = 8 + 57 + 16 * n_s + 20 * n_n + 2
    head = bytes((0x00, 0xD0, 0xC0, 0x00)) + (total - 7).to_bytes(2, "big") + b"\x01\x01"
    body = rng.integers(0, 256, 55, dtype=np.uint8).tobytes() + bytes((n_s, n_n))
    return ASM + head + body


def build_stream(
    n: int, seed: int
) -> tuple[bytes, dict[int, int], tuple[int, int], list[int]]:
    """The faulty byte stream, the intact Pings (token → t_sent_ns), (Pings hit by more than a
    16-bit burst, Pings hit at all), and the byte offsets that start every BATCH-th packet (a
    sender pauses between packets, never inside one)."""
    rng = np.random.default_rng(seed)
    parts: list[bytes] = []
    spans: list[tuple[int, int, int, int]] = []  # token, t_sent, start, end
    pos = 0
    cuts: list[int] = []
    for i in range(n):
        if i % BATCH == 0:
            cuts.append(pos)
        if rng.random() < 0.05:
            junk = (_bad_tm_header(rng) if rng.random() < 0.5
                    else rng.integers(0, 256, int(rng.integers(1, 65)), dtype=np.uint8).tobytes())
            parts.append(junk)
            pos += len(junk)
        if rng.random() < 0.01:
            cut = frame(encode_packet(TriggerExposure(i, i), seq_count=_seq(i)))
            cut = cut[: int(rng.integers(8, len(cut) - 1))]
            parts.append(cut)
            pos += len(cut)
        token, t_sent = TOKEN0 + i, int(rng.integers(0, 2**62))
        # Counts from 8192: apart from the supervisor's own pings on the same line (~0…100).
        pkt = frame(encode_packet(Ping(token=token, t_sent_ns=t_sent), seq_count=_seq(i)))
        parts.append(pkt)
        spans.append((token, t_sent, pos, pos + len(pkt)))
        pos += len(pkt)
    clean = np.frombuffer(b"".join(parts), np.uint8)
    hit = rng.random(clean.size) < 0.01
    flipped = clean.copy()
    flipped[hit] ^= rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)
    hits = np.flatnonzero(hit)
    intact: dict[int, int] = {}
    multi_burst = 0
    for token, t_sent, a, b in spans:
        lo, hi = np.searchsorted(hits, [a, b])
        if lo == hi:
            intact[token] = t_sent
        elif hits[hi - 1] - hits[lo] >= 2:  # more than a 16-bit burst: the CRC may miss it
            multi_burst += 1
    cuts.append(pos)
    return flipped.tobytes(), intact, (multi_burst, len(spans) - len(intact)), cuts


def _spawn(port: str, fb: SharedFrameBuffer) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "dpu_interfaces.sim.dpu_process", "--serial", port,
           "--framebuffer", fb.name, "--processor", "tests.dpu_double_processor:make_processor"]
    log = open(os.environ.get("LINK_FAULTS_DPU_LOG", os.devnull), "wb")  # noqa: SIM115
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=log)


def _drain(link: SupervisedLink, got: list[Pong], idle_s: float, counts: dict[str, int]) -> None:
    """Collect benchmark Pongs until none has come for ``idle_s`` (the supervisor's own
    heartbeat pongs, late or not, do not count as traffic)."""
    last = time.monotonic()
    while time.monotonic() - last < idle_s:
        try:
            msg = link.recv(idle_s, accept=(Pong,))
        except DpuLostError:
            counts["lost"] += 1
            if counts["lost"] > 3:
                raise
            continue
        if isinstance(msg, Pong) and msg.token >= TOKEN0:
            got.append(msg)
            last = time.monotonic()


def run(n: int, seed: int, stall_trials: int = 50) -> dict[str, object]:
    stream, intact, (multi_burst, n_corrupted), cuts = build_stream(n, seed)
    counts = {"lost": 0}
    load_start = os.getloadavg()
    fb = SharedFrameBuffer.create(None, (16, 16), "uint16")
    with PtyNullModem() as cable:
        proc = _spawn(cable.port_b, fb)
        # The stream's own Pings are the heartbeat: the supervisor pings only after 4 s of
        # quiet, so its packets (numbered by their own count) do not share the line with the
        # stream's and get taken for duplicates by the DPU's sequence accounting.
        link = SupervisedLink(lambda: SerialLink(cable.port_a, baudrate=BAUD),
                              silence_timeout_s=5.0, ping_period_s=4.0)
        raw = serial.Serial(cable.port_a, baudrate=BAUD, timeout=0.1)
        try:
            link.wait_ready(timeout=60.0)
            got: list[Pong] = []
            t0 = time.monotonic()
            for a, b in itertools.pairwise(cuts):
                raw.write(stream[a:b])
                _drain(link, got, 0.05, counts)
            _drain(link, got, 1.0, counts)
            stream_s = time.monotonic() - t0
            answered = {(p.token, p.t_ping_ns) for p in got}
            recovered = sum((tok, t) in answered for tok, t in intact.items())
            accepted_bad = sum(1 for p in got if intact.get(p.token) != p.t_ping_ns)
            # Healthy round trips, then truncated packet + good Ping.
            rtts, stalls = [], []
            for k in range(stall_trials):
                for cut_first, out in ((False, rtts), (True, stalls)):
                    token = TOKEN0 - 1000 + 2 * k + int(cut_first)
                    seq = _seq(n + 3 * k + 2 * int(cut_first))  # the sender's count goes on
                    data = frame(encode_packet(Ping(token=token, t_sent_ns=0), seq_count=seq))
                    if cut_first:  # a telemetry packet claiming 868 bytes, cut after 80
                        cut = frame(encode_packet(_CUT_TM, seq_count=_seq(n + 3 * k)))[:80]
                        data = cut + data
                    t_w = time.monotonic()
                    raw.write(data)
                    deadline = t_w + 5.0
                    while time.monotonic() < deadline:
                        msg = link.recv(0.5, accept=(Pong,))
                        if isinstance(msg, Pong) and msg.token == token:
                            out.append(time.monotonic() - t_w)
                            break
            rtt = statistics.median(rtts)
            stall = np.asarray(stalls) - rtt if stalls else np.full(1, np.inf)
        finally:
            raw.close()
            link.close()
            proc.terminate()
            proc.wait(timeout=10)
            fb.close()
    packet_time_s = len(frame(encode_packet(_CUT_TM, seq_count=0))) * 10 / BAUD
    return {
        "packets": n,
        "seed": seed,
        "stream_bytes": len(stream),
        "pings_intact": len(intact),
        "pings_corrupted": n_corrupted,
        "intact_recovered_fraction": recovered / max(1, len(intact)),
        "corrupt_accepted": accepted_bad,
        "corrupt_accepted_expected": multi_burst * 2.0**-16,
        "corrupted_beyond_16bit_burst": multi_burst,
        "max_stall_s": float(stall.max()),
        "median_stall_s": float(np.median(stall)),
        "p95_stall_s": float(np.percentile(stall, 95)),
        "stall_trials": len(stalls),
        "stall_bound_s": DEFAULT_INTER_BYTE_TIMEOUT_S + packet_time_s,
        "healthy_rtt_median_s": rtt,
        "dpu_lost_events_healthy_dpu": counts["lost"] + link.stats.losses,
        "stream_wall_s": stream_s,
        "packets_per_s": n / stream_s,
        "load_average_1min": os.getloadavg()[0],
        "load_average_1_5_15min_start": list(load_start),
        "load_average_1_5_15min_end": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--packets", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=16)
    p.add_argument("--stall-trials", type=int, default=50)
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args()
    res = run(args.packets, args.seed, args.stall_trials)
    rows = [
        ("packets through the faulty stream", f"{res['packets']}"),
        ("intact_recovered_fraction", f"{res['intact_recovered_fraction']:.5f}"),
        ("corrupt_accepted (CRC-16 expected)",
         f"{res['corrupt_accepted']} ({res['corrupt_accepted_expected']:.3f})"),
        ("max_stall_s after a truncated packet (bound)",
         f"{res['max_stall_s']:.3f} ({res['stall_bound_s']:.3f})"),
        ("median / p95 stall_s after a truncated packet",
         f"{res['median_stall_s']:.3f} / {res['p95_stall_s']:.3f}"),
        ("dpu_lost_events_healthy_dpu", f"{res['dpu_lost_events_healthy_dpu']}"),
        ("packets/s (load average)",
         f"{res['packets_per_s']:.0f} ({res['load_average_1min']:.1f})"),
    ]
    for name, value in rows:
        print(f"{name:48s} {value}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"→ {args.out}")


if __name__ == "__main__":
    main()
