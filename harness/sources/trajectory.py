"""The scenario's truth trajectory, by source name, at integer-ns loop time.

:data:`TRAJECTORY_SOURCES` maps each ``trajectory.kind`` to a builder: ``flyby``
(generated straight line), ``csv``, ``oem`` (CCSDS OEM, KVN or NDM/XML, told apart by
the file's first character) and ``spk`` (a SPICE kernel sampled every ``step_s`` over the
scenario's span and interpolated; UTC → ET through SPICE when a leap-seconds kernel is
given). A lab adds a source with :func:`register_trajectory`.

Assumptions and limitations: tabulated sources are interpolated by cubic Hermite between
their records (OEM: the method its metadata recommends); a time outside the table is a
ValueError that gives the exact span.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gnc import StraightLineFlyby
from gnc.timebase import NS_PER_S
from harness.scenario import Scenario
from harness.trajectory_csv import Trajectory, read_trajectory_csv

__all__ = ["TRAJECTORY_SOURCES", "TrajectorySource", "register_trajectory", "trajectory_source"]

Vec3 = tuple[float, float, float]


class TrajectorySource(Protocol):
    """Truth relative state of the spacecraft wrt the nucleus (km, km/s, frame N)."""

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...


Builder = Callable[[Scenario, Vec3], TrajectorySource]
TRAJECTORY_SOURCES: dict[str, Builder] = {}


def register_trajectory(name: str) -> Callable[[Builder], Builder]:
    """Register a builder ``(scenario, s_hat_N) -> TrajectorySource`` under ``name``."""

    def deco(fn: Builder) -> Builder:
        TRAJECTORY_SOURCES[name] = fn
        return fn

    return deco


def trajectory_source(sc: Scenario, s_hat_N: Vec3) -> TrajectorySource:
    """The source the scenario's ``trajectory`` block names."""
    kind = sc.trajectory.kind
    if kind not in TRAJECTORY_SOURCES:
        known = ", ".join(sorted(TRAJECTORY_SOURCES))
        raise ValueError(f"trajectory.kind {kind!r} has no source; known: {known}")
    return TRAJECTORY_SOURCES[kind](sc, s_hat_N)


class _FlybySource:
    def __init__(self, flyby: StraightLineFlyby) -> None:
        self.flyby = flyby

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.flyby.state_at_ns(t_ns)


class _TableSource:
    def __init__(self, table: Trajectory) -> None:
        self.table = table

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.table.state_at(t_ns / NS_PER_S)


def _file(sc: Scenario) -> str:
    if sc.trajectory.file is None:
        raise ValueError(f"trajectory.kind {sc.trajectory.kind!r} needs trajectory.file")
    return str(sc.resolve(sc.trajectory.file))


@register_trajectory("flyby")
def _flyby(sc: Scenario, s_hat_N: Vec3) -> TrajectorySource:
    t = sc.trajectory
    return _FlybySource(
        StraightLineFlyby(t.v_rel_km_s, t.miss_km, t.t_ca_s, t.v_hat_N, t.b_hat_N, s_hat_N)
    )


@register_trajectory("csv")
def _csv(sc: Scenario, s_hat_N: Vec3) -> TrajectorySource:
    return _TableSource(read_trajectory_csv(_file(sc)))


@register_trajectory("oem")
def _oem(sc: Scenario, s_hat_N: Vec3) -> TrajectorySource:
    from harness.ccsds_oem import read_oem

    return _TableSource(read_oem(_file(sc)).as_trajectory(epoch=sc.trajectory.epoch_utc))


@register_trajectory("spk")
def _spk(sc: Scenario, s_hat_N: Vec3) -> TrajectorySource:
    from harness.spk import sample_spk

    t = sc.trajectory
    assert t.epoch_utc is not None and t.target is not None and t.observer is not None
    t0, t1 = sc.time.t_start_s, sc.time.t_end_s
    n = max(2, math.ceil((t1 - t0) / t.step_s - 1e-9) + 1)
    # The span's ends exactly (the loop samples both), evenly in between.
    times = np.linspace(t0, t1, n)
    lsk = None if t.lsk is None else sc.resolve(t.lsk)
    return _TableSource(
        sample_spk(_file(sc), t.target, t.observer, t.epoch_utc, times, t.frame, lsk)
    )
