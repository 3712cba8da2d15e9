"""CCSDS Attitude Ephemeris Messages (AEM, CCSDS 504.0-B-1 and 504.0-B-2), KVN notation.

:func:`read_aem` checks the message and :meth:`Aem.as_attitude_table` returns the attitude
of the body frame B relative to the inertial frame N as the harness's ``q_BN`` (Hamilton,
scalar last, ``dcm_BN = Rotation.from_quat(q_BN).as_matrix()``, gnc/frames.py), slerped
within each segment and never across one (504.0-B-2 4.2.4.8.3).

Conventions (504.0-B-2 annex F2): the quaternion "from A to B" is the rotation taking A's
basis vectors onto B's, ``Q1..Q3 = e sin(φ/2)``, ``QC = cos(φ/2)``, and the frame
transformation ``X_B = M_BA X_A`` with ``M_BA[0, 1] = 2(Q1 Q2 + Q3 QC)`` etc. That M_BA is
the *transpose* of scipy's (active, Hamilton) matrix of ``[Q1, Q2, Q3, QC]``. So with
A = N (inertial) and B = body, ``q_BN = [-Q1, -Q2, -Q3, QC]``; with A = body and B = N,
``q_BN = [Q1, Q2, Q3, QC]``. Version 1 adds QUATERNION_TYPE (FIRST: ``QC Q1 Q2 Q3``; LAST:
``Q1 Q2 Q3 QC``) and ATTITUDE_DIR (B2A: the quaternion is from B to A, so it is
conjugated first); version 2 dropped both (scalar last, A to B), and they are refused there.

Unit-norm tolerance: a record's quaternion may differ from unit norm by at most
``max(1e-6, Σᵢ ½·10^(−dᵢ))``, dᵢ the decimals component i is written with (exponent
included; a written zero is exact and adds nothing): rounding each component to its
printed precision moves |q| by at most the sum of the half-units (triangle inequality).
So the book's five-decimal examples pass (their norms are off by up to 3.4e-6) while a
quaternion written to 9 decimals must be unit to 1e-6. Anything beyond is refused naming
the line; nothing is silently normalised.

The scaffolding shared with the OEM reader (errors, keyword bookkeeping, epochs and time
systems, segment spans) is :mod:`harness.ccsds_kvn`.

Assumptions and limitations: KVN only; ATTITUDE_TYPE QUATERNION, QUATERNION/DERIVATIVE,
QUATERNION/RATE (v1) and QUATERNION/ANGVEL (v2) — the derivative/rate columns are checked
for count and finiteness but not used; Euler-angle and spin types are refused.
INTERPOLATION_METHOD is recorded, but the table always slerps (constant rate between
records, the geodesic on SO(3)); exactly one of REF_FRAME_A/B must have ICRF/EME2000 axes.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from harness import ccsds_kvn as kvn
from harness.text_file import read_text_lines

__all__ = [
    "Aem",
    "AemSegment",
    "AttitudeTable",
    "q_BN_from_ccsds",
    "read_aem",
]

_VERSIONS = ("1.0", "2.0")
_HEADER = {"1.0": ("CREATION_DATE", "ORIGINATOR"),
           "2.0": ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "CLASSIFICATION")}
_MANDATORY = {
    "1.0": ("OBJECT_NAME", "OBJECT_ID", "REF_FRAME_A", "REF_FRAME_B", "ATTITUDE_DIR",
            "TIME_SYSTEM", "START_TIME", "STOP_TIME", "ATTITUDE_TYPE"),
    "2.0": ("OBJECT_NAME", "OBJECT_ID", "REF_FRAME_A", "REF_FRAME_B", "TIME_SYSTEM",
            "START_TIME", "STOP_TIME", "ATTITUDE_TYPE"),
}
_OPTIONAL = {
    "1.0": ("CENTER_NAME", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "QUATERNION_TYPE",
            "EULER_ROT_SEQ", "RATE_FRAME", "INTERPOLATION_METHOD", "INTERPOLATION_DEGREE"),
    "2.0": ("CENTER_NAME", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "EULER_ROT_SEQ",
            "ANGVEL_FRAME", "INTERPOLATION_METHOD", "INTERPOLATION_DEGREE"),
}
# Data columns after the epoch, per ATTITUDE_TYPE (504.0-B-1 table 4-4, 504.0-B-2 table 4-4).
_COLUMNS = {
    "1.0": {"QUATERNION": 4, "QUATERNION/DERIVATIVE": 8, "QUATERNION/RATE": 7},
    "2.0": {"QUATERNION": 4, "QUATERNION/DERIVATIVE": 8, "QUATERNION/ANGVEL": 7},
}
_NORM_TOL_FLOOR = 1e-6
_NUMBER = re.compile(r"^[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?$")


@dataclass(frozen=True, slots=True)
class AemSegment(kvn.KvnSegment):
    """A metadata block and its records; ``q_A2B`` scalar last, as the file means it."""

    q_A2B: NDArray[np.float64]  # (n, 4) [Q1, Q2, Q3, QC]

    @property
    def ref_frames(self) -> tuple[str, str]:
        """(REF_FRAME_A, REF_FRAME_B): the quaternions are "from A to B"."""
        return self.metadata["REF_FRAME_A"], self.metadata["REF_FRAME_B"]


@dataclass(frozen=True, slots=True)
class _Piece:
    t0_s: float
    t1_s: float
    slerp: Slerp


@dataclass(frozen=True, slots=True)
class AttitudeTable:
    """``q_BN`` (n, 4) at ``t_s`` (n,) [s from the epoch], slerped within each segment."""

    t_s: NDArray[np.float64]
    q_BN: NDArray[np.float64]
    source: str = "<memory>"
    pieces: tuple[_Piece, ...] = ()

    def q_at(self, t_s: float) -> NDArray[np.float64]:
        """The attitude quaternion q_BN at ``t_s`` (the later segment at a shared endpoint)."""
        piece = kvn.segment_at(self.pieces, t_s, self.source)
        return np.asarray(piece.slerp([t_s]).as_quat()[0])


@dataclass(frozen=True, slots=True)
class Aem(kvn.KvnMessage[AemSegment]):
    """A parsed AEM: ``version``, ``header`` keywords and ``segments``."""

    def as_attitude_table(self, epoch: str | None = None) -> AttitudeTable:
        """Body attitude wrt the inertial frame; seconds from ``epoch`` (UTC ISO-8601) or,
        if None, from the first record."""
        t0 = self.segments[0].time[0] if epoch is None else kvn.utc_to_tt(epoch)
        ts, qs, pieces = [], [], []
        for seg in self.segments:
            frame_a, frame_b = seg.ref_frames
            a_inertial = kvn.norm_name(frame_a) in kvn.INERTIAL_FRAMES
            b_inertial = kvn.norm_name(frame_b) in kvn.INERTIAL_FRAMES
            if a_inertial == b_inertial:
                raise kvn.CcsdsFileError(
                    f"{self.source}:{seg.meta_line}: exactly one of REF_FRAME_A "
                    f"({frame_a!r}) and REF_FRAME_B ({frame_b!r}) must be "
                    f"inertial ({', '.join(kvn.INERTIAL_FRAMES)})"
                )
            if len(seg.epochs) < 2:
                raise kvn.CcsdsFileError(
                    f"{self.source}:{seg.meta_line}: slerp needs at least 2 records per "
                    f"segment, got {len(seg.epochs)}"
                )
            q = q_BN_from_ccsds(seg.q_A2B, inertial_is_a=a_inertial)
            system = seg.time_system
            t = kvn.exact_offsets_s(seg.time, t0, system)
            t_lo, t_hi = (float(kvn.exact_offsets_s(x, t0, system)) for x in seg.useable)
            pieces.append(_Piece(t_lo, t_hi, Slerp(t, Rotation.from_quat(q))))
            ts.append(t)
            qs.append(q)
        return AttitudeTable(np.concatenate(ts), np.concatenate(qs), self.source, tuple(pieces))


def q_BN_from_ccsds(q_A2B: ArrayLike, inertial_is_a: bool) -> NDArray[np.float64]:
    """Harness ``q_BN`` from CCSDS "A to B" quaternions ``[Q1, Q2, Q3, QC]`` (annex F2).

    ``M_BA`` of annex F2.1 is the transpose of scipy's matrix of the same components, so
    q_BN is the conjugate when A is the inertial frame, and the quaternion itself when B is.
    """
    q = np.array(q_A2B, dtype=np.float64)
    if inertial_is_a:
        q[..., :3] *= -1.0
    return q


def read_aem(path: str | Path) -> Aem:
    """Read and check a KVN AEM; breaches of the standard raise
    :class:`~harness.ccsds_kvn.CcsdsFileError`."""
    p = Path(path)
    return _parse(read_text_lines(p, kvn.CcsdsFileError, "AEM"), str(p))


def _half_unit(cell: str) -> float:
    """Half a unit in the last written digit of a decimal number (``0.56748`` → 5e-6)."""
    m = _NUMBER.match(cell)
    if not m or float(cell) == 0.0:
        return 0.0  # a written zero ("0.0") is exact and says nothing about the precision
    decimals = len(m.group(2) or "")
    return 0.5 * 10.0 ** (int(m.group(3) or 0) - decimals)


class _Builder(kvn.SegmentBuilder):
    def __init__(self, meta_line: int) -> None:
        super().__init__(meta_line)
        self.q: list[list[float]] = []


def _parse(lines: list[str], src: str) -> Aem:
    scan = _AemScan(src)
    scan.scan(enumerate(lines, start=1))
    segments = tuple(_finish(b, src) for b in scan.builders)
    for a, b in zip(segments, segments[1:], strict=False):
        if a.useable[1] > b.useable[0]:
            raise kvn.CcsdsFileError(
                f"{src}:{b.meta_line}: this segment's useable span starts before the previous "
                f"one (line {a.meta_line}) ends (504.0-B-2 table 4-3, USEABLE_START_TIME)"
            )
    return Aem(scan.version, scan.header, segments, src)


class _AemScan(kvn.KvnScan[_Builder]):
    """The AEM's sections: start → header → (meta → meta_done → data_start → data →
    between)…"""

    def line(self, n: int, line: str) -> None:
        if line.split(None, 1)[0] == "COMMENT":
            if self.state not in ("header", "meta", "data_start"):
                self.fail(
                    n,
                    "COMMENT is allowed only at the start of the header, metadata "
                    "or data section (504.0-B-2 6.10)",
                )
            self.add_comment(line)
            return
        m = kvn.KV.match(line)
        if self.state == "start":
            if not m or m.group(1) != "CCSDS_AEM_VERS" or m.group(2) not in _VERSIONS:
                self.fail(
                    n, f"an AEM must begin with 'CCSDS_AEM_VERS = 1.0' or '= 2.0', got {line!r}"
                )
            self.version = m.group(2)
            self.state = "header"
        elif line == "META_START":
            self._meta_start(n)
        elif self.state == "header":
            allowed = _HEADER[self.version]
            if not m or m.group(1) not in allowed:
                self.fail(
                    n,
                    f"expected an AEM {self.version} header keyword "
                    f"({', '.join(allowed)}) or META_START, got {line!r}",
                )
            self.store_header(m.group(1), m.group(2), n)
        elif not self.builders or self.state == "between":
            self.fail(n, f"expected META_START, got {line!r}")
        elif self.state == "meta":
            self._meta(n, line, m, self.builders[-1])
        else:
            self._data(n, line, self.builders[-1])

    def end(self) -> None:
        if self.state != "between":
            raise kvn.CcsdsFileError(
                f"{self.src}: the AEM ends inside a {self.state} section (expected ... "
                "DATA_STOP at the end)"
            )

    def _meta_start(self, n: int) -> None:
        if self.state == "header":
            self.require_header(_HEADER[self.version][:2], n)
        elif self.state != "between":
            self.fail(n, f"META_START inside an open {self.state} section")
        self.builders.append(_Builder(n))
        self.state = "meta"

    def _meta(self, n: int, line: str, m: re.Match[str] | None, cur: _Builder) -> None:
        version = self.version
        if line == "META_STOP":
            _check_meta(cur, version, self.src, n)
            self.state = "meta_done"
        elif not m or m.group(1) not in _MANDATORY[version] + _OPTIONAL[version]:
            hint = (
                " (version 2.0 fixed the order to scalar last, A to B)"
                if m and m.group(1) in ("QUATERNION_TYPE", "ATTITUDE_DIR")
                else ""
            )
            self.fail(n, f"{line!r} is not an AEM {version} metadata keyword{hint}")
        else:
            cur.store_meta(m.group(1), m.group(2), self.src, n)

    def _data(self, n: int, line: str, cur: _Builder) -> None:
        if self.state == "meta_done":
            if line != "DATA_START":
                self.fail(n, f"expected DATA_START after META_STOP, got {line!r}")
            self.state = "data_start"
        elif line == "DATA_STOP":
            if not cur.epochs:
                self.fail(n, "the data section has no records")
            self.state = "between"
        else:
            _record(cur, self.version, line, self.src, n)
            self.state = "data"


def _check_meta(b: _Builder, version: str, src: str, n: int) -> None:
    missing = [k for k in _MANDATORY[version] if k not in b.meta]
    kind = b.meta.get("ATTITUDE_TYPE", "").upper()
    if version == "1.0" and kind.startswith("QUATERNION") and "QUATERNION_TYPE" not in b.meta:
        missing.append("QUATERNION_TYPE")
    if "INTERPOLATION_METHOD" in b.meta and "INTERPOLATION_DEGREE" not in b.meta:
        missing.append("INTERPOLATION_DEGREE")
    if missing:
        raise kvn.CcsdsFileError(
            f"{src}:{n}: the metadata block opened at line {b.meta_line} ends without the "
            f"mandatory keyword{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
        )
    if kind not in _COLUMNS[version]:
        raise kvn.CcsdsFileError(
            f"{src}:{b.meta_lines['ATTITUDE_TYPE']}: ATTITUDE_TYPE must be one of "
            f"{', '.join(_COLUMNS[version])} (quaternion types only), got "
            f"{b.meta['ATTITUDE_TYPE']!r}"
        )
    choices = (("QUATERNION_TYPE", ("FIRST", "LAST")), ("ATTITUDE_DIR", ("A2B", "B2A")))
    for key, allowed in choices:
        if key in b.meta and b.meta[key].upper() not in allowed:
            raise kvn.CcsdsFileError(
                f"{src}:{b.meta_lines[key]}: {key} must be {' or '.join(allowed)}, "
                f"got {b.meta[key]!r}"
            )


def _record(b: _Builder, version: str, line: str, src: str, n: int) -> None:
    cells = line.split()
    kind = b.meta["ATTITUDE_TYPE"].upper()
    want = _COLUMNS[version][kind]
    if len(cells) != want + 1:
        raise kvn.CcsdsFileError(
            f"{src}:{n}: an {kind} record holds an epoch and {want} numbers, "
            f"got {len(cells)} fields: {line!r}"
        )
    try:
        vals = [float(c) for c in cells[1:]]
    except ValueError:
        raise kvn.CcsdsFileError(f"{src}:{n}: a field is not a number: {line!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise kvn.CcsdsFileError(f"{src}:{n}: a field is not finite: {line!r}")
    q = vals[:4]
    if b.meta.get("QUATERNION_TYPE", "LAST").upper() == "FIRST":
        q = [q[1], q[2], q[3], q[0]]
    norm = math.sqrt(sum(c * c for c in q))
    tol = max(_NORM_TOL_FLOOR, sum(_half_unit(c) for c in cells[1:5]))
    if abs(norm - 1.0) > tol:
        raise kvn.CcsdsFileError(
            f"{src}:{n}: the quaternion {cells[1:5]} has norm {norm:.9g}; a rotation "
            f"quaternion must be unit to within {tol:.2g} (its written precision)"
        )
    if b.meta.get("ATTITUDE_DIR", "A2B").upper() == "B2A":
        q = [-q[0], -q[1], -q[2], q[3]]  # the inverse rotation: from B to A → from A to B
    b.epochs.append(cells[0])
    b.q.append(q)
    b.lines.append(n)


def _finish(b: _Builder, src: str) -> AemSegment:
    mt = kvn.segment_meta_times(b, src)
    t, _ = kvn.segment_epochs(b, mt, src, "epochs must increase and not repeat within a segment "
                          "(4.2.4.8.1); {later} follows {earlier}")
    return AemSegment(
        **b.segment_fields(t, mt),
        q_A2B=np.asarray(b.q, dtype=np.float64),
    )
