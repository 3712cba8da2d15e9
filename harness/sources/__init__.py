"""Trajectory and attitude sources by name (DESIGN.md §1: ``harness/sources/``).

The loop asks this package for the truth relative state at an integer-ns loop time and never
chooses a file reader itself.
"""

from harness.sources.trajectory import TrajectorySource, trajectory_source

__all__ = ["TrajectorySource", "trajectory_source"]
