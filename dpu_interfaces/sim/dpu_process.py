"""The simulated-DPU process: frames in from the shared-memory frame buffer, telemetry out
over the same serial or CAN link code the harness uses for a real DPU.

It holds no image processing: a ``FrameProcessor`` made by a factory named on the command
line (``module:callable``) turns (frame id, image, t_mid_ns) into ``Telemetry``. Modes:
``lockstep`` exposes once per ``TriggerExposure`` (the frame id in the trigger is waited for in
the frame buffer, so the measurement is tied to the truth shown); ``free`` exposes the latest
displayed frame at ``--rate-hz`` on its own clock, which ``TimeSync`` sets.

Usage: ``python -m dpu_interfaces.sim.dpu_process --serial /dev/pts/4 --framebuffer fb0
--mode lockstep --processor-config pipeline.json`` (``comet-hil sim-dpu``; the default
processor is :func:`dpu_interfaces.sim.pipeline.from_config`).

Assumptions and limitations: in ``STANDBY`` no frame is processed; ``SetExposureMode`` and
``SetRoi`` are handed to the processor's optional ``apply_telecommand(msg)`` method if it has
one; the process ends on SIGTERM/SIGINT or when its link fails (exit status 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.links.registry import open_link, parse_can_spec
from dpu_interfaces.protocol import (
    DpuInterfaceError,
    DpuMode,
    Message,
    Ping,
    Pong,
    SetExposureMode,
    SetMode,
    SetRoi,
    Telemetry,
    TimeSync,
    TriggerExposure,
)
from dpu_interfaces.sim.framebuffer import FrameBufferError, SharedFrameBuffer

__all__ = ["FrameProcessor", "SimDpu", "load_processor_factory", "main"]

_log = logging.getLogger(__name__)


@runtime_checkable
class FrameProcessor(Protocol):
    """What the simulated camera + DPU pipeline offers the process."""

    def process(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> Telemetry: ...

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


class SimDpu:
    """The DPU's command loop, on any link and frame buffer (testable in one process)."""

    def __init__(
        self,
        link: DpuLink,
        framebuffer: SharedFrameBuffer,
        processor: FrameProcessor,
        mode: str = "lockstep",
        rate_hz: float = 10.0,
        frame_timeout_s: float = 1.0,
    ) -> None:
        if mode not in ("lockstep", "free"):
            raise ValueError(f"mode must be 'lockstep' or 'free', got {mode!r}")
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.link, self.fb, self.processor = link, framebuffer, processor
        self.timing, self.period_s = mode, 1.0 / rate_hz
        self.frame_timeout_s = frame_timeout_s
        self.dpu_mode = DpuMode.SEARCH
        self.clock_offset_ns = 0
        self.frames_processed = 0

    def now_ns(self) -> int:
        """The DPU clock: monotonic time shifted by the last ``TimeSync``."""
        return time.monotonic_ns() + self.clock_offset_ns

    def _expose(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> None:
        tm = self.processor.process(frame_id, image, t_mid_ns)
        self.link.send(dataclasses.replace(tm, mode=self.dpu_mode))
        self.frames_processed += 1

    def handle(self, msg: Message) -> None:
        if isinstance(msg, Ping):
            self.link.send(Pong(token=msg.token, t_ping_ns=msg.t_sent_ns, t_dpu_ns=self.now_ns()))
        elif isinstance(msg, TriggerExposure):
            if self.timing == "lockstep" and self.dpu_mode != DpuMode.STANDBY:
                _, image = self.fb.wait_for(msg.frame_id, self.frame_timeout_s)
                self._expose(msg.frame_id, image, msg.t_mid_ns)
        elif isinstance(msg, TimeSync):
            self.clock_offset_ns = msg.t_now_ns - time.monotonic_ns()
        elif isinstance(msg, SetMode):
            if msg.mode != self.dpu_mode and msg.mode == DpuMode.SEARCH:
                self.processor.reset()
            self.dpu_mode = msg.mode
        elif isinstance(msg, SetExposureMode | SetRoi):
            hook = getattr(self.processor, "apply_telecommand", None)
            if hook is not None:
                hook(msg)
        else:
            _log.warning("Ignoring %s: not a telecommand", type(msg).__name__)

    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set; raises the link's error if the link fails."""
        next_exposure = time.monotonic() + self.period_s
        while not stop.is_set():
            if self.timing == "free":
                wait = max(0.0, min(0.1, next_exposure - time.monotonic()))
            else:
                wait = 0.1
            msg = self.link.recv(wait)
            if msg is not None:
                try:
                    self.handle(msg)
                except FrameBufferError as err:
                    _log.warning("Trigger not served: %s", err)
            if self.timing == "free" and time.monotonic() >= next_exposure:
                next_exposure += self.period_s
                latest = self.fb.read()
                if latest is not None and self.dpu_mode != DpuMode.STANDBY:
                    self._expose(latest[0], latest[2], self.now_ns())


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="comet-hil sim-dpu", description=__doc__.splitlines()[0])
    link = p.add_mutually_exclusive_group(required=True)
    link.add_argument("--serial", metavar="PORT", help="serial port (e.g. /dev/pts/4)")
    link.add_argument("--can", metavar="INTERFACE:CHANNEL", help="python-can bus, e.g. "
                      "socketcan:can0 or serial:/dev/pts/4")
    p.add_argument("--framebuffer", metavar="NAME", required=True,
                   help="name of the shared-memory frame buffer the harness created")
    p.add_argument("--mode", choices=("lockstep", "free"), default="lockstep")
    p.add_argument("--rate-hz", type=float, default=10.0, help="frame rate in free mode")
    p.add_argument("--processor", default="dpu_interfaces.sim.pipeline:from_config",
                   metavar="MODULE:CALLABLE", help="factory of the FrameProcessor")
    p.add_argument("--processor-config", metavar="PATH", default=None,
                   help="passed to the factory as config_path= (the pipeline's JSON)")
    p.add_argument("--can-log", metavar="PATH", help="log CAN frames (.asc or .blf)")
    p.add_argument("--can-fd", action="store_true", help="CAN FD frames (64 bytes)")
    return p


def _open_dpu_link(args: argparse.Namespace) -> DpuLink:
    if args.serial is not None:
        return open_link("serial", port=args.serial)
    from dpu_interfaces.links.can_link import DPU_TO_HARNESS_ID, HARNESS_TO_DPU_ID

    interface, channel = parse_can_spec(args.can)
    return open_link("can", interface=interface, channel=channel, tx_id=DPU_TO_HARNESS_ID,
                     rx_id=HARNESS_TO_DPU_ID, fd=args.can_fd, log_path=args.can_log)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulated DPU until SIGTERM/SIGINT; 0 on a clean stop, 1 on a link failure."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="sim-dpu %(levelname)s %(message)s")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        factory = load_processor_factory(args.processor)
        fb = SharedFrameBuffer.attach(args.framebuffer)
    except (ValueError, FrameBufferError) as err:
        print(f"sim-dpu: {err}", file=sys.stderr)
        return 2
    try:
        with _open_dpu_link(args) as link:
            processor = (
                factory() if args.processor_config is None
                else factory(config_path=args.processor_config)
            )
            SimDpu(link, fb, processor, args.mode, args.rate_hz).run(stop)
    except DpuInterfaceError as err:
        print(f"sim-dpu: link failed: {err}", file=sys.stderr)
        return 1
    finally:
        fb.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
