"""SPICE SPK trajectories (NAIF) through spiceypy: sample one as a :class:`Trajectory`.

:func:`read_spk` loads the given kernels, samples the state of ``target`` relative to
``observer`` (the comet's NAIF id, e.g. 1000012 for 67P) every ``step_s`` with
``spkezr`` (no aberration correction: geometric states, as the harness wants truth) and
unloads them again. :func:`write_spk` writes a Trajectory as a type-13 (Hermite) SPK
segment, for tests and for handing a generated fly-by to SPICE tools.

Times: UTC → ephemeris time (ET = TDB seconds past J2000) is done with astropy.time
rather than with a leapseconds kernel, so no LSK is needed (none ships with spiceypy and
this machine has no network); trajectory seconds are TDB seconds from ``epoch_utc``.

Assumptions and limitations: the kernel pool is process-global in SPICE; the kernels are
loaded and unloaded inside each call, so callers must not rely on them afterwards and
concurrent threads must not call SPICE. Frames are SPICE names (default J2000, the
EME2000 axes the harness's N frame uses). UTC after the last known leap second assumes
no new one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import spiceypy
from spiceypy.utils.exceptions import SpiceyError

from harness.ccsds_oem import future_utc_ok, utc_to_tt
from harness.trajectory_csv import Trajectory, TrajectoryFileError

__all__ = ["et_from_utc", "read_spk", "write_spk"]

_J2000_TDB = "2000-01-01T12:00:00"


def et_from_utc(epoch_utc: str) -> float:
    """SPICE ephemeris time [TDB s past J2000] of a UTC ISO-8601 time, via astropy.time."""
    from astropy.time import Time

    with future_utc_ok():
        tdb = utc_to_tt(epoch_utc).tdb
        return float((tdb - Time(_J2000_TDB, format="isot", scale="tdb")).sec)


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
) -> Path:
    """Write ``traj`` (seconds from ``epoch_utc``) as one SPK type-13 Hermite segment.

    ``degree`` is the Hermite polynomial degree (odd, 1..15; SPICE's spkw13), using
    (degree+1)/2 states per window. An existing file is replaced.
    """
    p = Path(path)
    if p.exists():
        p.unlink()
    et = et_from_utc(epoch_utc) + np.asarray(traj.t_s, dtype=np.float64)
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
