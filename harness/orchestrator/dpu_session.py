"""The harness's side of the DPU: in-process, or a ``comet-hil sim-dpu`` process on a link.

``exchange(frame_id, shown, t_mid_ns)`` shows a frame and returns the DPU's telemetry for
it. Over a link (pty serial, or python-can's serial interface over a pty with ISO-TP) the
frame goes through the shared-memory frame buffer (the stand-in for the HDMI cable), a
``TriggerExposure`` carrying the frame id goes over the link, and the answer is matched to
the frame id; older answers are counted and dropped. Every wait has a timeout: a dead DPU
(silent past the watchdog while the harness listens) raises
:class:`~dpu_interfaces.links.supervision.DpuLostError`, quoting the DPU's log tail, never
hangs the loop; a live DPU whose answer misses the per-frame response time-out makes the
frame *late* (counted in ``late_frames``; ``exchange`` returns None), not a lost DPU.

Start-up (``harness/orchestrator/startup.py``): the constructor only starts the process;
``wait_ready`` is the handshake (the DPU's ``DpuStatus`` READY: processor built and warm)
under a start-up time-out of its own, and ``exchange`` calls it if nobody did.

The link's transport and codec are chosen by name through the registries
(``dpu_interfaces.links.registry``, ``dpu_interfaces.codecs``): the scenario's ``dpu.link`` and
``dpu.codec``, so a lab's own transport or codec, registered by entry point, is opened the same
way as the built-in ones (serial, can; ccsds, pus), and the sim-DPU process is started with the
same names.

Assumptions and limitations: the simulated DPU is started here; for a real DPU the same
class talks to its port. Time-outs not given are derived from the camera's frame rate
(``default_response_timeout_s``, ``default_watchdog_timeout_s``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.codecs import DEFAULT_CODEC, make_codec
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.registry import open_link_on_port, transport_names
from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink
from dpu_interfaces.protocol import (
    DpuMode,
    LinkTimeoutError,
    SetMode,
    Telemetry,
    TimeSync,
    TriggerExposure,
)
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer
from dpu_interfaces.sim.pipeline import CameraDpuPipeline, PipelineConfig, build_pipeline

__all__ = [
    "DEFAULT_STARTUP_TIMEOUT_S",
    "DpuLinkOptions",
    "DpuSession",
    "DpuStartupError",
    "InProcessDpu",
    "LinkedDpu",
    "default_response_timeout_s",
    "default_watchdog_timeout_s",
    "open_dpu_session",
]

_ROOT = Path(__file__).resolve().parents[2]
# Python, numpy/scipy/OpenCV imports and the catalogue on an empty cache and a busy machine:
# measured ~25 s for three DPUs at once on two loaded cores; four times that.
DEFAULT_STARTUP_TIMEOUT_S = 120.0
_LOG_TAIL_LINES = 12


def default_response_timeout_s(rate_hz: float) -> float:
    """Per-frame wait for telemetry: 20 frame periods, at least 2 s (a frame takes ~0.1 s)."""
    return max(2.0, 20.0 / rate_hz)


def default_watchdog_timeout_s(rate_hz: float) -> float:
    """Silence (while listening) after which the DPU is lost: 50 frame periods, at least 5 s;
    its link thread answers pings every 0.25 s even while it processes a frame."""
    return max(5.0, 50.0 / rate_hz)


def _log_tail(path: Path | None) -> str:
    if path is None or not path.exists():
        return "(no DPU log kept)"
    lines = path.read_text(errors="replace").splitlines()[-_LOG_TAIL_LINES:]
    return "\n".join(f"    {ln}" for ln in lines) if lines else "(the DPU log is empty)"


class DpuStartupError(DpuLostError):
    """A DPU did not report ready within its start-up time-out (the message says what was
    waited for, and quotes the DPU's log tail)."""

    def __init__(self, message: str) -> None:
        super().__init__(message, silence_s=0.0)


class DpuSession(Protocol):
    stale_responses: int
    late_frames: int

    def wait_ready(self, timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S) -> None: ...

    def exchange(
        self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int
    ) -> Telemetry | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class DpuLinkOptions:
    """How the harness talks to one camera's DPU: transport and codec by registry name, the
    DPU's timing mode, and the time-outs (None = derived from the frame rate)."""

    link: str = "serial"  # a registered transport (dpu.link)
    codec: str = DEFAULT_CODEC  # a registered codec (dpu.codec)
    mode: str = "lockstep"
    rate_hz: float = 10.0  # [Hz]
    response_timeout_s: float | None = None  # [s] per frame: late, not lost
    watchdog_timeout_s: float | None = None  # [s] silence while listening: lost


class InProcessDpu:
    """The pipeline called directly: no link, no process (fast, same numbers)."""

    def __init__(self, config: PipelineConfig, codec: str = DEFAULT_CODEC) -> None:
        self.pipeline: CameraDpuPipeline = build_pipeline(config)
        self.codec = make_codec(codec)
        self.stale_responses = 0
        self.late_frames = 0

    def wait_ready(self, timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S) -> None:
        return None

    def exchange(self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int) -> Telemetry:
        # Through the wire encoding (float32 fields) so that in-process and linked runs
        # compute exactly the same numbers.
        tm = self.pipeline.process(frame_id, shown, t_mid_ns)
        seq = frame_id % self.codec.seq_modulo
        decoded = self.codec.decode(self.codec.encode(tm, seq_count=seq)).message
        assert isinstance(decoded, Telemetry)
        return decoded

    def close(self) -> None:
        return None


class LinkedDpu:
    """A sim-DPU process on a pty null modem, over any registered transport that opens on a
    port (built in: ``serial``; ``can`` = python-can's ``serial`` interface with ISO-TP)."""

    def __init__(
        self,
        config_path: Path,
        shape: tuple[int, int],
        options: DpuLinkOptions = DpuLinkOptions(),
        log_dir: Path | None = None,
        name: str = "dpu",
        events_path: Path | None = None,
    ) -> None:
        if options.link not in transport_names():
            raise ValueError(
                f"dpu.link must be 'inprocess' or a registered transport "
                f"({', '.join(transport_names())}), got {options.link!r}"
            )
        make_codec(options.codec)  # an unknown codec fails here, before a process starts
        self.link_kind = options.link
        self.codec = options.codec
        self.name = name
        rate_hz = options.rate_hz
        self.timeout_s = (
            default_response_timeout_s(rate_hz) if options.response_timeout_s is None
            else options.response_timeout_s
        )
        watchdog_s = (
            default_watchdog_timeout_s(rate_hz) if options.watchdog_timeout_s is None
            else options.watchdog_timeout_s
        )
        self.stale_responses = 0
        self.late_frames = 0
        self.ready = False
        self.events_path = events_path
        self._events_written = 0
        self.fb = SharedFrameBuffer.create(None, shape, "float32")
        self.cable = PtyNullModem()
        dpu_log = None if log_dir is None else str(log_dir / f"{options.link}_dpu.asc")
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
                "--transport",
                options.link,
                "--port",
                self.cable.port_b,
                *(["--can-log", dpu_log] if dpu_log else []),
                "--codec",
                options.codec,
                "--framebuffer",
                self.fb.name,
                "--mode",
                options.mode,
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
        harness_log = None if log_dir is None else str(log_dir / f"{options.link}_harness.asc")

        def factory():  # noqa: ANN202 - a DpuLink of the registered transport
            return open_link_on_port(options.link, port, role="harness", codec=options.codec,
                                     log_path=harness_log)

        try:
            self.link = SupervisedLink(factory, silence_timeout_s=watchdog_s)
        except Exception:
            self.close()
            raise

    def describe(self) -> str:
        """Which DPU this is, for error messages."""
        return (f"sim-DPU {self.name!r} (pid {self.proc.pid}, {self.link_kind} "
                f"{self.cable.port_a}, codec {self.codec})")

    def log_tail(self) -> str:
        """The last lines of the DPU's log (stderr), indented, for error messages."""
        if self.stderr_path is not None and not isinstance(self._stderr, int):
            self._stderr.flush()
        return _log_tail(self.stderr_path)

    def _exit_note(self) -> str:
        rc = self.proc.poll()
        return "" if rc is None else f"; the process exited with status {rc}"

    def wait_ready(self, timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S) -> None:
        """The start-up handshake (see ``SupervisedLink.wait_ready``), then clock and mode."""
        if self.ready:
            return
        try:
            self.link.wait_ready(timeout=timeout_s)
        except LinkTimeoutError as err:
            raise DpuStartupError(
                f"{self.describe()} not ready: {err}{self._exit_note()}. Its log ends:\n"
                f"{self.log_tail()}"
            ) from err
        self.link.send(TimeSync(t_now_ns=time.monotonic_ns()))
        self.link.send(SetMode(DpuMode.TRACK))
        self.ready = True

    def exchange(
        self, frame_id: int, shown: NDArray[np.float32], t_mid_ns: int
    ) -> Telemetry | None:
        """The DPU's telemetry for this frame, or None if it is late (the DPU is alive but
        did not answer within the response time-out: counted in ``late_frames``)."""
        self.wait_ready()
        self.fb.write(frame_id, np.ascontiguousarray(shown, dtype=np.float32), t_mid_ns)
        self.link.send(TriggerExposure(frame_id=frame_id, t_mid_ns=t_mid_ns))
        deadline = time.monotonic() + self.timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                tm = self.link.recv(timeout=left, accept=(Telemetry,))
            except DpuLostError as err:
                raise DpuLostError(
                    f"{self.describe()} lost at frame {frame_id}: {err}{self._exit_note()}. "
                    f"Its log ends:\n{self.log_tail()}",
                    err.silence_s,
                ) from err
            self._write_link_events(t_mid_ns)
            if tm is None:
                continue
            if tm.frame_id == frame_id:
                return tm
            self.stale_responses += 1  # a late frame's answer, or an older one
        self.late_frames += 1
        return None

    def _write_link_events(self, t_ns: int) -> None:
        """Append the link's new events (e.g. a CAN bus-off and its recovery) to the run's
        events.jsonl, as ``link`` events of this camera at loop time ``t_ns``."""
        events = self.link.link_stats.link_events
        if self.events_path is None or len(events) <= self._events_written:
            return
        with open(self.events_path, "a") as fh:
            for what in events[self._events_written :]:
                rec = {"t_s": t_ns / 1e9, "event": "link", "camera": self.name, "what": what}
                fh.write(json.dumps(rec) + "\n")
        self._events_written = len(events)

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
    response_timeout_s: float | None,
    mode: str = "lockstep",
    rate_hz: float = 10.0,
    log_dir: Path | None = None,
    watchdog_timeout_s: float | None = None,
    name: str = "dpu",
    events_path: Path | None = None,
    codec: str = DEFAULT_CODEC,
) -> InProcessDpu | LinkedDpu:
    """The DPU session a scenario asks for; a linked one is started, not yet ready (see
    ``startup.start_dpus``)."""
    if link == "inprocess":
        return InProcessDpu(config, codec)
    config.to_json(config_path)
    options = DpuLinkOptions(link, codec, mode, rate_hz, response_timeout_s, watchdog_timeout_s)
    return LinkedDpu(config_path, shape, options, log_dir, name, events_path)
