"""The DPU process under faults and load (issue #16): start-up handshake, a busy DPU that is
not a dead one, a harness that looks away, messages that cannot end the process, argument
errors."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.links.supervision import SupervisedLink
from dpu_interfaces.protocol import (
    CommandError,
    DpuMode,
    DpuState,
    ErrorCode,
    Ping,
    Pong,
    SetMode,
    Telemetry,
    TimeSync,
    TriggerExposure,
)
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer

ROOT = Path(__file__).resolve().parents[1]
SHAPE = (64, 64)


def _spawn(port: str, fb: SharedFrameBuffer, processor: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "dpu_interfaces.sim.dpu_process", "--serial", port,
           "--framebuffer", fb.name, "--processor", processor]
    return subprocess.Popen(cmd, cwd=ROOT, env=env)


def _stop(proc: subprocess.Popen) -> int:
    proc.terminate()
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


@pytest.fixture
def framebuffer() -> Iterator[SharedFrameBuffer]:
    fb = SharedFrameBuffer.create(None, SHAPE, "uint16")
    yield fb
    fb.close()


def _recv_until(link: SupervisedLink, kind: type, timeout: float) -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = link.recv(0.2, accept=(kind,))
        if msg is not None:
            return msg
    raise AssertionError(f"no {kind.__name__} within {timeout} s")


def test_timesync_overflow_is_answered_with_an_error_and_the_dpu_lives(
    framebuffer: SharedFrameBuffer,
) -> None:
    """Validation Test Description: a valid TimeSync with t_now_ns = 2**63 - 1 (the clock
    would overflow i64 at once), then a Ping. The sim-DPU process must answer the TimeSync with
    a CommandError (INVALID_VALUE, echoing its type id 0x86), answer the Ping with a Pong, and
    still be running; before #16 it exited 1 ("Pong.t_dpu_ns must be a signed 64-bit
    integer")."""
    with PtyNullModem() as cable:
        proc = _spawn(cable.port_b, framebuffer, "tests.dpu_double_processor:make_processor")
        link = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=5.0)
        try:
            link.wait_ready(timeout=30.0)
            link.send(TimeSync(t_now_ns=2**63 - 1))
            err = _recv_until(link, CommandError, 5.0)
            assert isinstance(err, CommandError)
            assert (err.rejected_type, err.code) == (0x86, ErrorCode.INVALID_VALUE)
            link.send(Ping(token=77, t_sent_ns=5))
            pong = _recv_until(link, Pong, 5.0)
            assert isinstance(pong, Pong) and pong.token == 77
            assert proc.poll() is None
        finally:
            link.close()
            assert _stop(proc) == 0


def test_a_busy_dpu_answers_pings_and_a_harness_that_looked_away_is_not_told_it_is_lost(
    framebuffer: SharedFrameBuffer,
) -> None:
    """Validation Test Description: a DPU whose frames take 1.5 s (three watchdog time-outs of
    0.5 s) behind a supervised link. (1) After the handshake the harness does not listen for
    1.5 s (as while it renders or starts another camera's DPU), then triggers a frame: before
    #16 the next receive raised DpuLostError at once (the time away counted as the DPU's
    silence: the demo's failure on a busy machine). (2) While the frame is processed, the
    DPU's link thread answers the pings, so the frame's telemetry arrives with no watchdog
    loss; the DPU reports BUSY in its status heartbeat meanwhile."""
    with PtyNullModem() as cable:
        proc = _spawn(cable.port_b, framebuffer, "tests.dpu_double_processor:make_slow_processor")
        link = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=0.5,
                              ping_period_s=0.1)
        try:
            status = link.wait_ready(timeout=30.0)
            assert status.state == DpuState.READY
            link.send(SetMode(DpuMode.TRACK))
            time.sleep(1.5)  # the harness is elsewhere
            img = np.zeros(SHAPE, np.uint16)
            img[10, 20] = 500
            framebuffer.write(0, img)
            link.send(TriggerExposure(frame_id=0, t_mid_ns=0))
            states = set()
            deadline = time.monotonic() + 10.0
            tm = None
            while tm is None and time.monotonic() < deadline:
                tm = link.recv(0.3, accept=(Telemetry,))
                if link.stats.last_status is not None:
                    states.add(link.stats.last_status.state)
            assert isinstance(tm, Telemetry) and tm.frame_id == 0
            assert (tm.nsos[0].x_px, tm.nsos[0].y_px) == (20.0, 10.0)
            assert link.stats.losses == 0 and link.stats.pongs >= 5
            assert DpuState.BUSY in states
        finally:
            link.close()
            assert _stop(proc) == 0


def _sim_dpu(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "harness.cli", "sim-dpu", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        ((), "required"),
        (("--serial", "/dev/null", "--framebuffer", "x"), "--processor-config"),
        (("--serial", "/dev/null", "--framebuffer", "x", "--processor-config", "/no/such.json"),
         "no such file"),
    ],
)
def test_sim_dpu_argument_errors_are_one_line_and_exit_2(args: tuple[str, ...], says: str) -> None:
    """Validation Test Description: `comet-hil sim-dpu` with no arguments, without
    --processor-config (the default processor needs it; before #16 a TypeError traceback) and
    with a config path that does not exist (before: a FileNotFoundError traceback): exit
    status 2 and exactly one line on stderr naming the problem, no traceback."""
    res = _sim_dpu(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "Traceback" not in res.stderr


def test_startup_timeout_says_what_it_waited_for_and_quotes_the_dpu_log(tmp_path: Path) -> None:
    """Validation Test Description: a LinkedDpu whose pipeline config is not valid JSON: the
    sim-DPU process cannot build its processor and exits 2; the start-up handshake must raise
    DpuStartupError within its 20 s time-out, saying it waited for READY, that the process
    exited with status 2, and quoting the DPU's one-line error from its log."""
    from harness.orchestrator.dpu_session import DpuStartupError, LinkedDpu

    bad = tmp_path / "pipeline.json"
    bad.write_text("{not json")
    dpu = LinkedDpu(bad, (32, 32), log_dir=tmp_path, name="navcam")
    try:
        with pytest.raises(DpuStartupError) as info:
            dpu.wait_ready(timeout_s=20.0)
        text = str(info.value)
        assert "READY" in text and "exited with status 2" in text
        assert "processor factory failed" in text and "'navcam'" in text
    finally:
        dpu.close()
