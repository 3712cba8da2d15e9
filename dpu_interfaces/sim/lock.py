"""The star tracker's lock state machine: ACQUIRE → TRACK ⇄ (coast) → LOST → TRACK.

- ACQUIRE: no attitude since reset; every frame runs lost-in-space.
- TRACK: the last frame produced an attitude; the next frame is identified with it as prior.
  A frame that fails to solve is coasted through (state stays TRACK, attitude invalid) up to
  ``max_coast_frames`` consecutive failures.
- LOST: more than ``max_coast_frames`` failures in a row; every frame runs lost-in-space
  until one solves (→ TRACK).

Assumptions and limitations: one solution per frame decides the transition; there is no
hysteresis on the number of stars, which a flight unit may add.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["LockState", "LockMachine"]


class LockState(enum.Enum):
    ACQUIRE = "acquire"
    TRACK = "track"
    LOST = "lost"


@dataclass(frozen=True, slots=True)
class LockMachine:
    """Immutable state of the lock machine; :meth:`step` returns the next one."""

    state: LockState = LockState.ACQUIRE
    failures: int = 0
    max_coast_frames: int = 2

    @property
    def use_prior(self) -> bool:
        """Whether this frame should be identified by tracking (else lost-in-space)."""
        return self.state is LockState.TRACK

    def step(self, solved: bool) -> LockMachine:
        """The machine after a frame that did (``solved``) or did not produce an attitude."""
        if solved:
            return LockMachine(LockState.TRACK, 0, self.max_coast_frames)
        if self.state is LockState.TRACK:
            failures = self.failures + 1
            state = LockState.LOST if failures > self.max_coast_frames else LockState.TRACK
            return LockMachine(state, failures, self.max_coast_frames)
        return LockMachine(self.state, self.failures + 1, self.max_coast_frames)
