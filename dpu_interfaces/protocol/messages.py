"""Message value types of the DPU wire protocol, and their big-endian payload bodies.

Each message is a frozen, slotted dataclass checked at the edge (its constructor), so a value
that cannot be put on the wire is refused where it is made, and bytes that do not describe a
valid message are refused in ``from_body``. Telemetry goes DPU → harness (CCSDS packet type TM),
telecommands harness → DPU (type TC). Byte tables are in ``dpu_interfaces/PROTOCOL.md``.

Assumptions and limitations:
- Floats are IEEE-754 big-endian; ``float32`` fields only round-trip values that are exactly
  representable in float32 (the constructor does not round). NaN and infinities are refused.
- Pixel coordinates are in the full-frame image (x right, y down, the OpenCV convention),
  in pixels; fluxes in DN summed over the object; times are integer nanoseconds of the loop
  clock (scenario epoch), exposure times integer microseconds.
- A telemetry packet holds at most ``MAX_LOCKED_STARS`` stars and ``MAX_NSOS`` NSOs, which keeps
  a packet under ISO-TP's 4095-byte limit on classic CAN.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass
from typing import ClassVar

from dpu_interfaces.protocol.errors import ProtocolError

__all__ = [
    "MAX_BODY_LEN",
    "MAX_LOCKED_STARS",
    "MAX_NSOS",
    "MESSAGE_TYPES",
    "CommandError",
    "DpuMode",
    "DpuState",
    "DpuStatus",
    "ErrorCode",
    "ExposureMode",
    "LockState",
    "NUCLEUS_LOCKS",
    "LockedStar",
    "Message",
    "Nso",
    "Ping",
    "Pong",
    "SetExposureMode",
    "SetMode",
    "SetRoi",
    "Telecommand",
    "Telemetry",
    "TimeSync",
    "TriggerExposure",
]

MAX_LOCKED_STARS = 100
MAX_NSOS = 32
_U32_MAX = 0xFFFF_FFFF
_I64_MIN, _I64_MAX = -(2**63), 2**63 - 1
_QUAT_NORM_TOL = 1e-6  # a valid quaternion must be unit to this tolerance


class DpuMode(enum.IntEnum):
    """Commanded DPU mode (one byte on the wire)."""

    STANDBY = 0  # no exposures processed
    SEARCH = 1  # lost-in-space: find stars and the comet from scratch
    TRACK = 2  # track with the prior attitude and the ROI


class LockState(enum.IntEnum):
    """What the DPU has locked on (one byte on the wire; PROTOCOL.md, "Lock state").

    Only NSO_LOCKED and FULL_LOCK mean a nucleus line of sight (:data:`NUCLEUS_LOCKS`); in
    4–6 the stars' lock is the telemetry's ``q_valid``.
    """

    NO_LOCK = 0
    STARS_LOCKED = 1  # attitude solved from stars, no comet
    NSO_LOCKED = 2  # nucleus tracked, attitude not solved
    FULL_LOCK = 3  # attitude solved and nucleus tracked
    COMA_ONLY = 4  # coma in view running off the field's edge, no nucleus (NSO = the blob)
    NSO_ACQUIRING = 5  # a nucleus seen, not yet confirmed (DPU mode acquisition)
    NSO_LOST = 6  # nucleus tracked until lately, missing now (DPU mode lost, coasting)


NUCLEUS_LOCKS = frozenset({LockState.NSO_LOCKED, LockState.FULL_LOCK})


class ExposureMode(enum.IntEnum):
    """Exposure control (one byte on the wire)."""

    AUTO = 0  # automatic shutter; exposure time and gain are the starting point
    FIXED = 1


def _check_u(name: str, value: int, bits: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < (1 << bits):
        raise ProtocolError(f"{name} must be an integer in [0, 2**{bits}), got {value!r}")


def _check_i64(name: str, value: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not _I64_MIN <= value <= _I64_MAX:
        raise ProtocolError(f"{name} must be a signed 64-bit integer, got {value!r}")


def _check_float(name: str, value: float, minimum: float | None = None) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ProtocolError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise ProtocolError(f"{name} must be >= {minimum}, got {value!r}")


def _check_f32(name: str, value: float, minimum: float | None = None) -> None:
    _check_float(name, value, minimum)
    if abs(value) > 3.4028234663852886e38:
        raise ProtocolError(f"{name} must fit a float32 (|x| <= 3.4e38), got {value!r}")


def _enum(cls: type[enum.IntEnum], value: int, name: str) -> enum.IntEnum:
    try:
        return cls(value)
    except ValueError as err:
        allowed = ", ".join(f"{m.value} ({m.name})" for m in cls)
        raise ProtocolError(f"{name} must be one of {allowed}, got {value!r}") from err


def _unpack(fmt: struct.Struct, body: bytes, what: str) -> tuple:
    if len(body) != fmt.size:
        raise ProtocolError(f"{what} body must be {fmt.size} bytes, got {len(body)}")
    return fmt.unpack(body)


@dataclass(frozen=True, slots=True)
class LockedStar:
    """A star the DPU has identified and centroided."""

    catalogue_id: int  # [-] Hipparcos number (u32)
    x_px: float  # [px] centroid column, float32
    y_px: float  # [px] centroid row, float32
    flux_dn: float  # [DN] integrated flux, float32, >= 0

    FORMAT: ClassVar[struct.Struct] = struct.Struct(">Ifff")

    def __post_init__(self) -> None:
        _check_u("LockedStar.catalogue_id", self.catalogue_id, 32)
        _check_f32("LockedStar.x_px", self.x_px)
        _check_f32("LockedStar.y_px", self.y_px)
        _check_f32("LockedStar.flux_dn", self.flux_dn, 0.0)


@dataclass(frozen=True, slots=True)
class Nso:
    """A non-stellar object (the comet): centre of brightness and its statistics."""

    x_px: float  # [px] centre-of-brightness column, float32
    y_px: float  # [px] centre-of-brightness row, float32
    flux_dn: float  # [DN] integrated flux, float32, >= 0
    size_px: float  # [px] equivalent radius, float32, >= 0
    snr: float  # [-] signal-to-noise ratio, float32, >= 0

    FORMAT: ClassVar[struct.Struct] = struct.Struct(">fffff")

    def __post_init__(self) -> None:
        _check_f32("Nso.x_px", self.x_px)
        _check_f32("Nso.y_px", self.y_px)
        _check_f32("Nso.flux_dn", self.flux_dn, 0.0)
        _check_f32("Nso.size_px", self.size_px, 0.0)
        _check_f32("Nso.snr", self.snr, 0.0)


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One DPU measurement, tied by ``frame_id`` to the frame that was shown."""

    frame_id: int  # [-] u32, the id of the displayed frame this exposure saw
    t_mid_ns: int  # [ns] exposure mid-time on the loop clock, i64
    exposure_time_us: int  # [us] u32
    gain_e_per_dn: float  # [e-/DN] ADC gain, float32, > 0
    mode: DpuMode
    lock_state: LockState
    q_CN: tuple[float, float, float, float]  # [-] Hamilton scalar-last [x, y, z, w], float64
    q_valid: bool
    stars: tuple[LockedStar, ...] = ()
    nsos: tuple[Nso, ...] = ()

    TYPE_ID: ClassVar[int] = 0x01
    IS_TELECOMMAND: ClassVar[bool] = False
    FIXED: ClassVar[struct.Struct] = struct.Struct(">IqIfBB4dBBB")

    def __post_init__(self) -> None:
        _check_u("Telemetry.frame_id", self.frame_id, 32)
        _check_i64("Telemetry.t_mid_ns", self.t_mid_ns)
        _check_u("Telemetry.exposure_time_us", self.exposure_time_us, 32)
        _check_f32("Telemetry.gain_e_per_dn", self.gain_e_per_dn, 0.0)
        object.__setattr__(self, "mode", _enum(DpuMode, self.mode, "Telemetry.mode"))
        object.__setattr__(
            self, "lock_state", _enum(LockState, self.lock_state, "Telemetry.lock_state")
        )
        q = tuple(self.q_CN)
        if len(q) != 4:
            raise ProtocolError(f"Telemetry.q_CN must have 4 components [x,y,z,w], got {q!r}")
        for i, c in enumerate(q):
            _check_float(f"Telemetry.q_CN[{i}]", c)
        object.__setattr__(self, "q_CN", tuple(float(c) for c in q))
        if not isinstance(self.q_valid, bool):
            raise ProtocolError(f"Telemetry.q_valid must be a bool, got {self.q_valid!r}")
        norm = math.sqrt(sum(c * c for c in q))
        if self.q_valid and abs(norm - 1.0) > _QUAT_NORM_TOL:
            raise ProtocolError(
                f"Telemetry.q_CN is flagged valid, so it must be a unit quaternion "
                f"(|q| within {_QUAT_NORM_TOL} of 1), got |q| = {norm!r}"
            )
        object.__setattr__(self, "stars", tuple(self.stars))
        object.__setattr__(self, "nsos", tuple(self.nsos))
        if len(self.stars) > MAX_LOCKED_STARS:
            raise ProtocolError(
                f"Telemetry holds at most {MAX_LOCKED_STARS} stars, got {len(self.stars)}"
            )
        if len(self.nsos) > MAX_NSOS:
            raise ProtocolError(f"Telemetry holds at most {MAX_NSOS} NSOs, got {len(self.nsos)}")
        if not all(isinstance(s, LockedStar) for s in self.stars):
            raise ProtocolError("Telemetry.stars must hold LockedStar values only")
        if not all(isinstance(n, Nso) for n in self.nsos):
            raise ProtocolError("Telemetry.nsos must hold Nso values only")

    @classmethod
    def body_length(cls, n_stars: int, n_nsos: int) -> int:
        """Body length in bytes for the given list lengths."""
        return cls.FIXED.size + n_stars * LockedStar.FORMAT.size + n_nsos * Nso.FORMAT.size

    def to_body(self) -> bytes:
        parts = [
            self.FIXED.pack(
                self.frame_id,
                self.t_mid_ns,
                self.exposure_time_us,
                self.gain_e_per_dn,
                int(self.mode),
                int(self.lock_state),
                *self.q_CN,
                int(self.q_valid),
                len(self.stars),
                len(self.nsos),
            )
        ]
        parts += [LockedStar.FORMAT.pack(*_astuple_star(s)) for s in self.stars]
        parts += [Nso.FORMAT.pack(n.x_px, n.y_px, n.flux_dn, n.size_px, n.snr) for n in self.nsos]
        return b"".join(parts)

    @classmethod
    def from_body(cls, body: bytes) -> Telemetry:
        if len(body) < cls.FIXED.size:
            raise ProtocolError(
                f"Telemetry body must be at least {cls.FIXED.size} bytes, got {len(body)}"
            )
        (frame_id, t_mid_ns, exp_us, gain, mode, lock, qx, qy, qz, qw, q_valid, n_s, n_n) = (
            cls.FIXED.unpack_from(body)
        )
        expected = cls.body_length(n_s, n_n)
        if len(body) != expected:
            raise ProtocolError(
                f"Telemetry body with {n_s} stars and {n_n} NSOs must be {expected} bytes, "
                f"got {len(body)}"
            )
        if q_valid not in (0, 1):
            raise ProtocolError(f"Telemetry q_valid byte must be 0 or 1, got {q_valid}")
        off = cls.FIXED.size
        stars = []
        for _ in range(n_s):
            stars.append(LockedStar(*LockedStar.FORMAT.unpack_from(body, off)))
            off += LockedStar.FORMAT.size
        nsos = []
        for _ in range(n_n):
            nsos.append(Nso(*Nso.FORMAT.unpack_from(body, off)))
            off += Nso.FORMAT.size
        return cls(
            frame_id=frame_id,
            t_mid_ns=t_mid_ns,
            exposure_time_us=exp_us,
            gain_e_per_dn=gain,
            mode=mode,
            lock_state=lock,
            q_CN=(qx, qy, qz, qw),
            q_valid=bool(q_valid),
            stars=tuple(stars),
            nsos=tuple(nsos),
        )


def _astuple_star(s: LockedStar) -> tuple[int, float, float, float]:
    return (s.catalogue_id, s.x_px, s.y_px, s.flux_dn)


@dataclass(frozen=True, slots=True)
class Pong:
    """The DPU's answer to a ``Ping``: echoes the token and the harness send time."""

    token: int  # [-] u32, copied from the Ping
    t_ping_ns: int  # [ns] the Ping's t_sent_ns, copied (round-trip time without clock sync)
    t_dpu_ns: int  # [ns] the DPU's clock when it answered (for clock-offset estimates)

    TYPE_ID: ClassVar[int] = 0x02
    IS_TELECOMMAND: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">Iqq")

    def __post_init__(self) -> None:
        _check_u("Pong.token", self.token, 32)
        _check_i64("Pong.t_ping_ns", self.t_ping_ns)
        _check_i64("Pong.t_dpu_ns", self.t_dpu_ns)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.token, self.t_ping_ns, self.t_dpu_ns)

    @classmethod
    def from_body(cls, body: bytes) -> Pong:
        return cls(*_unpack(cls.FORMAT, body, "Pong"))


@dataclass(frozen=True, slots=True)
class SetMode:
    """Telecommand: switch the DPU mode."""

    mode: DpuMode

    TYPE_ID: ClassVar[int] = 0x81
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">B")

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _enum(DpuMode, self.mode, "SetMode.mode"))

    def to_body(self) -> bytes:
        return self.FORMAT.pack(int(self.mode))

    @classmethod
    def from_body(cls, body: bytes) -> SetMode:
        return cls(*_unpack(cls.FORMAT, body, "SetMode"))


@dataclass(frozen=True, slots=True)
class SetExposureMode:
    """Telecommand: automatic or fixed exposure, with the (starting) exposure time and gain."""

    mode: ExposureMode
    exposure_time_us: int  # [us] u32
    gain_e_per_dn: float  # [e-/DN] float32, > 0

    TYPE_ID: ClassVar[int] = 0x82
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">BIf")

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _enum(ExposureMode, self.mode, "SetExposureMode.mode"))
        _check_u("SetExposureMode.exposure_time_us", self.exposure_time_us, 32)
        _check_f32("SetExposureMode.gain_e_per_dn", self.gain_e_per_dn, 0.0)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(int(self.mode), self.exposure_time_us, self.gain_e_per_dn)

    @classmethod
    def from_body(cls, body: bytes) -> SetExposureMode:
        return cls(*_unpack(cls.FORMAT, body, "SetExposureMode"))


@dataclass(frozen=True, slots=True)
class SetRoi:
    """Telecommand: region of interest read out and searched (full-frame pixel coordinates)."""

    x0_px: int  # [px] left column, u16
    y0_px: int  # [px] top row, u16
    width_px: int  # [px] u16, >= 1
    height_px: int  # [px] u16, >= 1

    TYPE_ID: ClassVar[int] = 0x83
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">HHHH")

    def __post_init__(self) -> None:
        for name in ("x0_px", "y0_px", "width_px", "height_px"):
            _check_u(f"SetRoi.{name}", getattr(self, name), 16)
        if self.width_px < 1 or self.height_px < 1:
            raise ProtocolError(
                f"SetRoi width and height must be >= 1 px, got {self.width_px}×{self.height_px}"
            )

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.x0_px, self.y0_px, self.width_px, self.height_px)

    @classmethod
    def from_body(cls, body: bytes) -> SetRoi:
        return cls(*_unpack(cls.FORMAT, body, "SetRoi"))


@dataclass(frozen=True, slots=True)
class TriggerExposure:
    """Telecommand (lock-step): expose the frame ``frame_id`` now on display, at ``t_mid_ns``."""

    frame_id: int  # [-] u32
    t_mid_ns: int  # [ns] exposure mid-time on the loop clock, i64

    TYPE_ID: ClassVar[int] = 0x84
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">Iq")

    def __post_init__(self) -> None:
        _check_u("TriggerExposure.frame_id", self.frame_id, 32)
        _check_i64("TriggerExposure.t_mid_ns", self.t_mid_ns)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.frame_id, self.t_mid_ns)

    @classmethod
    def from_body(cls, body: bytes) -> TriggerExposure:
        return cls(*_unpack(cls.FORMAT, body, "TriggerExposure"))


@dataclass(frozen=True, slots=True)
class Ping:
    """Telecommand: heartbeat; the DPU answers with a ``Pong`` carrying the same token."""

    token: int  # [-] u32
    t_sent_ns: int  # [ns] harness clock when sent, i64

    TYPE_ID: ClassVar[int] = 0x85
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">Iq")

    def __post_init__(self) -> None:
        _check_u("Ping.token", self.token, 32)
        _check_i64("Ping.t_sent_ns", self.t_sent_ns)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.token, self.t_sent_ns)

    @classmethod
    def from_body(cls, body: bytes) -> Ping:
        return cls(*_unpack(cls.FORMAT, body, "Ping"))


@dataclass(frozen=True, slots=True)
class TimeSync:
    """Telecommand: set the DPU clock so that "now" reads ``t_now_ns`` of the loop clock."""

    t_now_ns: int  # [ns] i64

    TYPE_ID: ClassVar[int] = 0x86
    IS_TELECOMMAND: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">q")

    def __post_init__(self) -> None:
        _check_i64("TimeSync.t_now_ns", self.t_now_ns)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.t_now_ns)

    @classmethod
    def from_body(cls, body: bytes) -> TimeSync:
        return cls(*_unpack(cls.FORMAT, body, "TimeSync"))


# -- DPU health: start-up handshake, busy heartbeat, restart detection, error status ---------
class DpuState(enum.IntEnum):
    """What the DPU process is doing (one byte on the wire)."""

    STARTING = 0  # link up, processor being built or warmed up: triggers are not served yet
    READY = 1  # processor built and warm, idle
    BUSY = 2  # processing a frame (the link thread still answers pings)


class ErrorCode(enum.IntEnum):
    """Why a telecommand was not carried out (one byte on the wire)."""

    INVALID_VALUE = 1  # a field is valid on the wire but not acceptable now (e.g. clock overflow)
    FRAME_UNAVAILABLE = 2  # the triggered frame never appeared in the frame buffer
    HANDLER_FAILED = 3  # the DPU's handler raised: logged on the DPU, the DPU carries on
    NOT_A_TELECOMMAND = 4  # a telemetry-type message arrived at the DPU


@dataclass(frozen=True, slots=True)
class DpuStatus:
    """The DPU's heartbeat: sent when its state changes and about once a second.

    ``boot_id`` is drawn afresh at every start of the DPU process, so a harness that sees it
    change knows the DPU restarted (its sequence count began again at 0) and rebases its
    sequence accounting instead of counting thousands of phantom drops.
    """

    boot_id: int  # [-] u32, constant for one run of the DPU process
    state: DpuState
    frames_processed: int  # [-] u32, since boot
    commands_rejected: int  # [-] u32, since boot (each one answered by a CommandError)

    TYPE_ID: ClassVar[int] = 0x03
    IS_TELECOMMAND: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">IBII")

    def __post_init__(self) -> None:
        _check_u("DpuStatus.boot_id", self.boot_id, 32)
        object.__setattr__(self, "state", _enum(DpuState, self.state, "DpuStatus.state"))
        _check_u("DpuStatus.frames_processed", self.frames_processed, 32)
        _check_u("DpuStatus.commands_rejected", self.commands_rejected, 32)

    def to_body(self) -> bytes:
        return self.FORMAT.pack(
            self.boot_id, int(self.state), self.frames_processed, self.commands_rejected
        )

    @classmethod
    def from_body(cls, body: bytes) -> DpuStatus:
        return cls(*_unpack(cls.FORMAT, body, "DpuStatus"))


@dataclass(frozen=True, slots=True)
class CommandError:
    """The DPU's answer to a telecommand it could not carry out (it never ends on one)."""

    rejected_seq_count: int  # [-] u16 (14 bits used): the telecommand's CCSDS sequence count
    rejected_type: int  # [-] u8: the telecommand's message type id
    code: ErrorCode

    TYPE_ID: ClassVar[int] = 0x04
    IS_TELECOMMAND: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct(">HBB")

    def __post_init__(self) -> None:
        _check_u("CommandError.rejected_seq_count", self.rejected_seq_count, 14)
        _check_u("CommandError.rejected_type", self.rejected_type, 8)
        object.__setattr__(self, "code", _enum(ErrorCode, self.code, "CommandError.code"))

    def to_body(self) -> bytes:
        return self.FORMAT.pack(self.rejected_seq_count, self.rejected_type, int(self.code))

    @classmethod
    def from_body(cls, body: bytes) -> CommandError:
        return cls(*_unpack(cls.FORMAT, body, "CommandError"))


Telecommand = SetMode | SetExposureMode | SetRoi | TriggerExposure | Ping | TimeSync
Message = Telemetry | Pong | DpuStatus | CommandError | Telecommand

# Every concrete message type, telemetry first: what a codec must be able to carry.
MESSAGE_TYPES: tuple[type, ...] = (
    Telemetry, Pong, DpuStatus, CommandError, SetMode, SetExposureMode, SetRoi,
    TriggerExposure, Ping, TimeSync,
)
MAX_BODY_LEN = Telemetry.body_length(MAX_LOCKED_STARS, MAX_NSOS)  # [bytes] the longest body
