"""The scaffolding every CCSDS KVN message reader shares (OEM 502.0, AEM 504.0).

One error type naming file and line, the ``KEYWORD = value`` grammar, keyword bookkeeping
(given twice, mandatory ones missing), CCSDS epochs (7.5.10 calendar and day-of-year
forms) on the time systems the harness reads, a segment's metadata times and epoch checks,
the exact seconds of epochs in the message's own time system, and the choice of segment
for a time. :mod:`harness.ccsds_oem` and :mod:`harness.ccsds_aem` keep only what differs:
their state machines, keywords and data records.

Assumptions and limitations: time systems UTC, TAI, TT, TDB, TCB, TCG and GPS (astropy.time;
GPS = TAI − 19 s); UTC after the last known leap second assumes no new one.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import date
from typing import Generic, NoReturn, Protocol, TypedDict, TypeVar

import numpy as np
from astropy import units as u
from astropy.time import Time, TimeDelta
from erfa import ErfaWarning
from numpy.typing import NDArray

__all__ = [
    "INERTIAL_FRAMES",
    "KV",
    "CcsdsFileError",
    "KvnMessage",
    "KvnSegment",
    "KvnScan",
    "SegmentBuilder",
    "SegmentFields",
    "exact_offsets_s",
    "future_utc_ok",
    "norm_name",
    "parse_ccsds_epochs",
    "require_keywords",
    "segment_at",
    "segment_epochs",
    "segment_meta_times",
    "store_keyword",
    "to_yday",
    "utc_to_tt",
]

# Frames whose axes are ICRF/EME2000 (to < 0.1"); GCRF is ICRF axes at the geocentre.
INERTIAL_FRAMES = ("ICRF", "ICRF1", "ICRF2", "ICRF3", "EME2000", "J2000", "GCRF")
_SCALES = {"UTC": "utc", "TAI": "tai", "TT": "tt", "TDB": "tdb", "TCB": "tcb", "TCG": "tcg"}
_GPS_MINUS_TAI_S = -19.0  # GPS time = TAI − 19 s (fixed since 1980)
KV = re.compile(r"^([A-Z_0-9]+)\s*=\s*(.*?)\s*$")
_EPOCH_YMD = re.compile(r"^(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)Z?$")
_EPOCH_DOY = re.compile(r"^(\d{4})-(\d{3})T(\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)Z?$")


class CcsdsFileError(ValueError):
    """A CCSDS message breaks the standard; the message names the file, line and keyword."""


class _Span(Protocol):
    t0_s: float
    t1_s: float


_S = TypeVar("_S", bound=_Span)


def segment_at(pieces: Sequence[_S], t_s: float, source: str) -> _S:
    """The segment whose useable span [t0_s, t1_s] holds ``t_s`` — the later one at a shared
    endpoint (CCSDS 502.0-B-3 5.2.4.4 / 504.0-B-2: segments are never interpolated across);
    a time outside every span is an error naming the file and the spans."""
    for piece in reversed(pieces):
        if piece.t0_s <= t_s <= piece.t1_s:
            return piece
    spans = ", ".join(f"[{p.t0_s!r}, {p.t1_s!r}]" for p in pieces)  # exact, not rounded
    raise ValueError(f"t = {t_s!r} s is outside every useable segment span of {source} ({spans} s)")


def exact_offsets_s(times: Time, t0: Time, time_system: str) -> NDArray[np.float64]:
    """Seconds of ``times`` after ``t0``, counted in the message's own TIME_SYSTEM and
    rounded to whole nanoseconds.

    In the file's scale a 1 200 s TDB segment is 1 200 s long (in TT it is 1199.9999996 s,
    so its last epoch could not be sampled), and rounding the float difference to the
    nanosecond makes an epoch written to ≤ 9 decimals land on the loop's integer-ns clock
    exactly (1199.9999999999957 s → 1200 s). Exact for spans under ~10⁶ s, where a
    float64 second has ulps below 0.2 ns.
    """
    system = time_system.strip().upper()
    scale = "tai" if system == "GPS" else _SCALES.get(system, "tt")
    with future_utc_ok():
        dt = getattr(times, scale) - getattr(t0, scale)
    return np.rint(np.asarray(dt.to_value(u.s), dtype=np.float64) * 1e9) / 1e9


def parse_ccsds_epochs(
    epochs: list[str], lines: list[int], time_system: str, where: str, ts_line: int
) -> Time:
    """CCSDS epochs (7.5.10: ``YYYY-MM-DDThh:mm:ss[.d…][Z]`` or ``YYYY-DDDThh:mm:ss…``) → TT.

    ``where`` is the file name for messages; ``lines`` the line of each epoch and
    ``ts_line`` the TIME_SYSTEM line.
    """
    system = time_system.strip()
    if system not in _SCALES and system != "GPS":
        case = " (prescribed values are upper case)" if system.upper() in (
            *_SCALES, "GPS") else ""
        raise CcsdsFileError(
            f"{where}:{ts_line}: TIME_SYSTEM must be one of "
            f"{', '.join([*_SCALES, 'GPS'])}, got {time_system!r}{case}"
        )
    ydays = [to_yday(e, where, n) for e, n in zip(epochs, lines, strict=True)]
    scale = "tai" if system == "GPS" else _SCALES[system]
    with future_utc_ok():
        t = Time(ydays, format="yday", scale=scale, precision=9)
        if system == "GPS":
            t = t - TimeDelta(_GPS_MINUS_TAI_S, format="sec")
        return t.tt


def utc_to_tt(epoch_utc: str) -> Time:
    """A UTC ISO-8601 time (``YYYY-MM-DDThh:mm:ss[.f]`` or day-of-year
    ``YYYY-DDDThh:mm:ss[.f]``, optional ``Z``) on the TT scale (future UTC: see
    :func:`future_utc_ok`); anything else is a ValueError that says which forms are read."""
    text = str(epoch_utc).strip()
    if not (_EPOCH_YMD.match(text) or _EPOCH_DOY.match(text)):
        raise ValueError(
            f"{epoch_utc!r} is not a UTC time of the form YYYY-MM-DDThh:mm:ss[.f] or "
            "YYYY-DDDThh:mm:ss[.f]"
        )
    try:
        yday = to_yday(text, "<utc>", 0)
    except CcsdsFileError as err:
        raise ValueError(str(err).split(": ", 1)[1]) from None
    with future_utc_ok():
        return Time(yday, format="yday", scale="utc", precision=9).tt


@contextmanager
def future_utc_ok() -> Iterator[None]:
    """Let UTC run past the last known leap second (ERFA's "dubious year" warning).

    A fly-by in 2030 has UTC epochs after the leap-second table; ERFA then uses the last
    TAI−UTC, i.e. assumes no new leap second, which is the best anyone can do today.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*dubious year", category=ErfaWarning)
        yield


def to_yday(epoch: str, where: str, line: int) -> str:
    """One CCSDS epoch as astropy's ``yday`` string, with its fields range-checked."""
    m = _EPOCH_YMD.match(epoch)
    try:
        if m:
            y, mo, d, hh, mm, ss = m.groups()
            doy = date(int(y), int(mo), int(d)).timetuple().tm_yday
        else:
            m = _EPOCH_DOY.match(epoch)
            if not m:
                raise ValueError("not YYYY-MM-DDThh:mm:ss or YYYY-DDDThh:mm:ss")
            y, doy_s, hh, mm, ss = m.groups()
            doy = int(doy_s)
            if not 1 <= doy <= (366 if _leap(int(y)) else 365):
                raise ValueError(f"day of year {doy} does not exist in {y}")
        if int(hh) > 23 or int(mm) > 59 or float(ss) >= 61:
            raise ValueError("hour, minute or second out of range")
    except ValueError as err:
        raise CcsdsFileError(
            f"{where}:{line}: epoch {epoch!r} is not a CCSDS time: {err}"
        ) from None
    return f"{y}:{doy:03d}:{hh}:{mm}:{ss}"


def _leap(y: int) -> bool:
    return y % 4 == 0 and (y % 100 != 0 or y % 400 == 0)


def norm_name(name: str) -> str:
    return " ".join(name.upper().replace("_", " ").split())


def store_keyword(
    d: dict[str, str], where: dict[str, int], key: str, value: str, src: str, n: int
) -> None:
    if key in d:
        raise CcsdsFileError(f"{src}:{n}: {key} given twice (first at line {where[key]})")
    if not value:
        raise CcsdsFileError(f"{src}:{n}: {key} has no value")
    d[key] = value
    where[key] = n


def require_keywords(
    d: Mapping[str, str],
    where: Mapping[str, int],
    keys: tuple[str, ...],
    src: str,
    n: int,
    what: str,
) -> None:
    missing = [k for k in keys if k not in d]
    if missing:
        raise CcsdsFileError(
            f"{src}:{n}: {what} ends without the mandatory "
            f"keyword{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
        )


class SegmentFields(TypedDict):
    """:class:`KvnSegment`'s fields, as :meth:`SegmentBuilder.segment_fields` gives them."""

    metadata: Mapping[str, str]
    meta_line: int
    comments: tuple[str, ...]
    epochs: tuple[str, ...]
    time: Time
    lines: NDArray[np.int64]
    useable: tuple[Time, Time]


class SegmentBuilder:
    """One segment while a message is scanned: its metadata keywords (with their lines),
    comments, and the epoch and line of each data record (a reader adds its values)."""

    def __init__(self, meta_line: int) -> None:
        self.meta_line = meta_line
        self.meta: dict[str, str] = {}
        self.meta_lines: dict[str, int] = {}
        self.comments: list[str] = []
        self.epochs: list[str] = []
        self.lines: list[int] = []

    def store_meta(self, key: str, value: str, src: str, n: int) -> None:
        """A metadata keyword; given twice or without a value is an error at line ``n``."""
        store_keyword(self.meta, self.meta_lines, key, value, src, n)

    def segment_fields(self, time: Time, meta_times: Mapping[str, Time]) -> SegmentFields:
        """The :class:`KvnSegment` fields of the segment scanned: its epochs are ``time``,
        its metadata times ``meta_times`` (:func:`segment_meta_times`); the useable span is
        USEABLE_START/STOP_TIME where given, else START/STOP_TIME (502.0 5.2.4.4, 504.0
        table 4-3)."""
        mt = meta_times
        return SegmentFields(
            metadata=dict(self.meta),
            meta_line=self.meta_line,
            comments=tuple(self.comments),
            epochs=tuple(self.epochs),
            time=time,
            lines=np.asarray(self.lines, dtype=np.int64),
            useable=(
                mt.get("USEABLE_START_TIME", mt["START_TIME"]),
                mt.get("USEABLE_STOP_TIME", mt["STOP_TIME"]),
            ),
        )


@dataclass(frozen=True, slots=True)
class KvnSegment:
    """What every segment holds: its metadata keywords, the line of its META_START, its
    comments, the data records' epochs as written, the epochs on the TT scale (``time``)
    and each record's line."""

    metadata: Mapping[str, str]
    meta_line: int
    comments: tuple[str, ...]
    epochs: tuple[str, ...]
    time: Time  # TT
    lines: NDArray[np.int64]  # file line of each data record
    useable: tuple[Time, Time]  # USEABLE_START/STOP_TIME, else START/STOP_TIME (TT)

    @property
    def time_system(self) -> str:
        return self.metadata["TIME_SYSTEM"]


_Seg = TypeVar("_Seg", bound=KvnSegment)


@dataclass(frozen=True, slots=True)
class KvnMessage(Generic[_Seg]):
    """A parsed message: ``version``, ``header`` keywords and ``segments``, from ``source``."""

    version: str
    header: Mapping[str, str]
    segments: tuple[_Seg, ...]
    source: str


_B = TypeVar("_B", bound=SegmentBuilder)


class KvnScan(Generic[_B]):
    """One pass over a KVN message's numbered lines: the section it is in (``state``), the
    version, the header keywords and one builder per segment. A reader writes :meth:`line`
    (one non-blank, stripped line) and :meth:`end` (the checks once the lines run out)."""

    def __init__(self, src: str) -> None:
        self.src = src
        self.state = "start"
        self.version = ""
        self.header: dict[str, str] = {}
        self.header_lines: dict[str, int] = {}
        self.builders: list[_B] = []

    def scan(self, lines: Iterable[tuple[int, str]]) -> None:
        for n, raw in lines:
            line = raw.strip()
            if line:  # blank lines carry nothing
                self.line(n, line)
        self.end()

    def line(self, n: int, line: str) -> None:
        raise NotImplementedError

    def end(self) -> None:
        raise NotImplementedError

    def fail(self, n: int, text: str) -> NoReturn:
        """Refuse the message at line ``n``: ``text`` says what was expected and what came."""
        raise CcsdsFileError(f"{self.src}:{n}: {text}")

    def add_comment(self, line: str) -> None:
        """A COMMENT line belongs to the open segment (header comments are not kept)."""
        if self.builders:
            self.builders[-1].comments.append(line[7:].strip())

    def store_header(self, key: str, value: str, n: int) -> None:
        store_keyword(self.header, self.header_lines, key, value, self.src, n)

    def require_header(self, keys: tuple[str, ...], n: int) -> None:
        require_keywords(self.header, self.header_lines, keys, self.src, n, "the header")


class _SegmentText(Protocol):
    meta: dict[str, str]
    meta_lines: dict[str, int]
    epochs: list[str]
    lines: list[int]


def segment_meta_times(b: _SegmentText, src: str) -> dict[str, Time]:
    """A segment's START/STOP/USEABLE_* metadata times, in its TIME_SYSTEM (OEM and AEM)."""
    names = ("START_TIME", "STOP_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME")
    keys = [k for k in names if k in b.meta]
    meta_t = parse_ccsds_epochs([b.meta[k] for k in keys], [b.meta_lines[k] for k in keys],
                                b.meta["TIME_SYSTEM"], src, b.meta_lines["TIME_SYSTEM"])
    return dict(zip(keys, meta_t, strict=True))


def segment_epochs(
    b: _SegmentText, mt: dict[str, Time], src: str, order_rule: str
) -> tuple[Time, NDArray[np.float64]]:
    """A segment's data epochs and their steps [s], checked to increase (``order_rule``: the
    standard's wording, with ``{later}``/``{earlier}``) and to lie in [START_TIME,
    STOP_TIME] (to 1 µs: epochs are compared after two string→time conversions)."""
    t = parse_ccsds_epochs(b.epochs, b.lines, b.meta["TIME_SYSTEM"], src,
                           b.meta_lines["TIME_SYSTEM"])
    ts = np.asarray((t - t[0]).to_value(u.s), dtype=np.float64)
    steps = np.diff(ts)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        rule = order_rule.format(later=b.epochs[k + 1], earlier=b.epochs[k])
        raise CcsdsFileError(f"{src}:{b.lines[k + 1]}: {rule} (line {b.lines[k]})")
    lo = float((mt["START_TIME"] - t[0]).to_value(u.s))
    hi = float((mt["STOP_TIME"] - t[0]).to_value(u.s))
    bad = np.flatnonzero((ts < lo - 1e-6) | (ts > hi + 1e-6))
    if bad.size:
        i = int(bad[0])
        raise CcsdsFileError(
            f"{src}:{b.lines[i]}: epoch {b.epochs[i]} lies outside the segment's "
            f"[START_TIME, STOP_TIME] = [{b.meta['START_TIME']}, {b.meta['STOP_TIME']}]"
        )
    return t, steps
