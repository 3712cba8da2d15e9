"""The scenario's truth trajectory: generated fly-by, CSV or CCSDS OEM, at integer-ns time."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gnc import StraightLineFlyby
from gnc.timebase import NS_PER_S
from harness.scenario import Scenario
from harness.trajectory_csv import read_trajectory_csv


class TrajectorySource(Protocol):
    """Truth relative state of the spacecraft wrt the nucleus (km, km/s, frame N)."""

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...


class _FlybySource:
    def __init__(self, flyby: StraightLineFlyby) -> None:
        self.flyby = flyby

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.flyby.state_at_ns(t_ns)


class _TableSource:
    def __init__(self, table: object) -> None:
        self.table = table

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.table.state_at(t_ns / NS_PER_S)  # type: ignore[attr-defined]


def trajectory_source(sc: Scenario, s_hat_N: tuple[float, float, float]) -> TrajectorySource:
    """The source the scenario's ``trajectory`` block names."""
    t = sc.trajectory
    if t.kind == "flyby":
        return _FlybySource(
            StraightLineFlyby(t.v_rel_km_s, t.miss_km, t.t_ca_s, t.v_hat_N, t.b_hat_N, s_hat_N)
        )
    if t.file is None:
        raise ValueError(f"trajectory.kind {t.kind!r} needs trajectory.file")
    if t.kind == "csv":
        return _TableSource(read_trajectory_csv(sc.resolve(t.file)))
    from harness.ccsds_oem import read_oem

    return _TableSource(read_oem(sc.resolve(t.file)).as_trajectory())
