"""The DPU's two lock state machines: the star tracker's and the nucleus tracker's.

Star tracker (:class:`LockMachine`): ACQUIRE → TRACK ⇄ (coast) → LOST → TRACK.

- ACQUIRE: no attitude since reset; every frame runs lost-in-space.
- TRACK: the last frame produced an attitude; the next frame is identified with it as prior.
  A frame that fails to solve is coasted through (state stays TRACK, attitude invalid) up to
  ``max_coast_frames`` consecutive failures.
- LOST: more than ``max_coast_frames`` failures in a row; every frame runs lost-in-space
  until one solves (→ TRACK).

Nucleus tracker (:class:`NsoTracker`), the modes of a navigation camera's NSO channel:

- SEARCH: no nucleus in view (start, or lost for longer than the coast): every frame is
  searched whole; a nucleus seen → ACQUISITION.
- ACQUISITION: a nucleus seen in fewer than ``confirm_frames`` consecutive frames; no line of
  sight is reported yet (one frame could be a grain's flash or a star). Confirmed → TRACK;
  a miss → SEARCH.
- TRACK: the nucleus is reported; a frame without it → LOST.
- LOST: tracked until lately; a nucleus seen within ``max_lost_frames`` → TRACK again (the
  track is recent: no new confirmation), else → SEARCH.

Only TRACK delivers a nucleus line of sight; a coma-only view (:class:`TargetView`) is a
frame without the nucleus.

Assumptions and limitations: one solution per frame decides the transition; there is no
hysteresis on the number of stars, which a flight unit may add; the nucleus tracker does not
gate the position of a new detection against the last one (a kick moves the image by several
pixels per frame at 128²).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["LockMachine", "LockState", "NsoMode", "NsoTracker"]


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


class NsoMode(enum.Enum):
    SEARCH = "search"
    ACQUISITION = "acquisition"
    TRACK = "track"
    LOST = "lost"


@dataclass(frozen=True, slots=True)
class NsoTracker:
    """Immutable state of the nucleus tracker; :meth:`step` returns the next one.

    >>> t = NsoTracker()
    >>> [(t := t.step(seen)).mode.name for seen in (True, True, False, True, False)]
    ['ACQUISITION', 'TRACK', 'LOST', 'TRACK', 'LOST']
    """

    mode: NsoMode = NsoMode.SEARCH
    count: int = 0  # frames seen (ACQUISITION) or missed (LOST) in a row
    confirm_frames: int = 2
    max_lost_frames: int = 5

    def __post_init__(self) -> None:
        if self.confirm_frames < 1 or self.max_lost_frames < 0:
            raise ValueError(
                f"NsoTracker expected confirm_frames >= 1 and max_lost_frames >= 0; got "
                f"{self.confirm_frames}, {self.max_lost_frames}"
            )

    @property
    def locked(self) -> bool:
        """Whether this frame's nucleus is reported as a line of sight."""
        return self.mode is NsoMode.TRACK

    def _to(self, mode: NsoMode, count: int = 0) -> NsoTracker:
        return NsoTracker(mode, count, self.confirm_frames, self.max_lost_frames)

    def step(self, nucleus_seen: bool) -> NsoTracker:
        """The tracker after a frame that did (``nucleus_seen``) or did not show the nucleus."""
        m = self.mode
        if nucleus_seen:
            if m in (NsoMode.TRACK, NsoMode.LOST):
                return self._to(NsoMode.TRACK)
            seen = (self.count if m is NsoMode.ACQUISITION else 0) + 1
            return self._to(NsoMode.TRACK) if seen >= self.confirm_frames else self._to(
                NsoMode.ACQUISITION, seen
            )
        if m is NsoMode.TRACK:
            return self._to(NsoMode.LOST, 1) if self.max_lost_frames > 0 else self._to(
                NsoMode.SEARCH
            )
        if m is NsoMode.LOST and self.count < self.max_lost_frames:
            return self._to(NsoMode.LOST, self.count + 1)
        return self._to(NsoMode.SEARCH)
