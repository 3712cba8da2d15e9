"""The loop's clock: which tick falls when, which cameras expose on it, and wall-clock pacing.

The loop ticks at the greatest common divisor of the camera periods (integer nanoseconds from
the scenario epoch, DESIGN.md §3, so the arithmetic is exact); a camera exposes on the ticks
that fall on its own period. In the real-time modes the :class:`Pacer` holds each tick to its
wall-clock slot, says when a tick overran it and, in ``hil-realtime``, drops a tick that could
only begin after its slot had passed (the loop realigns to the schedule).

>>> s = CameraSchedule.between(0, 1_000_000_000, (100_000_000, 250_000_000))
>>> s.dt_ns, s.n_ticks, s.due(0), s.due(2), s.due(5)
(50000000, 20, (0, 1), (0,), (1,))

Assumptions and limitations: periods are whole nanoseconds; the run covers whole ticks from
the start (a remainder shorter than a tick is not run).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from gnc.timebase import NS_PER_S
from harness.orchestrator.cameras import base_tick_ns

__all__ = ["LATE_START_FRACTION", "CameraSchedule", "ConfigurationError", "Pacer", "late_start"]


class ConfigurationError(ValueError):
    """A scenario the loop cannot run (found before the run's status says "running")."""


@dataclass(frozen=True, slots=True)
class CameraSchedule:
    """Tick times and the cameras due on each tick."""

    t0_ns: int  # [ns] the first tick, from the scenario epoch
    dt_ns: int  # [ns] the tick
    n_ticks: int
    periods_ns: tuple[int, ...]  # [ns] per camera, in the scenario's camera order

    @classmethod
    def between(
        cls, t0_ns: int, t_end_ns: int, periods_ns: tuple[int, ...] | list[int]
    ) -> CameraSchedule:
        """The schedule of whole ticks from ``t0_ns`` up to ``t_end_ns``; at least one."""
        dt_ns = base_tick_ns(list(periods_ns))
        n_ticks = int((t_end_ns - t0_ns) // dt_ns)
        if n_ticks < 1:
            raise ConfigurationError(
                f"time.t_end_s must be at least one tick ({dt_ns / NS_PER_S} s) after "
                f"t_start_s; got t_start_s = {t0_ns / NS_PER_S}, t_end_s = {t_end_ns / NS_PER_S}"
            )
        return cls(t0_ns, dt_ns, n_ticks, tuple(int(p) for p in periods_ns))

    @property
    def dt_s(self) -> float:
        return self.dt_ns / NS_PER_S

    def t_ns(self, k: int) -> int:
        """[ns] the time of tick ``k``."""
        return self.t0_ns + k * self.dt_ns

    def due(self, k: int) -> tuple[int, ...]:
        """Indices of the cameras that expose on tick ``k``."""
        since = k * self.dt_ns
        return tuple(i for i, p in enumerate(self.periods_ns) if since % p == 0)


LATE_START_FRACTION = 0.1  # [slot] a tick may begin this late (the OS's wake-up jitter)


@dataclass(slots=True)
class Pacer:
    """Wall-clock pacing of the real-time modes (``hil-realtime``, ``sil-free``); lock-step
    runs as fast as it can (``realtime`` False: never waits, never misses, never drops).

    Late ticks (``drop_late``, ``hil-realtime``): as on a bench, where the display keeps the
    previous frame when the next one is not ready at its refresh, a tick that would begin
    more than ``LATE_START_FRACTION`` of a slot after its slot's start is *dropped* — the
    loop steps the truth and the GNC over it (the simulated time stays on the wall clock)
    but renders, shows and exposes nothing — and the next tick waits for its own slot: the
    loop realigns to the schedule after one overrun instead of running late ticks back to
    back, where a tick cost close to the slot never catches up and every later tick is
    counted late. A dropped tick counts as missed. Without ``drop_late`` (``sil-free``) a
    late tick runs at once (the catch-up of before).

    ``clock``/``sleep``: the wall clock (None: ``time.perf_counter``/``time.sleep``; a test
    gives its own)."""

    realtime: bool
    dt_s: float
    t_wall0: float
    drop_late: bool = False
    clock: Callable[[], float] | None = None
    sleep: Callable[[float], None] | None = None

    def now(self) -> float:
        """[s] the wall clock."""
        return (self.clock or time.perf_counter)()

    def begin(self, k: int) -> bool:
        """Sleep until tick ``k``'s wall-clock slot begins; False: the tick is late by more
        than the tolerance and dropped (``drop_late``), True: it runs."""
        if not self.realtime:
            return True
        wait = self.t_wall0 + k * self.dt_s - self.now()
        if wait > 0:
            (self.sleep or time.sleep)(wait)
            return True
        return not (self.drop_late and late_start(-wait, self.dt_s))

    def missed(self, k: int) -> bool:
        """Tick ``k`` ended after its slot."""
        return self.realtime and (self.now() - self.t_wall0) > (k + 1) * self.dt_s


def late_start(late_s: float, dt_s: float) -> bool:
    """A tick that begins ``late_s`` after its slot's start is dropped (:class:`Pacer`).

    >>> late_start(0.005, 0.1), late_start(0.011, 0.1)
    (False, True)
    """
    return late_s > LATE_START_FRACTION * dt_s
