"""The loop clock (DESIGN.md §3): an integer count of nanoseconds from the scenario epoch.

Tick arithmetic stays in integers (exact and deterministic); physics functions take float
seconds, converted at the call as ``dt_ns / NS_PER_S``. Every package that converts loop time
imports this one constant.
"""

from __future__ import annotations

__all__ = ["NS_PER_MS", "NS_PER_S", "S_PER_US"]

#: nanoseconds per second [ns/s]
NS_PER_S = 1_000_000_000
#: nanoseconds per millisecond [ns/ms] (latencies are configured in ms)
NS_PER_MS = 1_000_000
#: seconds per microsecond [s/µs] (the DPU reports exposure times in µs; a product, as the
#: loop has always computed it, so the telemetry stays bit-identical)
S_PER_US = 1e-6
