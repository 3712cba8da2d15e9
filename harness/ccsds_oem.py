"""CCSDS Orbit Ephemeris Messages (OEM, CCSDS 502.0-B-2 and 502.0-B-3), KVN notation.

An OEM holds one or more segments, each a metadata block (``META_START`` … ``META_STOP``)
followed by ephemeris lines ``epoch x y z vx vy vz [ax ay az]`` in km, km/s, km/s² and an
optional covariance block. :func:`read_oem` checks the message against the standard and
:meth:`Oem.as_trajectory` turns it into the harness's :class:`Trajectory` (seconds from a
scenario epoch), interpolating each segment on its own with the method its metadata
recommends (``INTERPOLATION`` / ``INTERPOLATION_DEGREE``: HERMITE, LAGRANGE or LINEAR).

Rules enforced, with the clause of 502.0-B-3 they come from; every error names the file,
the line and the keyword or value:

- the first line is ``CCSDS_OEM_VERS`` (1.0, 2.0 or 3.0); mandatory header and metadata
  keywords present (tables 5-2, 5-3), no unknown keywords (5.2.3.2);
  ``INTERPOLATION_DEGREE`` present when ``INTERPOLATION`` is (table 5-3);
- within a segment, epochs increase strictly and lie in [START_TIME, STOP_TIME]
  (table 5-3); useable spans of consecutive segments do not overlap (5.2.4.4);
  one TIME_SYSTEM for the whole message (5.2.4.5);
- a new metadata block is a discontinuity: no interpolation across it (5.2.4.6);
- each segment has enough lines for its interpolation method (5.2.4.7), checked by
  ``as_trajectory`` (a file that cannot be interpolated can still be read and inspected).

The gap rule (our reading, not the book's words): 5.2.4.6 and the OCM's 6.2.5.7 say a
discontinuity or a gap "across which interpolation should not be performed" is marked by a
new metadata block. So a step between consecutive ephemeris lines that is more than
``max_step_ratio`` (default 10) times the larger of its neighbouring steps is a gap that
needed its own segment, and is refused. Smoothly varying steps (dense sampling near closest
approach) pass; a sudden jump does not. The book's own annex examples elide records
("< intervening data records omitted here >"), so they are read with
``max_step_ratio=None``. Ephemeris lines after a covariance block without a new
``META_START`` are refused too.

Why not the ``oem`` package (PyPI, B. Sease): it reads v1-v3 KVN and XML well, but its
errors name neither the line nor, for data, the value ("Malformed data section."), and the
harness must point a user at the offending line. This parser is hand-written for that; the
tests cross-check its values against ``oem``.

The scaffolding shared with the AEM reader (errors, keyword bookkeeping, epochs and time
systems, segment spans) is :mod:`harness.ccsds_kvn`.

NDM/XML messages (CCSDS 505.0-B) are read as the KVN lines they stand for
(:mod:`harness.ccsds_oem_xml`), so the same rules apply and errors name the XML line.

Assumptions and limitations: Time systems UTC, TAI, TT, TDB, TCB, TCG
and GPS (astropy.time; GPS = TAI − 19 s); UT1, MET, MRT and SCLK are refused. UTC
after the last known leap second assumes no new one (ERFA's "dubious year" is silenced). Trajectory
seconds are TT (SI) seconds from the epoch. Covariances are parsed and kept, not used.
``as_trajectory`` accepts only frames with ICRF/EME2000 axes and, unless told the centre,
refuses the Sun, planets, Moon and barycentres as centres: the harness needs positions
relative to the nucleus.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from astropy.time import Time
from numpy.typing import NDArray
from scipy.interpolate import BarycentricInterpolator, KroghInterpolator

from gnc.trajectory import hermite_interpolate
from harness.ccsds_kvn import (
    INERTIAL_FRAMES,
    KV,
    CcsdsFileError,
    KvnMessage,
    KvnScan,
    KvnSegment,
    SegmentBuilder,
    exact_offsets_s,
    future_utc_ok,
    norm_name,
    parse_ccsds_epochs,
    require_keywords,
    segment_at,
    segment_epochs,
    segment_meta_times,
    to_yday,
    utc_to_tt,
)
from harness.ccsds_oem_xml import is_xml, xml_oem_lines
from harness.text_file import read_text_lines
from harness.trajectory_csv import Trajectory

__all__ = [
    "CcsdsFileError",
    "Oem",
    "OemCovariance",
    "OemSegment",
    "OemTrajectory",
    "parse_ccsds_epochs",
    "exact_offsets_s",
    "future_utc_ok",
    "read_oem",
    "utc_to_tt",
]

_VERSIONS = ("1.0", "2.0", "3.0")
_HEADER_MANDATORY = ("CREATION_DATE", "ORIGINATOR")
_HEADER_OPTIONAL = ("MESSAGE_ID", "CLASSIFICATION")
_META_MANDATORY = (
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME",
    "TIME_SYSTEM",
    "START_TIME",
    "STOP_TIME",
)
_META_OPTIONAL = (
    "REF_FRAME_EPOCH",
    "USEABLE_START_TIME",
    "USEABLE_STOP_TIME",
    "INTERPOLATION",
    "INTERPOLATION_DEGREE",
)
_METHODS = ("HERMITE", "LAGRANGE", "LINEAR")
_NOT_A_NUCLEUS = (
    "SUN",
    "SOLAR SYSTEM BARYCENTER",
    "MERCURY",
    "VENUS",
    "EARTH",
    "MOON",
    "MARS",
    "JUPITER",
    "SATURN",
    "URANUS",
    "NEPTUNE",
    "PLUTO",
)




@dataclass(frozen=True, slots=True)
class OemCovariance:
    """One 6×6 covariance matrix [km², km²/s, km²/s²] of a segment's covariance block."""

    epoch: str
    frame: str | None  # COV_REF_FRAME; None: the segment's REF_FRAME
    matrix: NDArray[np.float64]
    line: int


@dataclass(frozen=True, slots=True)
class OemSegment(KvnSegment):
    """A metadata block and its ephemeris lines; ``time`` is the epochs on the TT scale."""

    meta_times: Mapping[str, Time]  # START/STOP/USEABLE_* times (TT) of the metadata
    r_km: NDArray[np.float64]  # (n, 3)
    v_km_s: NDArray[np.float64]  # (n, 3)
    a_km_s2: NDArray[np.float64]  # (n, 3); NaN where a line carries no accelerations
    covariances: tuple[OemCovariance, ...]

    @property
    def center_name(self) -> str:
        return self.metadata["CENTER_NAME"]

    @property
    def ref_frame(self) -> str:
        return self.metadata["REF_FRAME"]

    @property
    def interpolation(self) -> str | None:
        m = self.metadata.get("INTERPOLATION")
        return m.upper() if m else None

    @property
    def interpolation_degree(self) -> int | None:
        d = self.metadata.get("INTERPOLATION_DEGREE")
        return int(d) if d else None


@dataclass(frozen=True, slots=True)
class _Piece:
    """One segment ready to interpolate: nodes in scenario seconds and its useable window."""

    t0_s: float
    t1_s: float
    t_s: NDArray[np.float64]
    r_km: NDArray[np.float64]
    v_km_s: NDArray[np.float64]
    method: str  # HERMITE, LAGRANGE or LINEAR
    nodes: int  # interpolation window size

    def state(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = len(self.t_s)
        k = int(np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, n - 2))
        if self.method == "LINEAR":
            f = (t - self.t_s[k]) / (self.t_s[k + 1] - self.t_s[k])
            return (
                (1 - f) * self.r_km[k] + f * self.r_km[k + 1],
                (1 - f) * self.v_km_s[k] + f * self.v_km_s[k + 1],
            )
        if self.method == "HERMITE" and self.nodes == 2:
            r, v = hermite_interpolate(
                t, self.t_s[k : k + 2], self.r_km[k : k + 2], self.v_km_s[k : k + 2]
            )
            return np.asarray(r), np.asarray(v)
        i0 = int(np.clip(k - (self.nodes // 2 - 1), 0, n - self.nodes))
        sl = slice(i0, i0 + self.nodes)
        tc = 0.5 * (self.t_s[sl][0] + self.t_s[sl][-1])
        h = 0.5 * (self.t_s[sl][-1] - self.t_s[sl][0])
        x = (self.t_s[sl] - tc) / h  # scaled to [-1, 1] to keep the polynomial well conditioned
        xq = (t - tc) / h
        if self.method == "LAGRANGE":
            r = BarycentricInterpolator(x, self.r_km[sl], axis=0)(xq)
            v = BarycentricInterpolator(x, self.v_km_s[sl], axis=0)(xq)
            return np.asarray(r), np.asarray(v)
        # Hermite through positions and velocities: a Krogh interpolator with each node
        # repeated takes the derivative at the repeat (scipy KroghInterpolator docs).
        xi = np.repeat(x, 2)
        yi = np.empty((2 * self.nodes, 3))
        yi[0::2] = self.r_km[sl]
        yi[1::2] = self.v_km_s[sl] * h
        d = KroghInterpolator(xi, yi, axis=0).derivatives(xq, der=2)
        return np.asarray(d[0]), np.asarray(d[1] / h)










@dataclass(frozen=True, slots=True)
class OemTrajectory(Trajectory):
    """A :class:`Trajectory` made of independent segments (never interpolated across).

    ``t_s``/``r_BN_N_km``/``v_BN_N_km_s`` are all segments' records back to back (an epoch
    may repeat at a segment boundary, 5.2.4.4); :meth:`state_at` picks the segment whose
    useable span holds ``t_s`` (the later one at a shared endpoint) and interpolates in it.
    """

    pieces: tuple[_Piece, ...] = ()

    def state_at(self, t_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position [km] and velocity [km/s] at ``t_s`` [s from the epoch]."""
        return segment_at(self.pieces, t_s, self.source).state(t_s)


@dataclass(frozen=True, slots=True)
class Oem(KvnMessage[OemSegment]):
    """A parsed OEM: ``version``, ``header`` keywords and ``segments``."""

    def as_trajectory(self, epoch: str | None = None, center: str | None = None) -> OemTrajectory:
        """The spacecraft's states relative to the segments' centre, as seconds from ``epoch``.

        ``epoch``: a UTC ISO-8601 time; None: the first segment's first ephemeris epoch.
        ``center``: the CENTER_NAME the caller expects (compared ignoring case and
        blanks/underscores); None accepts any centre that is not the Sun, a planet, the Moon
        or a barycentre, since the harness reads the result as nucleus-relative.
        """
        for seg in self.segments:
            where = f"{self.source}:{seg.meta_line}"
            if norm_name(seg.ref_frame) not in INERTIAL_FRAMES:
                raise CcsdsFileError(
                    f"{where}: REF_FRAME must have ICRF/EME2000 axes "
                    f"({', '.join(INERTIAL_FRAMES)}), got {seg.ref_frame!r}"
                )
            c = norm_name(seg.center_name)
            if center is not None and c != norm_name(center):
                raise CcsdsFileError(
                    f"{where}: CENTER_NAME must be {center!r}, got {seg.center_name!r}"
                )
            if center is None and (c in _NOT_A_NUCLEUS or c.endswith(" BARYCENTER")):
                raise CcsdsFileError(
                    f"{where}: CENTER_NAME {seg.center_name!r} is not a comet nucleus; the "
                    "harness needs nucleus-relative states (pass center= to accept it)"
                )
        t0 = (
            self.segments[0].time[0]
            if epoch is None
            else utc_to_tt(epoch)
        )
        pieces = []
        system = self.segments[0].time_system
        for seg in self.segments:
            start, stop = seg.useable
            t = exact_offsets_s(seg.time, t0, system)
            method = seg.interpolation or "HERMITE"
            nodes = _nodes_needed(method, seg.interpolation_degree)
            if len(seg.epochs) < nodes:
                raise CcsdsFileError(
                    f"{self.source}:{seg.meta_line}: the segment has {len(seg.epochs)} "
                    f"ephemeris line(s); {method} interpolation of degree "
                    f"{seg.interpolation_degree} needs at least {nodes} (5.2.4.7)"
                )
            pieces.append(
                _Piece(
                    t0_s=float(exact_offsets_s(start, t0, system)),
                    t1_s=float(exact_offsets_s(stop, t0, system)),
                    t_s=t,
                    r_km=seg.r_km,
                    v_km_s=seg.v_km_s,
                    method=method,
                    nodes=nodes,
                )
            )
        return OemTrajectory(
            t_s=np.concatenate([p.t_s for p in pieces]),
            r_BN_N_km=np.concatenate([p.r_km for p in pieces]),
            v_BN_N_km_s=np.concatenate([p.v_km_s for p in pieces]),
            source=self.source,
            pieces=tuple(pieces),
        )


def read_oem(path: str | Path, max_step_ratio: float | None = 10.0) -> Oem:
    """Read and check an OEM, KVN or NDM/XML (told apart by the first character);
    breaches of the standard raise :class:`CcsdsFileError`.

    ``max_step_ratio``: the gap rule of the module docstring; None switches it off.
    """
    p = Path(path)
    lines = read_text_lines(p, CcsdsFileError, "OEM")
    if is_xml(lines):  # NDM/XML: the same checks on the KVN lines it stands for
        numbered = xml_oem_lines("\n".join(lines), str(p), CcsdsFileError)
    else:
        numbered = list(enumerate(lines, start=1))
    return _parse(numbered, str(p), max_step_ratio)














def _nodes_needed(method: str, degree: int | None) -> int:
    """Interpolation window: Hermite degree d uses ⌈(d+1)/2⌉ nodes (r and v at each)."""
    if method == "LINEAR":
        return 2
    if method == "LAGRANGE":
        return max(2, (degree or 1) + 1)
    return max(2, math.ceil(((degree or 3) + 1) / 2))


class _Builder(SegmentBuilder):
    """Collects one segment while the file is scanned (mutable; frozen into OemSegment)."""

    def __init__(self, meta_line: int) -> None:
        super().__init__(meta_line)
        self.rows: list[list[float]] = []
        self.covs: list[OemCovariance] = []


def _parse(lines: Sequence[tuple[int, str]], src: str, max_step_ratio: float | None) -> Oem:
    scan = _OemScan(src)
    scan.scan(lines)
    segments = tuple(_finish(b, src, max_step_ratio) for b in scan.builders)
    _check_between(segments, src)
    return Oem(version=scan.version, header=dict(scan.header), segments=segments, source=src)


class _OemScan(KvnScan[_Builder]):
    """The OEM's sections: start → header → (meta → data [→ cov → after_cov])…"""

    def __init__(self, src: str) -> None:
        super().__init__(src)
        self.cov: dict[str, Any] | None = None

    def line(self, n: int, line: str) -> None:
        if line.split(None, 1)[0] == "COMMENT" and self.state != "start":
            self.add_comment(line)  # before the version line: refused by _version
        elif self.state == "start":
            self._version(n, line)
        elif line == "META_START":
            self._meta_start(n)
        elif self.state == "header":
            self._header(n, line)
        elif self.state == "meta":
            self._meta(n, line, self.builders[-1])
        elif self.state == "cov":
            self.cov = _cov_line(self.cov, self.builders[-1], line, self.src, n)
            if self.cov is None:
                self.state = "after_cov"
        else:
            self._data(n, line, self.builders[-1])

    def end(self) -> None:
        src = self.src
        if self.state in ("start", "header"):
            raise CcsdsFileError(f"{src}: the OEM has no segment (no META_START)")
        if self.state == "meta":
            raise CcsdsFileError(
                f"{src}: the metadata block opened at line {self.builders[-1].meta_line} has "
                "no META_STOP"
            )
        if self.state == "cov" and self.cov is not None:
            raise CcsdsFileError(
                f"{src}: the covariance block opened at line {self.cov['line']} has no "
                "COVARIANCE_STOP"
            )

    def _version(self, n: int, line: str) -> None:
        m = KV.match(line)
        if not m or m.group(1) != "CCSDS_OEM_VERS":
            self.fail(n, f"an OEM must begin with 'CCSDS_OEM_VERS = x.y', got {line!r}")
        self.version = m.group(2)
        if self.version not in _VERSIONS:
            self.fail(
                n, f"CCSDS_OEM_VERS must be one of {', '.join(_VERSIONS)}, got {self.version!r}"
            )
        self.state = "header"

    def _meta_start(self, n: int) -> None:
        if self.state == "header":
            self.require_header(_HEADER_MANDATORY, n)
        elif self.state in ("meta", "cov"):
            opened = self.builders[-1].meta_line if self.state == "meta" else self.cov_line
            self.fail(n, f"META_START inside an open {self.state} block (opened at line {opened})")
        elif self.builders and not self.builders[-1].rows:
            self.fail(
                n,
                f"the segment opened at line {self.builders[-1].meta_line} has no ephemeris lines",
            )
        self.builders.append(_Builder(n))
        self.state = "meta"

    @property
    def cov_line(self) -> int | None:
        return self.cov["line"] if self.cov else None

    def _header(self, n: int, line: str) -> None:
        m = KV.match(line)
        if not m:
            self.fail(n, f"expected 'KEYWORD = value' or META_START, got {line!r}")
        key = m.group(1)
        allowed = _HEADER_MANDATORY + (_HEADER_OPTIONAL if self.version == "3.0" else ())
        if key not in allowed:
            self.fail(
                n,
                f"{key} is not an OEM {self.version} header keyword "
                f"(expected one of {', '.join(allowed)})",
            )
        self.store_header(key, m.group(2), n)

    def _meta(self, n: int, line: str, cur: _Builder) -> None:
        if line == "META_STOP":
            _check_meta(cur, self.src, n)
            self.state = "data"
            return
        m = KV.match(line)
        if not m:
            self.fail(
                n,
                "expected 'KEYWORD = value' or META_STOP in the metadata block "
                f"opened at line {cur.meta_line}, got {line!r}",
            )
        if m.group(1) not in _META_MANDATORY + _META_OPTIONAL:
            self.fail(n, f"{m.group(1)} is not an OEM metadata keyword (5.2.3.2)")
        cur.store_meta(m.group(1), m.group(2), self.src, n)

    def _data(self, n: int, line: str, cur: _Builder) -> None:
        if line == "COVARIANCE_START":
            if self.state == "after_cov":
                self.fail(n, "a segment may hold one covariance block (5.2.5.1)")
            self.cov = {"line": n, "epoch": None, "frame": None, "rows": [], "mline": n}
            self.state = "cov"
        elif self.state == "after_cov":
            self.fail(
                n,
                "ephemeris lines after a covariance block need a new META_START "
                f"(5.2.4.6), got {line!r}",
            )
        elif KV.match(line) or line in ("META_STOP", "COVARIANCE_STOP"):
            self.fail(
                n,
                f"keyword line {line!r} inside the ephemeris data of the segment "
                f"opened at line {cur.meta_line}",
            )
        else:
            _data_line(cur, line, self.src, n)


def _check_meta(b: _Builder, src: str, n: int) -> None:
    require_keywords(b.meta, b.meta_lines, _META_MANDATORY, src, n,
             f"the metadata block opened at line {b.meta_line}")
    frame = b.meta["REF_FRAME"]
    if frame != frame.upper():
        raise CcsdsFileError(
            f"{src}:{b.meta_lines['REF_FRAME']}: REF_FRAME {frame!r} must be upper case "
            "(values from the SANA frame registry are prescribed upper case)"
        )
    if "INTERPOLATION" in b.meta:
        ln = b.meta_lines["INTERPOLATION"]
        if b.meta["INTERPOLATION"] not in _METHODS:
            case = " (prescribed values are upper case)" if (
                b.meta["INTERPOLATION"].upper() in _METHODS) else ""
            raise CcsdsFileError(
                f"{src}:{ln}: INTERPOLATION must be one of {', '.join(_METHODS)}, "
                f"got {b.meta['INTERPOLATION']!r}{case}"
            )
        if "INTERPOLATION_DEGREE" not in b.meta:
            raise CcsdsFileError(
                f"{src}:{n}: the metadata block opened at line {b.meta_line} gives INTERPOLATION "
                f"(line {ln}) without INTERPOLATION_DEGREE, mandatory with it (table 5-3)"
            )
    if "INTERPOLATION_DEGREE" in b.meta:
        ln = b.meta_lines["INTERPOLATION_DEGREE"]
        d = b.meta["INTERPOLATION_DEGREE"]
        if not d.isdigit() or int(d) < 1:
            raise CcsdsFileError(
                f"{src}:{ln}: INTERPOLATION_DEGREE must be a positive integer, got {d!r}"
            )


def _data_line(b: _Builder, line: str, src: str, n: int) -> None:
    cells = line.split()
    if len(cells) not in (7, 10):
        raise CcsdsFileError(
            f"{src}:{n}: an ephemeris line holds an epoch and 6 or 9 numbers "
            f"(5.2.4.1), got {len(cells)} fields: {line!r}"
        )
    vals = []
    for i, c in enumerate(cells[1:], start=1):
        try:
            v = float(c)
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise CcsdsFileError(f"{src}:{n}: field {i + 1} is not a finite number: {c!r}")
        vals.append(v)
    b.epochs.append(cells[0])
    b.rows.append(vals + [math.nan] * (9 - len(vals)))
    b.lines.append(n)


def _cov_line(
    cov: dict[str, Any] | None, b: _Builder, line: str, src: str, n: int
) -> dict[str, Any] | None:
    """One line of a covariance block; returns None when the block closes."""
    assert cov is not None
    m = KV.match(line)
    if line == "COVARIANCE_STOP" or (m and m.group(1) == "EPOCH"):
        if cov["rows"]:
            if len(cov["rows"]) != 6:
                raise CcsdsFileError(
                    f"{src}:{n}: the covariance matrix at line {cov['mline']} has "
                    f"{len(cov['rows'])} rows, expected 6 (lower triangle, 5.2.5.4)"
                )
            if cov["epoch"] is None:
                raise CcsdsFileError(
                    f"{src}:{cov['mline']}: a covariance matrix needs EPOCH (5.2.5.3)"
                )
            mat = np.zeros((6, 6))
            for i, row in enumerate(cov["rows"]):
                mat[i, : i + 1] = row
            mat = mat + np.tril(mat, -1).T
            b.covs.append(OemCovariance(cov["epoch"], cov["frame"], mat, cov["mline"]))
            cov.update(epoch=None, frame=None, rows=[])
        if line == "COVARIANCE_STOP":
            return None
    if m:
        key, value = m.groups()
        if key == "EPOCH":
            to_yday(value, src, n)  # a CCSDS time, or an error naming this line
            cov.update(epoch=value, mline=n)
        elif key == "COV_REF_FRAME":
            cov["frame"] = value
        else:
            raise CcsdsFileError(f"{src}:{n}: {key} is not a covariance keyword (table 5-4)")
        return cov
    k = len(cov["rows"]) + 1
    try:
        row = [float(c) for c in line.split()]
    except ValueError:
        raise CcsdsFileError(f"{src}:{n}: covariance row {k} is not numbers: {line!r}") from None
    if len(row) != k:
        raise CcsdsFileError(
            f"{src}:{n}: covariance row {k} must hold {k} values (lower triangle), got {len(row)}"
        )
    if not row[-1] >= 0:  # the diagonal element of row k is its last (lower triangle)
        raise CcsdsFileError(
            f"{src}:{n}: covariance row {k} ends with a negative variance {row[-1]!r}; a "
            "covariance matrix is positive semi-definite"
        )
    cov["rows"].append(row)
    return cov








def _finish(b: _Builder, src: str, max_step_ratio: float | None) -> OemSegment:
    mt = segment_meta_times(b, src)
    if mt["STOP_TIME"] < mt["START_TIME"]:
        raise CcsdsFileError(f"{src}:{b.meta_lines['STOP_TIME']}: STOP_TIME precedes START_TIME")
    for k in ("USEABLE_START_TIME", "USEABLE_STOP_TIME"):
        if k in mt and not (mt["START_TIME"] <= mt[k] <= mt["STOP_TIME"]):
            raise CcsdsFileError(
                f"{src}:{b.meta_lines[k]}: {k} lies outside [START_TIME, STOP_TIME]"
            )
    if not b.rows:
        raise CcsdsFileError(
            f"{src}:{b.meta_line}: the segment opened here has no ephemeris lines"
        )
    t, steps = segment_epochs(b, mt, src, "epochs must increase within a segment; {later} "
                              "does not follow {earlier}")
    if max_step_ratio is not None and steps.size >= 2:
        prev = np.concatenate([[0.0], steps[:-1]])
        nxt = np.concatenate([steps[1:], [0.0]])
        big = np.flatnonzero(steps > max_step_ratio * np.maximum(prev, nxt))
        if big.size:
            i = int(big[0])
            raise CcsdsFileError(
                f"{src}:{b.lines[i + 1]}: a gap of {steps[i]:.6g} s after line {b.lines[i]}, "
                f"more than {max_step_ratio:g} times the neighbouring steps, without a new "
                "metadata block: a discontinuity or data gap must start a new segment (5.2.4.6)"
            )
    a = np.asarray(b.rows, dtype=np.float64)
    return OemSegment(
        **b.segment_fields(t, mt),
        meta_times=mt,
        r_km=a[:, 0:3],
        v_km_s=a[:, 3:6],
        a_km_s2=a[:, 6:9],
        covariances=tuple(b.covs),
    )



def _check_between(segments: tuple[OemSegment, ...], src: str) -> None:
    first = segments[0].time_system.upper()
    for seg in segments[1:]:
        if seg.time_system.upper() != first:
            raise CcsdsFileError(
                f"{src}:{seg.meta_line}: TIME_SYSTEM must stay {first} within an OEM "
                f"(5.2.4.5), got {seg.time_system!r}"
            )
    for a, b in zip(segments, segments[1:], strict=False):
        if a.useable[1] > b.useable[0]:
            raise CcsdsFileError(
                f"{src}:{b.meta_line}: this segment's useable span starts before the previous "
                f"segment's (line {a.meta_line}) ends; consecutive useable spans must not "
                "overlap (5.2.4.4)"
            )
