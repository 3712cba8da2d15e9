"""The loop clock (DESIGN.md §3): an integer count of nanoseconds from the scenario epoch.

Tick arithmetic stays in integers (exact and deterministic); physics functions take float
seconds, converted at the call as ``dt_ns / NS_PER_S``. Every package that converts loop time
imports this one constant.
"""

from __future__ import annotations

__all__ = ["NS_PER_S"]

#: nanoseconds per second [ns/s]
NS_PER_S = 1_000_000_000
