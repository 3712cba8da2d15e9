"""The simulated-DPU process: frames in from the shared-memory frame buffer, telemetry out
over the same serial or CAN link code the harness uses for a real DPU.

It holds no image processing: a ``FrameProcessor`` made by a factory named on the command
line (``module:callable``) turns (frame id, image, t_mid_ns) into ``Telemetry``. Modes:
``lockstep`` exposes once per ``TriggerExposure`` (the frame id in the trigger is waited for in
the frame buffer, so the measurement is tied to the truth shown); ``free`` exposes the latest
displayed frame at ``--rate-hz`` on its own clock, which ``TimeSync`` sets.

Usage: ``python -m dpu_interfaces.sim.dpu_process --serial /dev/pts/4 --framebuffer fb0
--mode lockstep --processor-config pipeline.json`` (``comet-hil sim-dpu``; the default
processor is :func:`dpu_interfaces.sim.pipeline.from_config`). ``--codec pus`` speaks PUS-C
instead of the default ``ccsds`` packets; ``--transport NAME --port PORT`` opens any
registered transport on a pty end, as the harness does.

Assumptions and limitations: in ``STANDBY`` no frame is processed; ``SetExposureMode`` and
``SetRoi`` are handed to the processor's optional ``apply_telecommand(msg)`` method if it has
one; the process ends on SIGTERM/SIGINT or when its link fails (exit status 1), never on a
message: a telecommand it cannot carry out is logged and answered with a ``CommandError``.
Start-up: the link comes up first and sends ``DpuStatus`` STARTING heartbeats while the
processor is built and warmed on one dummy frame; READY follows, and only then are triggers
served (one that arrives earlier waits in the queue). Argument errors (and a processor that
cannot be built): one line, exit status 2.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib
import logging
import queue
import secrets
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn, Protocol, runtime_checkable

import numpy as np

from dpu_interfaces.codecs import DEFAULT_CODEC, codec_names
from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.links.registry import (
    open_link,
    open_link_on_port,
    parse_can_spec,
    transport_names,
)
from dpu_interfaces.plugins import PluginError
from dpu_interfaces.protocol import DpuInterfaceError, LinkOperationError, LinkTimeoutError
from dpu_interfaces.protocol import messages as m
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.sim.framebuffer import FrameBufferError, SharedFrameBuffer
from dpu_interfaces.sim.heap import keep_freed_memory

__all__ = ["FrameProcessor", "ProcessorBuildError", "SimDpu", "load_processor_factory", "main"]

_log = logging.getLogger(__name__)


@runtime_checkable
class FrameProcessor(Protocol):
    """What the simulated camera + DPU pipeline offers the process."""

    def process(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> m.Telemetry: ...

    def reset(self) -> None: ...


def load_processor_factory(spec: str) -> Callable[[], FrameProcessor]:
    """Import ``"package.module:callable"`` and return the callable."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"A processor is given as module:callable, got {spec!r}")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"Cannot load processor factory {spec!r}: {err}") from err
    if not callable(factory):
        raise ValueError(f"{spec!r} is not callable")
    return factory


class ProcessorBuildError(RuntimeError):
    """The processor factory failed (bad configuration): a start-up error, not a link one."""


_I64_MAX = 2**63 - 1
_CLOCK_HEADROOM_NS = 100 * 365 * 86_400 * 10**9  # a TimeSync must leave 100 years of clock


def _error_code(err: Exception) -> m.ErrorCode:
    if isinstance(err, FrameBufferError):
        return m.ErrorCode.FRAME_UNAVAILABLE
    if isinstance(err, ValueError):  # ProtocolError included: a value the wire cannot carry
        return m.ErrorCode.INVALID_VALUE
    return m.ErrorCode.HANDLER_FAILED


class SimDpu:
    """The DPU's command loop, on any link and frame buffer (testable in one process).

    Two threads: the link thread reads the link, answers every ``Ping`` at once (also while a
    frame is being processed) and sends a ``DpuStatus`` heartbeat every ``heartbeat_s``; the
    main thread builds and warms the processor (state STARTING → READY), then serves the
    other telecommands in arrival order (READY ↔ BUSY). A telecommand that cannot be carried
    out is logged and answered with a ``CommandError``; no message ends the process.
    """

    def __init__(
        self,
        link: DpuLink,
        framebuffer: SharedFrameBuffer,
        processor: FrameProcessor | Callable[[], FrameProcessor],
        mode: str = "lockstep",
        rate_hz: float = 10.0,
        frame_timeout_s: float = 1.0,
        heartbeat_s: float = 1.0,
        boot_id: int | None = None,
    ) -> None:
        if mode not in ("lockstep", "free"):
            raise ValueError(f"mode must be 'lockstep' or 'free', got {mode!r}")
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        if not heartbeat_s > 0.0:
            raise ValueError(f"heartbeat_s must be > 0, got {heartbeat_s!r}")
        self.link, self.fb = link, framebuffer
        if isinstance(processor, FrameProcessor):
            self.processor: FrameProcessor | None = processor
            self._factory: Callable[[], FrameProcessor] | None = None
        else:
            self.processor, self._factory = None, processor
        self.timing, self.period_s = mode, 1.0 / rate_hz
        self.frame_timeout_s = frame_timeout_s
        self.heartbeat_s = heartbeat_s
        self.boot_id = secrets.randbits(32) if boot_id is None else boot_id
        self.dpu_mode = m.DpuMode.SEARCH
        self.state = m.DpuState.STARTING
        self.clock_offset_ns = 0
        self.frames_processed = 0
        self.commands_rejected = 0
        self._inbox: queue.Queue[tuple[int, m.Message]] = queue.Queue()
        self._link_error: DpuInterfaceError | None = None

    def now_ns(self) -> int:
        """The DPU clock: monotonic time shifted by the last ``TimeSync``."""
        return time.monotonic_ns() + self.clock_offset_ns

    # -- replies (either thread; the link's send is thread-safe) ------------------------
    def _send(self, msg: m.Message) -> None:
        try:
            self.link.send(msg)
        except LinkTimeoutError as err:  # the harness is not reading: drop it, carry on
            _log.warning("Could not send %s: %s", type(msg).__name__, err)

    def _status(self) -> m.DpuStatus:
        return m.DpuStatus(self.boot_id, self.state, self.frames_processed & 0xFFFF_FFFF,
                         self.commands_rejected & 0xFFFF_FFFF)

    def _set_state(self, state: m.DpuState) -> None:
        if state != self.state:
            self.state = state
            self._send(self._status())

    def _reject(self, seq: int, msg: m.Message, code: m.ErrorCode, why: object) -> None:
        self.commands_rejected += 1
        _log.warning("Rejected %s (sequence count %d): %s: %s", type(msg).__name__, seq,
                     code.name, why)
        self._send(m.CommandError(seq, msg.TYPE_ID, code))

    # -- the link thread -----------------------------------------------------------------
    def _link_loop(self, stop: threading.Event) -> None:
        next_beat = time.monotonic()
        try:
            while not stop.is_set():
                if time.monotonic() >= next_beat:
                    self._send(self._status())
                    next_beat = time.monotonic() + self.heartbeat_s
                packet = self.link.recv_packet(min(0.05, self.heartbeat_s))
                if packet is None:
                    continue
                msg = packet.message
                seq = packet.seq_count or 0  # a codec without counts: CommandError says 0
                if isinstance(msg, m.Ping):
                    try:
                        self._send(m.Pong(token=msg.token, t_ping_ns=msg.t_sent_ns,
                                        t_dpu_ns=self.now_ns()))
                    except ProtocolError as err:
                        self._reject(seq, msg, m.ErrorCode.INVALID_VALUE, err)
                elif not msg.IS_TELECOMMAND:
                    self._reject(seq, msg, m.ErrorCode.NOT_A_TELECOMMAND,
                                 "telemetry sent to the DPU")
                else:
                    self._inbox.put((seq, msg))
        except DpuInterfaceError as err:  # the link itself failed (port gone)
            self._link_error = err
            stop.set()

    # -- the main thread -----------------------------------------------------------------
    def _start_processor(self) -> FrameProcessor:
        """Build the processor and warm it: one dummy frame through a throwaway copy, so the
        first real frame is not slowed by first-call costs and the real one's state (noise
        generator, shutter, tracking) is exactly as built."""
        if self.processor is None:
            assert self._factory is not None
            try:
                self.processor = self._factory()
            except Exception as err:
                raise ProcessorBuildError(f"the processor factory failed: {err}") from err
        try:
            spare = copy.deepcopy(self.processor)
        except Exception:  # not copyable: warm a second one from the factory, if there is one
            spare = self._factory() if self._factory is not None else None
        if spare is not None:
            shape, dtype = self.fb.shape, self.fb.dtype
            spare.process(0, np.zeros(shape, dtype), 0)
        return self.processor

    def _expose(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> None:
        assert self.processor is not None
        self._set_state(m.DpuState.BUSY)
        try:
            tm = self.processor.process(frame_id, image, t_mid_ns)
            self.frames_processed += 1
            self._send(dataclasses.replace(tm, mode=self.dpu_mode))
        finally:
            self._set_state(m.DpuState.READY)

    def handle(self, msg: m.Message) -> None:
        """Carry out one telecommand (the main thread); raises if it cannot."""
        assert self.processor is not None
        if isinstance(msg, m.TriggerExposure):
            if self.timing == "lockstep" and self.dpu_mode != m.DpuMode.STANDBY:
                _, image = self.fb.wait_for(msg.frame_id, self.frame_timeout_s)
                self._expose(msg.frame_id, image, msg.t_mid_ns)
        elif isinstance(msg, m.TimeSync):
            if msg.t_now_ns > _I64_MAX - _CLOCK_HEADROOM_NS:
                raise ValueError(
                    f"TimeSync.t_now_ns {msg.t_now_ns} would overflow the DPU's signed 64-bit "
                    f"clock within 100 years; the clock is left as it was"
                )
            self.clock_offset_ns = msg.t_now_ns - time.monotonic_ns()
        elif isinstance(msg, m.SetMode):
            if msg.mode != self.dpu_mode and msg.mode == m.DpuMode.SEARCH:
                self.processor.reset()
            self.dpu_mode = msg.mode
        elif isinstance(msg, m.SetExposureMode | m.SetRoi):
            hook = getattr(self.processor, "apply_telecommand", None)
            if hook is not None:
                hook(msg)
        elif isinstance(msg, m.Ping):  # answered by the link thread; kept for direct callers
            self._send(m.Pong(token=msg.token, t_ping_ns=msg.t_sent_ns, t_dpu_ns=self.now_ns()))
        else:
            raise ValueError(f"{type(msg).__name__} is not a telecommand")

    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set; raises the link's error if the link fails, and
        ``ProcessorBuildError`` if the processor cannot be built."""
        reader = threading.Thread(target=self._link_loop, args=(stop,), name="dpu-link",
                                  daemon=True)
        reader.start()
        try:
            self._start_processor()
            self._set_state(m.DpuState.READY)
            _log.info("ready (boot id %08x, codec %s)", self.boot_id, self.link.codec.name)
            self._serve(stop)
        finally:
            stop.set()
            reader.join(timeout=2.0)
        if self._link_error is not None:
            raise self._link_error

    def _serve(self, stop: threading.Event) -> None:
        next_exposure = time.monotonic() + self.period_s
        while not stop.is_set():
            if self.timing == "free":
                wait = max(0.0, min(0.1, next_exposure - time.monotonic()))
            else:
                wait = 0.1
            try:
                seq, msg = self._inbox.get(timeout=wait)
            except queue.Empty:
                pass
            else:
                try:
                    self.handle(msg)
                except LinkOperationError:
                    raise
                except Exception as err:  # contained: logged and answered, never fatal
                    self._reject(seq, msg, _error_code(err), err)
            if self.timing == "free" and time.monotonic() >= next_exposure:
                next_exposure += self.period_s
                latest = self.fb.read()
                if latest is not None and self.dpu_mode != m.DpuMode.STANDBY:
                    self._expose(latest[0], latest[2], self.now_ns())


class _OneLineParser(argparse.ArgumentParser):
    """Argument errors as one line on stderr and exit status 2 (no usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


_DEFAULT_PROCESSOR = "dpu_interfaces.sim.pipeline:from_config"


def _parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog="comet-hil sim-dpu", description=__doc__.splitlines()[0])
    link = p.add_mutually_exclusive_group(required=True)
    link.add_argument("--serial", metavar="PORT", help="serial port (e.g. /dev/pts/4)")
    link.add_argument("--can", metavar="INTERFACE:CHANNEL", help="python-can bus, e.g. "
                      "socketcan:can0 or serial:/dev/pts/4")
    link.add_argument("--transport", metavar="NAME", help="a registered transport (built in: "
                      "serial, can; a lab's by entry point) opened on --port, as the harness "
                      "starts it")
    p.add_argument("--port", metavar="PORT", help="the port --transport is opened on")
    p.add_argument("--codec", default=DEFAULT_CODEC, metavar="NAME",
                   help=f"the wire format by registry name (default {DEFAULT_CODEC}; built in: "
                   "ccsds, pus; a lab's by entry point)")
    p.add_argument("--framebuffer", metavar="NAME", required=True,
                   help="name of the shared-memory frame buffer the harness created")
    p.add_argument("--mode", choices=("lockstep", "free"), default="lockstep")
    p.add_argument("--rate-hz", type=float, default=10.0, help="frame rate in free mode")
    p.add_argument("--processor", default=_DEFAULT_PROCESSOR,
                   metavar="MODULE:CALLABLE", help="factory of the FrameProcessor")
    p.add_argument("--processor-config", metavar="PATH", default=None,
                   help="passed to the factory as config_path= (the pipeline's JSON); "
                   "required by the default processor")
    p.add_argument("--can-log", metavar="PATH", help="log CAN frames (.asc or .blf); with "
                   "--transport, the transport's own log (if it keeps one)")
    p.add_argument("--can-fd", action="store_true", help="CAN FD frames (64 bytes)")
    return p


def _open_dpu_link(args: argparse.Namespace) -> DpuLink:
    if args.transport is not None:
        return open_link_on_port(args.transport, args.port, role="dpu", codec=args.codec,
                                 log_path=args.can_log)
    if args.serial is not None:
        return open_link("serial", port=args.serial, codec=args.codec)
    from dpu_interfaces.links.can_link import DPU_TO_HARNESS_ID, HARNESS_TO_DPU_ID

    interface, channel = parse_can_spec(args.can)
    return open_link("can", interface=interface, channel=channel, tx_id=DPU_TO_HARNESS_ID,
                     rx_id=HARNESS_TO_DPU_ID, fd=args.can_fd, log_path=args.can_log,
                     codec=args.codec)


def _check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if (args.transport is None) != (args.port is None):
        p.error("--transport NAME and --port PORT go together")
    if args.transport is not None and args.transport not in transport_names():
        p.error(f"--transport {args.transport}: unknown; registered: "
                f"{', '.join(transport_names())}")
    if args.codec not in codec_names():
        p.error(f"--codec {args.codec}: unknown; registered: {', '.join(codec_names())}")
    if not args.rate_hz > 0.0:
        p.error(f"--rate-hz must be > 0, got {args.rate_hz}")
    if args.processor_config is None:
        if args.processor == _DEFAULT_PROCESSOR:
            p.error(f"the default processor ({_DEFAULT_PROCESSOR}) needs --processor-config "
                    "PATH (the pipeline JSON the harness writes)")
    elif not Path(args.processor_config).is_file():
        p.error(f"--processor-config {args.processor_config}: no such file")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulated DPU until SIGTERM/SIGINT: 0 on a clean stop, 1 on a link failure,
    2 on a bad argument or a processor that cannot be built (one line on stderr)."""
    parser = _parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    logging.basicConfig(level=logging.INFO, format="sim-dpu %(levelname)s %(message)s")
    keep_freed_memory()  # the camera's and DPU's frame-sized temporaries from a warm heap
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        factory = load_processor_factory(args.processor)
        fb = SharedFrameBuffer.attach(args.framebuffer)
    except (ValueError, FrameBufferError) as err:
        print(f"sim-dpu: {err}", file=sys.stderr)
        return 2
    config = args.processor_config

    def build() -> FrameProcessor:
        return factory() if config is None else factory(config_path=config)

    try:
        with _open_dpu_link(args) as link:
            SimDpu(link, fb, build, args.mode, args.rate_hz).run(stop)
    except (ProcessorBuildError, PluginError) as err:  # PluginError: a codec that fails to import
        print(f"sim-dpu: {err}", file=sys.stderr)
        return 2
    except DpuInterfaceError as err:
        print(f"sim-dpu: link failed: {err}", file=sys.stderr)
        return 1
    finally:
        fb.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
