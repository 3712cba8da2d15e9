"""The harness's side of the DPU: in-process, or a ``comet-hil sim-dpu`` process on a link.

``exchange(frame_id, shown, t_mid_ns)`` shows a frame and returns the DPU's telemetry for
it. Over a link (pty serial, or python-can's serial interface over a pty with ISO-TP) the
frame goes through the shared-memory frame buffer (the stand-in for the HDMI cable), a
``TriggerExposure`` carrying the frame id goes over the link, and the answer is matched to
the frame id; older answers are counted and dropped. Every wait has a timeout: a dead DPU
raises :class:`~dpu_interfaces.links.supervision.DpuLostError`, never hangs the loop.

Assumptions and limitations: the simulated DPU is started here; for a real DPU the same
class talks to its port (no process is started when ``spawn=False``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.links.can_link import CanLink
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink
from dpu_interfaces.protocol import (
    DpuMode,
    SetMode,
    Telemetry,
    TimeSync,
    TriggerExposure,
    decode_packet,
    encode_packet,
)
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer
from dpu_interfaces.sim.pipeline import CameraDpuPipeline, PipelineConfig, build_pipeline

__all__ = ["DpuSession", "InProcessDpu", "LinkedDpu", "open_dpu_session"]

_ROOT = Path(__file__).resolve().parents[2]


class DpuSession(Protocol):
    stale_responses: int

    def exchange(self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int) -> Telemetry: ...

    def close(self) -> None: ...


class InProcessDpu:
    """The pipeline called directly: no link, no process (fast, same numbers)."""

    def __init__(self, config: PipelineConfig) -> None:
        self.pipeline: CameraDpuPipeline = build_pipeline(config)
        self.stale_responses = 0

    def exchange(self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int) -> Telemetry:
        # Through the wire encoding (float32 fields) so that in-process and linked runs
        # compute exactly the same numbers.
        tm = self.pipeline.process(frame_id, shown, t_mid_ns)
        decoded = decode_packet(encode_packet(tm, seq_count=frame_id & 0x3FFF)).message
        assert isinstance(decoded, Telemetry)
        return decoded

    def close(self) -> None:
        return None


class LinkedDpu:
    """A sim-DPU process over a pty serial link or CAN (python-can ``serial`` on a pty)."""

    def __init__(
        self,
        config_path: Path,
        shape: tuple[int, int],
        link: str = "serial",
        response_timeout_s: float = 5.0,
        mode: str = "lockstep",
        rate_hz: float = 10.0,
        log_dir: Path | None = None,
    ) -> None:
        if link not in ("serial", "can"):
            raise ValueError(f"link must be 'serial' or 'can', got {link!r}")
        self.link_kind = link
        self.timeout_s = response_timeout_s
        self.stale_responses = 0
        self.fb = SharedFrameBuffer.create(None, shape, "float32")
        self.cable = PtyNullModem()
        can_log = None if log_dir is None else str(log_dir / "can_dpu.asc")
        link_args = (
            ["--serial", self.cable.port_b]
            if link == "serial"
            else [
                "--can",
                f"serial:{self.cable.port_b}",
                *(["--can-log", can_log] if can_log else []),
            ]
        )
        env = dict(
            os.environ, PYTHONPATH=os.pathsep.join([str(_ROOT), os.environ.get("PYTHONPATH", "")])
        )
        self.stderr_path = None if log_dir is None else log_dir / "sim_dpu.log"
        self._stderr = open(self.stderr_path, "wb") if self.stderr_path else subprocess.DEVNULL  # noqa: SIM115
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dpu_interfaces.sim.dpu_process",
                *link_args,
                "--framebuffer",
                self.fb.name,
                "--mode",
                mode,
                "--rate-hz",
                str(rate_hz),
                "--processor-config",
                str(config_path),
            ],
            cwd=_ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=self._stderr,
        )
        port = self.cable.port_a
        harness_log = None if log_dir is None else str(log_dir / "can_harness.asc")

        def factory() -> SerialLink | CanLink:
            if link == "serial":
                return SerialLink(port)
            return CanLink(interface="serial", channel=port, log_path=harness_log)

        self.link = SupervisedLink(factory, silence_timeout_s=max(2.0, response_timeout_s))
        try:
            self.link.wait_for_dpu(timeout=20.0)  # a loaded machine starts Python slowly
            self.link.send(TimeSync(t_now_ns=time.monotonic_ns()))
            self.link.send(SetMode(DpuMode.TRACK))
        except Exception:
            self.close()
            raise

    def exchange(self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int) -> Telemetry:
        self.fb.write(frame_id, np.ascontiguousarray(shown, dtype=np.float32), t_mid_ns)
        self.link.send(TriggerExposure(frame_id=frame_id, t_mid_ns=t_mid_ns))
        deadline = time.monotonic() + self.timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DpuLostError(
                    f"no telemetry for frame {frame_id} within {self.timeout_s} s", self.timeout_s
                )
            tm = self.link.recv(timeout=left, accept=(Telemetry,))
            if tm is None:
                continue
            if tm.frame_id == frame_id:
                return tm
            self.stale_responses += 1

    def poll(self, timeout_s: float = 0.0) -> list[Telemetry]:
        """Telemetry that has arrived (free-running mode), waiting at most ``timeout_s`` for the
        first and 1 ms for each further one (a zero timeout would not read the port at all)."""
        out = []
        wait = max(timeout_s, 1e-3)
        while True:
            tm = self.link.recv(timeout=wait, accept=(Telemetry,))
            if tm is None:
                return out
            out.append(tm)
            wait = 1e-3

    def show(self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int) -> None:
        """Put a frame on the display without triggering (free-running mode)."""
        self.fb.write(frame_id, np.ascontiguousarray(shown, dtype=np.float32), t_mid_ns)

    @property
    def link_stats(self):  # noqa: ANN201 - LinkStats from dpu_interfaces
        return self.link.link_stats

    def close(self) -> None:
        try:
            self.link.close()
        finally:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGTERM)
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=5)
            self.cable.close()
            self.fb.close()
            if self._stderr not in (None, subprocess.DEVNULL):
                self._stderr.close()


def open_dpu_session(
    link: str,
    config: PipelineConfig,
    config_path: Path,
    shape: tuple[int, int],
    response_timeout_s: float,
    mode: str = "lockstep",
    rate_hz: float = 10.0,
    log_dir: Path | None = None,
) -> InProcessDpu | LinkedDpu:
    """The DPU session a scenario asks for."""
    if link == "inprocess":
        return InProcessDpu(config)
    config.to_json(config_path)
    return LinkedDpu(config_path, shape, link, response_timeout_s, mode, rate_hz, log_dir)
