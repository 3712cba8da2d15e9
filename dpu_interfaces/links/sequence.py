"""Incoming CCSDS sequence-count accounting that survives a peer restart, swaps and duplicates.

``SequenceTracker.observe(seq)`` classifies each packet's 14-bit count against the last one
and keeps the counts of ``LinkStats``:

- the next count: in order;
- a step ahead of at most ``max_gap``: the counts skipped are *dropped* (remembered as missing
  for a while, in case they are only late);
- a count that was missing: it came late — *out of order*, and no longer dropped (a swap of two
  packets is one out-of-order packet, not a drop and an out-of-order);
- a count seen within the last ``window`` packets: a *duplicate*, to be discarded;
- anything else (a jump back past the window, or ahead by more than ``max_gap``): the sender
  started counting again (a restart): a *sequence reset*, and counting rebases on it instead of
  reading it as thousands of lost or reordered packets. ``rebase(seq)`` does the same when the
  peer says it restarted (a new ``DpuStatus.boot_id``).

Assumptions and limitations: ``max_gap`` (default 256 packets, 25 s of 10 Hz telemetry, more
than any watchdog lets pass) is the largest loss still counted as loss; a real loss larger
than that is counted as one reset. Duplicates are recognised within ``window`` packets only.
"""

from __future__ import annotations

import collections
import enum

__all__ = ["SeqVerdict", "SequenceTracker"]


class SeqVerdict(enum.Enum):
    IN_ORDER = "in_order"
    GAP = "gap"  # ahead: some packets dropped before this one
    LATE = "late"  # a count that was missing: out of order, delivered
    DUPLICATE = "duplicate"  # already seen: discard
    RESET = "reset"  # the sender's count restarted: rebased


class SequenceTracker:
    """Counts dropped, out-of-order, duplicate packets and sequence resets of one sender."""

    def __init__(self, modulo: int, window: int = 64, max_gap: int = 256) -> None:
        if not 0 < window < modulo // 4 or not 0 < max_gap < modulo // 2:
            raise ValueError(
                f"Need 0 < window < modulo/4 and 0 < max_gap < modulo/2, got window={window}, "
                f"max_gap={max_gap}, modulo={modulo}"
            )
        self.modulo, self.window, self.max_gap = modulo, window, max_gap
        self.dropped = 0
        self.out_of_order = 0
        self.duplicates = 0
        self.resets = 0
        self._last: int | None = None
        self._recent: collections.deque[int] = collections.deque(maxlen=window)
        self._missing: set[int] = set()

    def rebase(self, seq: int) -> None:
        """Start counting afresh at ``seq`` (the peer restarted)."""
        self._last = seq
        self._recent.clear()
        self._recent.append(seq)
        self._missing.clear()

    def observe(self, seq: int) -> SeqVerdict:
        m = self.modulo
        if self._last is None:
            self.rebase(seq)
            return SeqVerdict.IN_ORDER
        ahead = (seq - self._last) % m
        if 0 < ahead <= self.max_gap + 1:
            for k in range(1, ahead):
                self._missing.add((self._last + k) % m)
            self.dropped += ahead - 1
            self._last = seq
            self._recent.append(seq)
            self._prune()
            return SeqVerdict.IN_ORDER if ahead == 1 else SeqVerdict.GAP
        if seq in self._missing:
            self._missing.discard(seq)
            self.dropped -= 1
            self.out_of_order += 1
            self._recent.append(seq)
            return SeqVerdict.LATE
        if seq in self._recent:
            self.duplicates += 1
            return SeqVerdict.DUPLICATE
        self.resets += 1
        self.rebase(seq)
        return SeqVerdict.RESET

    def _prune(self) -> None:
        # A count missing for more than a window of packets is lost for good.
        m, last, w = self.modulo, self._last, self.window
        if len(self._missing) > w:
            self._missing = {s for s in self._missing if (last - s) % m <= w}
