"""CAN backend: the codec's packets segmented with ISO-TP (ISO 15765-2, ``can-isotp``).

Any python-can ``Bus`` works (socketcan, pcan, kvaser, ``virtual`` in one process, ``serial``
across processes). Frames in both directions can be logged to a python-can log file
(``.asc``/``.blf``, by file suffix) that ``python -m can.player`` replays. Bus faults are
reported, not swallowed: an error frame is counted and logged, a bus-off error frame (SocketCAN
error class ``CAN_ERR_BUSOFF``) or a failing ``bus.send`` makes the next ``send``/``recv`` raise
``LinkOperationError`` — and then the link recovers by itself: after a back-off (0.1 s,
doubling to 2 s) it resets the ISO-TP stack and reopens the bus it opened (ISO 11898-1 bus-off
recovery is the controller's; a restart of the channel is what the host can do), and records
both as ``LinkStats.link_events``. A CAN FD frame on a classic link is refused (a classic
controller cannot receive one; accepting it would hide a misconfigured peer). Malformed frames
and ISO-TP errors are counted in ``LinkStats.transport_errors``, apart from lost packets.

Assumptions and limitations: normal 11-bit addressing, one arbitration id each way (defaults
``HARNESS_TO_DPU_ID``/``DPU_TO_HARNESS_ID``); classic CAN (8-byte frames, ISO-TP up to 4095
bytes) unless ``fd=True`` (64-byte frames); block size 0 and STmin 0, so the sender streams all
consecutive frames after one flow control.
"""

from __future__ import annotations

import logging
import struct
import threading
import time

import can
import isotp

from dpu_interfaces.codecs import DEFAULT_CODEC, Codec
from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.protocol import (
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
    ProtocolError,
    Received,
)

__all__ = ["CAN_ERR_BUSOFF", "DPU_TO_HARNESS_ID", "HARNESS_TO_DPU_ID", "CanLink"]

HARNESS_TO_DPU_ID = 0x6D0
DPU_TO_HARNESS_ID = 0x6D1
CAN_ERR_BUSOFF = 0x00000040  # linux/can/error.h: error class "bus off" in the error frame id
_BACKOFF_FIRST_S, _BACKOFF_MAX_S = 0.1, 2.0  # bus-off recovery back-off, doubling
_log = logging.getLogger(__name__)


class CanLink(DpuLink):
    """A DPU link over a python-can bus with ISO-TP segmentation."""

    def __init__(
        self,
        bus: can.BusABC | None = None,
        *,
        interface: str | None = None,
        channel: str | None = None,
        tx_id: int = HARNESS_TO_DPU_ID,
        rx_id: int = DPU_TO_HARNESS_ID,
        fd: bool = False,
        log_path: str | None = None,
        bus_kwargs: dict | None = None,
        codec: Codec | str = DEFAULT_CODEC,
    ) -> None:
        super().__init__(codec=codec)
        self._owns_bus = bus is None
        self._bus_args = (interface, channel, dict(bus_kwargs or {}))
        if bus is None:
            if interface is None or channel is None:
                raise LinkInitializationError(
                    "CanLink needs a bus, or an interface and a channel; got "
                    f"interface={interface!r}, channel={channel!r}"
                )
            try:
                bus = self._open_bus()
            except (can.CanError, OSError, ValueError, ImportError) as err:
                raise LinkInitializationError(
                    f"Could not open CAN interface {interface!r} channel {channel!r}: {err}"
                ) from err
        self.bus = bus
        self.fd = fd
        self.tx_id, self.rx_id = tx_id, rx_id
        self._fault: str | None = None
        self._fault_reported = False
        self._fault_t = 0.0
        self._backoff_s = _BACKOFF_FIRST_S
        self.fd_frames_refused = 0
        self._log_lock = threading.Lock()
        self._logger: can.Listener | None = None
        if log_path is not None:
            try:
                self._logger = can.Logger(log_path)
            except (OSError, ValueError) as err:
                raise LinkInitializationError(f"Cannot log CAN to {log_path!r}: {err}") from err
        self.error_frames = 0
        self.isotp_errors = 0
        self._last_isotp_error: Exception | None = None
        params = {
            "stmin": 0,
            "blocksize": 0,
            "tx_padding": 0,
            "blocking_send": True,
            "can_fd": fd,
            "tx_data_length": 64 if fd else 8,
            "rx_flowcontrol_timeout": 1000,
            "rx_consecutive_frame_timeout": 1000,
        }
        address = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=tx_id, rxid=rx_id)
        self._stack = isotp.TransportLayer(
            rxfn=self._rx_frame,
            txfn=self._tx_frame,
            address=address,
            error_handler=self._on_isotp_error,
            params=params,
            read_timeout=0.02,
        )
        self._stack.start()

    @classmethod
    def on_port(
        cls, port: str, *, role: str, codec: Codec | str = DEFAULT_CODEC,
        log_path: str | None = None,
    ) -> CanLink:
        """python-can's ``serial`` interface on the pty; the DPU end sends on the DPU's id."""
        ids = ((DPU_TO_HARNESS_ID, HARNESS_TO_DPU_ID) if role == "dpu"
               else (HARNESS_TO_DPU_ID, DPU_TO_HARNESS_ID))
        return cls(interface="serial", channel=port, tx_id=ids[0], rx_id=ids[1],
                   log_path=log_path, codec=codec)

    def _open_bus(self) -> can.BusABC:
        interface, channel, kwargs = self._bus_args
        return can.Bus(interface=interface, channel=channel, **kwargs)

    # -- CAN frame level (called from can-isotp's threads) --------------------------------
    def _log_frame(self, msg: can.Message) -> None:
        if self._logger is not None:
            with self._log_lock:
                self._logger.on_message_received(msg)

    def _rx_frame(self, timeout: float) -> isotp.CanMessage | None:
        try:
            msg = self.bus.recv(timeout)
        except (can.CanError, ValueError, struct.error, OSError) as err:
            # A malformed frame (e.g. a serial-CAN adapter resynchronising) is counted, not
            # fatal; bus-off arrives as an error frame or as the bus state.
            self.stats.transport_errors += 1
            _log.warning("CAN receive error on 0x%X: %s", self.rx_id, err)
            return None
        if msg is None:
            return None
        self._log_frame(msg)
        if msg.is_error_frame:
            self.error_frames += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self._set_fault(
                    f"CAN bus-off reported by an error frame (id {msg.arbitration_id:#x})"
                )
            _log.warning("CAN error frame, id 0x%X", msg.arbitration_id)
            return None
        if msg.arbitration_id != self.rx_id:
            return None
        if msg.is_fd and not self.fd:
            self.fd_frames_refused += 1
            self.stats.transport_errors += 1
            _log.warning("Refused a CAN FD frame (%d bytes) on the classic-CAN link 0x%X",
                         len(msg.data), self.rx_id)
            return None
        return isotp.CanMessage(
            arbitration_id=msg.arbitration_id,
            dlc=msg.dlc,
            data=bytes(msg.data),
            extended_id=msg.is_extended_id,
            is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch,
        )

    def _tx_frame(self, frame: isotp.CanMessage) -> None:
        msg = can.Message(
            arbitration_id=frame.arbitration_id,
            data=frame.data,
            is_extended_id=frame.is_extended_id,
            is_fd=frame.is_fd,
            bitrate_switch=frame.bitrate_switch,
            is_rx=False,
            # Monotonic, not epoch: python-can's serial interface packs the timestamp as u32
            # milliseconds, and both ends on one machine then share a clock in the logs.
            timestamp=time.monotonic(),
        )
        try:
            self.bus.send(msg, timeout=0.1)
        except (can.CanError, OSError, ValueError) as err:
            # Raising here would kill can-isotp's thread; the next send/recv raises instead.
            self._set_fault(f"CAN send failed: {err}")
            return
        self._log_frame(msg)

    def _on_isotp_error(self, error: Exception) -> None:
        self._last_isotp_error = error
        self.isotp_errors += 1
        self.stats.transport_errors += 1
        _log.warning("ISO-TP error on 0x%X: %s", self.rx_id, error)

    # -- DpuLink backend ------------------------------------------------------------------
    def _set_fault(self, why: str) -> None:
        if self._fault is None:
            self._fault, self._fault_reported = why, False
            self._fault_t = time.monotonic()
            self.stats.link_events.append(f"fault: {why}")

    def _raise_fault(self) -> None:
        try:
            state = getattr(self.bus, "state", can.BusState.ACTIVE)
        except (can.CanError, OSError, NotImplementedError):
            state = can.BusState.ACTIVE
        if state == can.BusState.ERROR and self._fault is None:
            self._set_fault("CAN controller is in the bus-off (ERROR) state")
        if self._fault is None:
            return
        if self._fault_reported and time.monotonic() >= self._fault_t + self._backoff_s:
            if self._recover():
                return
        self._fault_reported = True
        raise LinkOperationError(
            f"{self._fault}; recovering (next try in {self._backoff_s:.1f} s)"
        )

    def _recover(self) -> bool:
        """Reset the ISO-TP stack and reopen the bus we opened; False (and a longer back-off)
        if the bus cannot be reopened or is still bus-off."""
        waited = time.monotonic() - self._fault_t
        self._stack.stop()
        try:
            if self._owns_bus:
                try:
                    self.bus.shutdown()
                except (can.CanError, OSError):
                    pass
                self.bus = self._open_bus()
            ok = getattr(self.bus, "state", can.BusState.ACTIVE) != can.BusState.ERROR
        except (can.CanError, OSError, ValueError) as err:
            _log.warning("CAN bus reopen failed: %s", err)
            ok = False
        self._stack.reset()
        self._stack.start()
        if not ok:
            self._fault_t = time.monotonic()
            self._backoff_s = min(2 * self._backoff_s, _BACKOFF_MAX_S)
            return False
        event = f"recovered: {self._fault} (after {waited:.2f} s)"
        _log.warning("CAN link %s", event)
        self.stats.link_events.append(event)
        self._fault, self._fault_reported = None, False
        self._backoff_s = _BACKOFF_FIRST_S
        return True

    def _send_packet(self, packet: bytes, timeout: float) -> None:
        self._raise_fault()
        self._last_isotp_error = None
        try:
            self._stack.send(packet, send_timeout=timeout)
        except isotp.BlockingSendTimeout as err:
            self._stack.stop_sending()  # abort, or the stack stays waiting for flow control
            self._raise_fault()
            raise LinkTimeoutError(
                f"ISO-TP send of {len(packet)} bytes on 0x{self.tx_id:X} did not finish in "
                f"{timeout} s (no flow control from the peer?)"
            ) from err
        except isotp.BlockingSendFailure as err:
            self._stack.stop_sending()
            self._raise_fault()
            if isinstance(self._last_isotp_error, isotp.FlowControlTimeoutError):
                # The peer did not answer the first frame: it is not listening (gone, or not
                # yet up), which is a time-out of this send, not a failed link.
                raise LinkTimeoutError(
                    f"ISO-TP send of {len(packet)} bytes on 0x{self.tx_id:X}: no flow control "
                    f"from the peer within its time-out"
                ) from err
            raise LinkOperationError(f"ISO-TP send on 0x{self.tx_id:X} failed: {err}") from err

    def _recv_internal(self, timeout: float) -> Received | None:
        deadline = time.monotonic() + timeout
        while True:
            self._raise_fault()
            data = self._stack.recv(block=True, timeout=max(0.0, deadline - time.monotonic()))
            if data is not None:
                try:
                    return self.codec.decode(data)
                except ProtocolError as err:
                    self.stats.corrupt += 1
                    _log.warning("Dropped a corrupt packet on 0x%X: %s", self.rx_id, err)
            if time.monotonic() >= deadline:
                self._raise_fault()
                return None

    def _close_internal(self) -> None:
        self._stack.stop()
        if self._logger is not None:
            with self._log_lock:
                self._logger.stop()
        if self._owns_bus:
            self.bus.shutdown()
