"""HIL bench locks: one hardware campaign per bench at a time.

A lock is a row in the store (keyed by bench name), so it holds across processes and
restarts: a campaign that was interrupted keeps its bench and takes it up again on resume.

Assumptions and limitations: a lock is released when its campaign finishes (completed,
failed or cancelled); a campaign deleted by hand from the database leaves its lock behind.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from harness.campaigns.store import Store

__all__ = ["BenchBusyError", "BenchState", "acquire_bench", "bench_states"]


class BenchBusyError(RuntimeError):
    """The bench is held by another campaign."""

    def __init__(self, bench: str, holder: str) -> None:
        self.bench = bench
        self.holder = holder
        super().__init__(f"bench {bench!r} is busy: campaign {holder} holds it")


@dataclass(frozen=True, slots=True)
class BenchState:
    name: str
    locked_by: str | None
    acquired_at: str | None


def acquire_bench(store: Store, bench: str, campaign_id: str) -> None:
    """Take the bench for ``campaign_id`` or raise :class:`BenchBusyError`."""
    holder = store.acquire_bench(bench, campaign_id)
    if holder is not None:
        raise BenchBusyError(bench, holder)


def bench_states(store: Store, configured: Iterable[str]) -> list[BenchState]:
    """Every configured bench (and any locked one not configured) with its lock holder."""
    locks = {lk.bench: lk for lk in store.bench_locks()}
    names = sorted(set(configured) | set(locks))
    return [
        BenchState(
            name=n,
            locked_by=locks[n].campaign_id if n in locks else None,
            acquired_at=locks[n].acquired_at.isoformat() if n in locks else None,
        )
        for n in names
    ]
