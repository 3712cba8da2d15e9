"""Relative-trajectory CSV files: time, position and velocity of the spacecraft wrt the nucleus.

Format (header line required, comments with ``#``)::

    t_s,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s

``t_s`` is seconds from the scenario epoch, strictly increasing; positions are N-frame
(comet-centred inertial) components. UTF-8, a byte-order mark allowed. Errors name the
file, the line and the column (or the byte that is not UTF-8).

Assumptions and limitations: no gaps are inferred; interpolation between rows is the
caller's (cubic Hermite from positions and velocities, :func:`gnc.hermite_interpolate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gnc.trajectory import hermite_interpolate
from harness.text_file import read_text_lines

__all__ = [
    "COLUMNS",
    "Trajectory",
    "TrajectoryFileError",
    "read_trajectory_csv",
    "write_trajectory_csv",
]

COLUMNS = ("t_s", "x_km", "y_km", "z_km", "vx_km_s", "vy_km_s", "vz_km_s")


class TrajectoryFileError(ValueError):
    """A trajectory file is malformed; the message names file, line and column."""


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Tabulated relative states: ``t_s`` (n,), ``r_BN_N_km`` (n, 3), ``v_BN_N_km_s`` (n, 3)."""

    t_s: NDArray[np.float64]
    r_BN_N_km: NDArray[np.float64]
    v_BN_N_km_s: NDArray[np.float64]
    source: str = "<memory>"

    def state_at(self, t_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position and velocity at ``t_s`` by cubic Hermite interpolation of the table."""
        if not (self.t_s[0] <= t_s <= self.t_s[-1]):
            raise ValueError(
                f"t = {t_s} s is outside the trajectory {self.source} "
                f"[{self.t_s[0]}, {self.t_s[-1]}] s"
            )
        i = int(np.clip(np.searchsorted(self.t_s, t_s, side="right") - 1, 0, len(self.t_s) - 2))
        # Only the bracketing rows: a spline over the whole table per call would cost O(n).
        r, v = hermite_interpolate(
            t_s, self.t_s[i : i + 2], self.r_BN_N_km[i : i + 2], self.v_BN_N_km_s[i : i + 2]
        )
        return np.asarray(r), np.asarray(v)


def read_trajectory_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV; malformed rows raise :class:`TrajectoryFileError`."""
    p = Path(path)
    lines = read_text_lines(p, TrajectoryFileError, "trajectory file")
    header: list[str] | None = None
    rows: list[list[float]] = []
    last_t = -math.inf
    for n, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            if tuple(cells) != COLUMNS:
                raise TrajectoryFileError(
                    f"{p}:{n}: expected the header {','.join(COLUMNS)}, got {line!r}"
                )
            header = cells
            continue
        if len(cells) != len(COLUMNS):
            raise TrajectoryFileError(f"{p}:{n}: expected {len(COLUMNS)} columns, got {len(cells)}")
        values = []
        for col, cell in zip(COLUMNS, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise TrajectoryFileError(
                    f"{p}:{n}: column {col}: not a number: {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise TrajectoryFileError(f"{p}:{n}: column {col}: not finite: {cell!r}")
            values.append(v)
        if values[0] <= last_t:
            raise TrajectoryFileError(
                f"{p}:{n}: column t_s: epochs must increase strictly, "
                f"got {values[0]} after {last_t}"
            )
        last_t = values[0]
        rows.append(values)
    if header is None or len(rows) < 2:
        raise TrajectoryFileError(f"{p}: a trajectory needs a header and at least two rows")
    a = np.asarray(rows)
    return Trajectory(t_s=a[:, 0], r_BN_N_km=a[:, 1:4], v_BN_N_km_s=a[:, 4:7], source=str(p))


def write_trajectory_csv(path: str | Path, traj: Trajectory, comment: str = "") -> None:
    """Write a trajectory in the format :func:`read_trajectory_csv` reads (full precision)."""
    out = [f"# {line}" for line in comment.splitlines()] + [",".join(COLUMNS)]
    for t, r, v in zip(traj.t_s, traj.r_BN_N_km, traj.v_BN_N_km_s, strict=True):
        out.append(",".join(repr(float(x)) for x in (t, *r, *v)))
    Path(path).write_text("\n".join(out) + "\n")
