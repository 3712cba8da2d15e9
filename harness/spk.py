"""SPICE SPK trajectories (NAIF) through spiceypy: sample one as a :class:`Trajectory`.

:func:`read_spk` loads the given kernels, samples the state of ``target`` relative to
``observer`` (the comet's NAIF id, e.g. 1000012 for 67P) every ``step_s`` with
``spkezr`` (no aberration correction: geometric states, as the harness wants truth) and
unloads them again. :func:`write_spk` writes a Trajectory as a type-13 (Hermite) SPK
segment, for tests and for handing a generated fly-by to SPICE tools.

Times: UTC → ephemeris time (ET = TDB seconds past J2000). Given a leap-seconds kernel
(``lsk``), through SPICE's own ``str2et``, so that a coverage end written from SPICE's UTC
is reached exactly (astropy's TDB differs from SPICE's simplified one by −27 to +21 µs over
2000–2026, enough to ask SPICE for a time just past its coverage). Without one, with
astropy.time, so no LSK is needed. Trajectory seconds are TDB seconds from ``epoch_utc``.
:func:`write_lsk` writes an LSK from ERFA's leap-second table (the constants of NAIF's
naif0012.tls), for machines without network access to NAIF.

Assumptions and limitations: the kernel pool is process-global in SPICE; the kernels are
loaded and unloaded inside each call, so callers must not rely on them afterwards and
concurrent threads must not call SPICE. Frames are SPICE names (default J2000, the
EME2000 axes the harness's N frame uses). UTC after the last known leap second assumes
no new one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import spiceypy
from numpy.typing import ArrayLike
from spiceypy.utils.exceptions import SpiceyError

from harness.ccsds_kvn import future_utc_ok, utc_to_tt
from harness.trajectory_csv import Trajectory, TrajectoryFileError

__all__ = ["et_from_utc", "read_spk", "sample_spk", "write_lsk", "write_spk"]

T = TypeVar("T")
_J2000_TDB = "2000-01-01T12:00:00"
_MONTHS = ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC")


def et_from_utc(epoch_utc: str, lsk: str | Path | None = None) -> float:
    """SPICE ephemeris time [TDB s past J2000] of a UTC ISO-8601 time (calendar or
    day-of-year): SPICE's ``str2et`` with the leap-seconds kernel ``lsk``, else astropy."""
    if lsk is not None:
        return float(_with_kernels([lsk], lambda: spiceypy.str2et(_checked(epoch_utc))))
    from astropy.time import Time

    with future_utc_ok():
        tdb = utc_to_tt(epoch_utc).tdb
        return float((tdb - Time(_J2000_TDB, format="isot", scale="tdb")).sec)


def _checked(epoch_utc: str) -> str:
    utc_to_tt(epoch_utc)  # the same forms with or without a kernel; a clear error otherwise
    return epoch_utc


def _with_kernels(paths: Sequence[str | Path], fn: Callable[[], T]) -> T:
    """``fn()`` with ``paths`` loaded into SPICE's (process-global) pool, unloaded after."""
    loaded: list[str] = []
    try:
        for p in paths:
            if not Path(p).is_file():
                raise TrajectoryFileError(f"{p}: no such SPICE kernel")
            spiceypy.furnsh(str(p))
            loaded.append(str(p))
        return fn()
    except SpiceyError as err:
        detail = " ".join(str(err.long).split())
        names = ", ".join(str(p) for p in paths)
        raise TrajectoryFileError(f"{names}: SPICE: {err.short} {detail}") from err
    finally:
        for p in loaded:
            spiceypy.unload(p)


def sample_spk(
    spk: str | Path,
    target: str | int,
    observer: str | int,
    epoch_utc: str,
    t_s: ArrayLike,
    frame: str = "J2000",
    lsk: str | Path | None = None,
) -> Trajectory:
    """States of ``target`` wrt ``observer`` at ``t_s`` [TDB s after ``epoch_utc``].

    The epoch goes to ET through SPICE with ``lsk`` (see the module docstring), else
    astropy; a time outside the kernel's coverage is SPICE's SPKINSUFFDATA, naming the file.
    """
    t = np.asarray(t_s, dtype=np.float64)
    epoch_et = et_from_utc(epoch_utc, lsk)
    et = epoch_et + t
    paths = [spk] if lsk is None else [lsk, spk]

    def states() -> Any:
        return spiceypy.spkezr(str(target), list(et), frame, "NONE", str(observer))[0]

    s = np.asarray(_with_kernels(paths, states), dtype=np.float64).reshape(t.size, 6)
    return Trajectory(
        t_s=t, r_BN_N_km=s[:, :3].copy(), v_BN_N_km_s=s[:, 3:].copy(),
        source=f"SPK {spk} ({target} wrt {observer})",
    )


def write_lsk(path: str | Path) -> Path:
    """Write a SPICE leap-seconds kernel from ERFA's table (TAI−UTC since 1972) with the
    TDB−TT constants of NAIF's naif0012.tls (DELTA_T_A, K, EB, M: SPICE Time Required
    Reading, "The LSK")."""
    import erfa

    rows = [(int(y), int(m), int(d)) for y, m, d in erfa.leap_seconds.get() if y >= 1972]
    entries = "\n".join(
        f"                       {d:d}, @{y}-{_MONTHS[m - 1]}-1" for y, m, d in rows
    )
    text = (
        "KPL/LSK\n\nLeap seconds from ERFA's table, written by harness.spk.write_lsk.\n\n"
        "\\begindata\n\n"
        "DELTET/DELTA_T_A = 32.184\nDELTET/K = 1.657D-3\nDELTET/EB = 1.671D-2\n"
        "DELTET/M = ( 6.239996D0 1.99096871D-7 )\n"
        f"DELTET/DELTA_AT = ({entries.lstrip()} )\n\n\\begintext\n"
    )
    p = Path(path)
    p.write_text(text)
    return p


def read_spk(
    kernel_paths: Sequence[str | Path],
    target: str | int,
    observer: str | int,
    t_start_utc: str,
    t_stop_utc: str,
    step_s: float,
    frame: str = "J2000",
    epoch_utc: str | None = None,
) -> Trajectory:
    """States of ``target`` wrt ``observer`` from t_start to t_stop (inclusive) every step_s.

    ``epoch_utc``: the scenario epoch the trajectory's seconds count from (default
    ``t_start_utc``). Missing coverage or an unknown body raises
    :class:`TrajectoryFileError` naming the kernels and SPICE's message.
    """
    if not (step_s > 0 and math.isfinite(step_s)):
        raise TrajectoryFileError(f"step_s must be positive, got {step_s}")
    paths = [str(Path(p)) for p in kernel_paths]
    for p in paths:
        if not Path(p).is_file():
            raise TrajectoryFileError(f"{p}: no such SPICE kernel")
    et0, et1 = et_from_utc(t_start_utc), et_from_utc(t_stop_utc)
    if et1 <= et0:
        raise TrajectoryFileError(f"t_stop_utc {t_stop_utc} must follow t_start_utc {t_start_utc}")
    n = int(math.floor((et1 - et0) / step_s + 1e-9)) + 1
    et = et0 + step_s * np.arange(n)
    epoch_et = et0 if epoch_utc is None else et_from_utc(epoch_utc)
    loaded: list[str] = []
    try:
        for p in paths:
            spiceypy.furnsh(p)
            loaded.append(p)
        states, _ = spiceypy.spkezr(str(target), list(et), frame, "NONE", str(observer))
    except SpiceyError as err:
        detail = " ".join(str(err.long).split())
        raise TrajectoryFileError(
            f"{', '.join(paths)}: SPICE cannot give {target} wrt {observer} in {frame} over "
            f"{t_start_utc} .. {t_stop_utc}: {err.short} {detail}"
        ) from err
    finally:
        for p in loaded:
            spiceypy.unload(p)
    s = np.asarray(states, dtype=np.float64).reshape(n, 6)
    return Trajectory(
        t_s=et - epoch_et,
        r_BN_N_km=s[:, :3].copy(),
        v_BN_N_km_s=s[:, 3:].copy(),
        source=f"SPK {', '.join(paths)} ({target} wrt {observer})",
    )


def write_spk(
    path: str | Path,
    traj: Trajectory,
    target: int,
    center: int,
    epoch_utc: str,
    frame: str = "J2000",
    degree: int = 7,
    segment_id: str = "comet-hil",
    lsk: str | Path | None = None,
) -> Path:
    """Write ``traj`` (seconds from ``epoch_utc``) as one SPK type-13 Hermite segment.

    ``degree`` is the Hermite polynomial degree (odd, 1..15; SPICE's spkw13), using
    (degree+1)/2 states per window. ``lsk``: the epoch to ET through SPICE (as
    :func:`sample_spk` reads it back). An existing file is replaced.
    """
    p = Path(path)
    if p.exists():
        p.unlink()
    et = et_from_utc(epoch_utc, lsk) + np.asarray(traj.t_s, dtype=np.float64)
    states = np.hstack([traj.r_BN_N_km, traj.v_BN_N_km_s])
    handle = spiceypy.spkopn(str(p), "comet-hil", 0)
    try:
        spiceypy.spkw13(
            handle,
            target,
            center,
            frame,
            float(et[0]),
            float(et[-1]),
            segment_id,
            degree,
            len(et),
            states,
            et,
        )
    finally:
        spiceypy.spkcls(handle)
    return p
