"""Trajectory and attitude sources by name (DESIGN.md §1: ``harness/sources/``).

The loop asks this package for the truth relative state at an integer-ns loop time and
for the truth attitude (closed loop or replayed), and never chooses a file reader itself.
"""

from harness.sources.attitude import ATTITUDE_SOURCES, AttitudeSource, attitude_source
from harness.sources.trajectory import (
    TRAJECTORY_SOURCES,
    TrajectorySource,
    register_trajectory,
    trajectory_source,
)

__all__ = [
    "ATTITUDE_SOURCES",
    "TRAJECTORY_SOURCES",
    "AttitudeSource",
    "TrajectorySource",
    "attitude_source",
    "register_trajectory",
    "trajectory_source",
]
