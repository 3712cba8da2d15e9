"""The loop's clock: which tick falls when, which cameras expose on it, and wall-clock pacing.

The loop ticks at the greatest common divisor of the camera periods (integer nanoseconds from
the scenario epoch, DESIGN.md §3, so the arithmetic is exact); a camera exposes on the ticks
that fall on its own period. In the real-time modes the :class:`Pacer` holds each tick to its
wall-clock slot, says when a tick overran it and, in ``hil-realtime``, drops a tick that began
too late to end inside its slot (the loop realigns to the schedule).

>>> s = CameraSchedule.between(0, 1_000_000_000, (100_000_000, 250_000_000))
>>> s.dt_ns, s.n_ticks, s.due(0), s.due(2), s.due(5)
(50000000, 20, (0, 1), (0,), (1,))

Assumptions and limitations: periods are whole nanoseconds; the run covers whole ticks from
the start (a remainder shorter than a tick is not run).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

import numpy as np

from gnc.timebase import NS_PER_S
from harness.orchestrator.cameras import base_tick_ns

__all__ = [
    "COST_HISTORY",
    "LATE_START_FRACTION",
    "CameraSchedule",
    "ConfigurationError",
    "Pacer",
    "late_start",
]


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


LATE_START_FRACTION = 0.1  # [slot] a tick may always begin this late (the OS's wake-up jitter)
COST_HISTORY = 16  # ticks of each kind whose median cost predicts the next one's


@dataclass(slots=True)
class Pacer:
    """Wall-clock pacing of the real-time modes (``hil-realtime``, ``sil-free``); lock-step
    runs as fast as it can (``realtime`` False: never waits, never misses, never drops).

    Late ticks (``drop_late``, ``hil-realtime``): as on a bench, where the display keeps the
    previous frame when the next one is not ready at its refresh, a tick that begins after
    its slot's start and cannot be expected to end inside its slot is *dropped* — the loop
    steps the truth and the GNC over it (the simulated time stays on the wall clock) but
    renders, shows and exposes nothing — and the next tick waits for its own slot: the loop
    realigns to the schedule after one overrun instead of running late ticks back to back,
    where a tick cost close to the slot never catches up and every later tick is counted
    late. A dropped tick counts as missed. The expectation (:func:`late_start`) is the
    lateness plus the median cost of the last ``COST_HISTORY`` ticks of the same kind (the
    cameras due on it, given to :meth:`begin`): after one overrun by less than the slot's
    slack the next tick still runs and meets its slot, so an overrun costs one tick, not two;
    a tick late by no more than ``LATE_START_FRACTION`` of a slot always runs. Without
    ``drop_late`` (``sil-free``) a late tick runs at once (the catch-up of before).

    ``clock``/``sleep``: the wall clock (None: ``time.perf_counter``/``time.sleep``; a test
    gives its own)."""

    realtime: bool
    dt_s: float
    t_wall0: float
    drop_late: bool = False
    clock: Callable[[], float] | None = None
    sleep: Callable[[float], None] | None = None
    _costs: dict[Hashable, deque[float]] = field(default_factory=dict)
    _running: tuple[int, float, Hashable] | None = None  # (tick, its begin, its kind)

    def now(self) -> float:
        """[s] the wall clock."""
        return (self.clock or time.perf_counter)()

    def begin(self, k: int, kind: Hashable = None) -> bool:
        """Sleep until tick ``k``'s wall-clock slot begins; False: the tick is late and
        dropped (``drop_late``: it cannot be expected to end in its slot), True: it runs.
        ``kind``: what the tick does (the cameras due): its cost is predicted from the
        last ticks of that kind."""
        self._running = None
        if not self.realtime:
            return True
        wait = self.t_wall0 + k * self.dt_s - self.now()
        if wait > 0:
            (self.sleep or time.sleep)(wait)
        elif self.drop_late:
            past = self._costs.get(kind)
            expected = float(np.median(past)) if past else None
            if late_start(-wait, self.dt_s, expected):
                return False
        self._running = (k, self.now(), kind)
        return True

    def missed(self, k: int) -> bool:
        """Tick ``k`` ended after its slot (called once, at the tick's end: a tick that ran
        adds its cost to its kind's history)."""
        if not self.realtime:
            return False
        t = self.now()
        if self._running is not None and self._running[0] == k:
            _, t_begin, kind = self._running
            self._costs.setdefault(kind, deque(maxlen=COST_HISTORY)).append(t - t_begin)
            self._running = None
        return (t - self.t_wall0) > (k + 1) * self.dt_s


def late_start(late_s: float, dt_s: float, expected_cost_s: float | None = None) -> bool:
    """A tick that begins ``late_s`` after its slot's start is dropped (:class:`Pacer`):
    late by more than ``LATE_START_FRACTION`` of the slot ``dt_s`` and, with a predicted
    cost ``expected_cost_s`` (None: none yet), not expected to end inside its slot.

    >>> late_start(0.005, 0.1), late_start(0.011, 0.1)
    (False, True)
    >>> late_start(0.04, 0.1, 0.055), late_start(0.05, 0.1, 0.055)
    (False, True)
    """
    if late_s <= LATE_START_FRACTION * dt_s:
        return False
    return expected_cost_s is None or late_s + expected_cost_s > dt_s
