"""Tests of dpu_interfaces.sim.dpu_process: the simulated DPU as a separate process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from dpu_interfaces.links.can_link import CanLink
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink
from dpu_interfaces.protocol import DpuMode, SetMode, Telemetry, TimeSync, TriggerExposure
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer

ROOT = Path(__file__).resolve().parents[1]
PROCESSOR = "tests.dpu_double_processor:make_processor"
SHAPE = (64, 64)


def _spawn(link_args: list[str], fb: SharedFrameBuffer, mode: str = "lockstep",
           extra: tuple[str, ...] = ()) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "dpu_interfaces.sim.dpu_process", *link_args,
           "--framebuffer", fb.name, "--mode", mode, "--processor", PROCESSOR, *extra]
    return subprocess.Popen(cmd, cwd=ROOT, env=env)


@pytest.fixture
def framebuffer() -> Iterator[SharedFrameBuffer]:
    fb = SharedFrameBuffer.create(None, SHAPE, "uint16")
    yield fb
    fb.close()


def _frame(i: int) -> tuple[np.ndarray, int, int]:
    """A frame whose single bright pixel encodes the frame index."""
    img = np.zeros(SHAPE, np.uint16)
    y, x = divmod(i * 7 % (SHAPE[0] * SHAPE[1]), SHAPE[1])
    img[y, x] = 1000 + i % 100
    return img, x, y


def _lockstep(link: SupervisedLink, fb: SharedFrameBuffer, n: int) -> list[Telemetry]:
    out = []
    for i in range(n):
        img, x, y = _frame(i)
        fb.write(i, img, t_mid_ns=i * 10_000_000)
        link.send(TriggerExposure(frame_id=i, t_mid_ns=i * 10_000_000))
        tm = link.recv(timeout=5.0, accept=(Telemetry,))
        assert tm is not None, f"no telemetry for frame {i}"
        out.append(tm)
        assert (tm.frame_id, tm.nsos[0].x_px, tm.nsos[0].y_px) == (i, x, y)
    return out


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


def test_lockstep_1000_frames_over_pty_serial(framebuffer: SharedFrameBuffer) -> None:
    """Validation Test Description: harness ↔ sim-dpu process over a pty null-modem serial
    link (pyserial both ends), 1000 lock-step frames. Each telemetry packet must carry the
    triggered frame id and the brightest pixel's (x, y) of that frame exactly, no packet may
    be missing from the sequence counts, and no corrupt packet may be seen."""
    with PtyNullModem() as cable:
        proc = _spawn(["--serial", cable.port_b], framebuffer)
        link = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=5.0)
        try:
            link.wait_for_dpu(timeout=20.0)
            link.send(SetMode(DpuMode.TRACK))
            tms = _lockstep(link, framebuffer, 1000)
            assert all(tm.mode == DpuMode.TRACK for tm in tms)
            assert link.link_stats.dropped == 0
            assert link.link_stats.corrupt == 0
            assert link.link_stats.out_of_order == 0
        finally:
            link.close()
            assert _stop(proc) == 0


def test_lockstep_1000_frames_over_python_can_serial(
    framebuffer: SharedFrameBuffer, tmp_path: Path
) -> None:
    """Validation Test Description: harness ↔ sim-dpu process over CAN, python-can's `serial`
    interface on a pty null modem, ISO-TP segmentation, 1000 lock-step frames: every frame id
    and NSO position exact, no dropped or corrupt packet, and the harness-side .asc log
    replays through can.LogReader with one data frame per ISO-TP frame sent or received."""
    import can

    log = tmp_path / "harness.asc"
    with PtyNullModem() as cable:
        proc = _spawn(["--can", f"serial:{cable.port_b}"], framebuffer)
        link = SupervisedLink(
            lambda: CanLink(interface="serial", channel=cable.port_a, log_path=str(log)),
            silence_timeout_s=5.0,
        )
        try:
            link.wait_for_dpu(timeout=20.0)
            _lockstep(link, framebuffer, 1000)
            assert link.link_stats.dropped == 0
            assert link.link_stats.corrupt == 0
        finally:
            link.close()
            assert _stop(proc) == 0
    frames = list(can.LogReader(str(log)))
    assert len(frames) > 4000  # ≥ 1 trigger frame + ≥ 4 telemetry frames per exposure
    assert {f.arbitration_id for f in frames} == {0x6D0, 0x6D1}


def test_killed_sim_dpu_fires_the_watchdog_without_hanging(
    framebuffer: SharedFrameBuffer,
) -> None:
    """Validation Test Description: the sim-dpu process is SIGKILLed after 50 lock-step
    frames; the harness's next receive must raise DpuLostError (the watchdog) no earlier than
    the 0.5 s silence timeout and within 0.5 s + 1 s of slack, rather than hang."""
    with PtyNullModem() as cable:
        proc = _spawn(["--serial", cable.port_b], framebuffer)
        link = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=0.5,
                              ping_period_s=0.1)
        try:
            link.wait_for_dpu(timeout=20.0)
            _lockstep(link, framebuffer, 50)
            proc.kill()
            proc.wait(timeout=5)
            t0 = time.monotonic()
            link.send(TriggerExposure(frame_id=50, t_mid_ns=0))
            with pytest.raises(DpuLostError) as info:
                link.recv(timeout=30.0, accept=(Telemetry,))
            waited = time.monotonic() - t0
            assert 0.5 - 0.05 <= info.value.silence_s and waited < 1.5
            assert link.stats.losses == 1
        finally:
            link.close()


def test_free_running_mode_sends_at_its_own_rate(framebuffer: SharedFrameBuffer) -> None:
    """Validation Test Description: in free-running mode at 50 Hz with no triggers, the
    sim-dpu sends telemetry of the latest displayed frame; over 1 s we expect 50 ± 15 packets
    (the process's own clock; slack for a loaded 2-core CI machine), each with that frame id
    and mid-times after the TimeSync epoch, increasing by about 20 ms."""
    img, _, _ = _frame(3)
    framebuffer.write(3, img)
    with PtyNullModem() as cable:
        proc = _spawn(["--serial", cable.port_b], framebuffer, mode="free",
                      extra=("--rate-hz", "50"))
        link = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=5.0)
        try:
            link.wait_for_dpu(timeout=20.0)
            link.send(TimeSync(t_now_ns=10**12))
            first = link.recv(5.0, accept=(Telemetry,))
            assert first is not None
            t0 = time.monotonic()
            got = [first]
            while time.monotonic() - t0 < 1.0:
                tm = link.recv(0.2, accept=(Telemetry,))
                if tm is not None:
                    got.append(tm)
            assert 35 <= len(got) - 1 <= 65
            assert all(tm.frame_id == 3 for tm in got)
            dt_ms = np.diff([tm.t_mid_ns for tm in got[1:]]) / 1e6
            assert got[1].t_mid_ns > 10**12
            assert abs(float(np.median(dt_ms)) - 20.0) < 5.0
        finally:
            link.close()
            assert _stop(proc) == 0
