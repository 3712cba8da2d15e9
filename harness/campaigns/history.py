"""Nightly history: each recorded campaign's metrics with the commit it ran on, in a table
of the run store's database, so a regression shows as a trend night by night.

One row per recorded campaign (recording the same campaign again replaces its row): the
campaign's name (the history's key), id, the commit (40 hex digits, or ``unknown`` outside a
git checkout) and whether the tree had uncommitted changes, when the campaign finished, its
status and verdict, each metric's statistics over the succeeded runs, the threshold checks
(value, bound, baseline, pass/fail) and the baseline values in force.

The table lives beside the store's tables and is created idempotently (``CREATE TABLE IF NOT
EXISTS`` through SQLAlchemy's ``checkfirst``), so a fresh clone's first ``--record-history``
creates it and an existing database gains it without a migration.

Assumptions and limitations: the commit is the checkout's (``git rev-parse HEAD`` in the
working directory) unless given; entries are ordered by the campaign's finish time.
"""

from __future__ import annotations

import subprocess
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import JSON, Boolean, DateTime, Integer, String, delete, func, select
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from harness.campaigns.compare import metric_stats, unit_of
from harness.campaigns.schema import Campaign
from harness.campaigns.store import FINISHED_CAMPAIGN, Store, utc_now
from harness.campaigns.thresholds import load_baseline

__all__ = ["HistoryEntry", "HistoryError", "HistoryStore", "checkout_commit"]

_UNKNOWN = "unknown"


class HistoryError(ValueError):
    """A campaign that cannot be recorded (not found, or not finished)."""


class _Base(DeclarativeBase):
    pass


class HistoryRow(_Base):
    __tablename__ = "campaign_history"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    campaign_name: Mapped[str] = mapped_column(String(200), index=True)
    campaign_id: Mapped[str] = mapped_column(String(36), unique=True)
    commit: Mapped[str] = mapped_column(String(64))
    dirty: Mapped[bool] = mapped_column(Boolean)
    status: Mapped[str] = mapped_column(String(20))
    passed: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    n_runs: Mapped[int] = mapped_column(Integer)
    n_succeeded: Mapped[int] = mapped_column(Integer)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)  # metric → Stats + unit
    checks: Mapped[list[Any]] = mapped_column(JSON)  # the verdict's checks
    baseline: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    finished_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


@dataclass(frozen=True, slots=True)
class HistoryEntry:
    campaign_name: str
    campaign_id: str
    commit: str
    dirty: bool
    status: str
    passed: bool | None
    n_runs: int
    n_succeeded: int
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    baseline: dict[str, float] | None
    finished_at: datetime
    recorded_at: datetime

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["finished_at"] = self.finished_at.isoformat()
        d["recorded_at"] = self.recorded_at.isoformat()
        return d


def checkout_commit(cwd: str | Path | None = None) -> tuple[str, bool]:
    """(HEAD's commit, whether tracked files differ from it) of the git checkout at ``cwd``;
    (``"unknown"``, False) outside a checkout or without git."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10,
            check=True,
        ).stdout.strip()
        changes = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
            capture_output=True, text=True, timeout=30, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return _UNKNOWN, False
    return head, bool(changes)


def _aware(t: datetime) -> datetime:
    # SQLite hands back naive datetimes; everything stored is UTC.
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t


def _entry(r: HistoryRow) -> HistoryEntry:
    return HistoryEntry(
        campaign_name=r.campaign_name, campaign_id=r.campaign_id, commit=r.commit,
        dirty=r.dirty, status=r.status, passed=r.passed, n_runs=r.n_runs,
        n_succeeded=r.n_succeeded, metrics=r.metrics, checks=r.checks, baseline=r.baseline,
        finished_at=_aware(r.finished_at), recorded_at=_aware(r.recorded_at),
    )


class HistoryStore:
    """The history table in a :class:`Store`'s database (its writer and reader engines)."""

    def __init__(self, store: Store) -> None:
        # The store's own engines: SQLite's WAL/BEGIN IMMEDIATE set-up applies here too.
        self._writer = store._writer  # noqa: SLF001 - same package, one database
        self._reader = store._reader  # noqa: SLF001
        self._store = store
        _Base.metadata.create_all(self._writer, checkfirst=True)

    def record(self, campaign_id: str, commit: str, dirty: bool = False) -> HistoryEntry:
        """Record a finished campaign's metrics (replacing an earlier record of it)."""
        view = self._store.get_campaign(campaign_id)
        if view is None:
            raise HistoryError(f"no campaign with id {campaign_id!r} in {self._store.url}")
        if view.status not in FINISHED_CAMPAIGN:
            raise HistoryError(
                f"campaign {campaign_id} is {view.status}; only a finished campaign "
                f"({', '.join(FINISHED_CAMPAIGN)}) can be recorded"
            )
        campaign = Campaign.model_validate(view.spec)
        runs = self._store.runs(campaign_id)
        metrics = {
            m: {**asdict(metric_stats(runs, m)), "unit": unit_of(m)} for m in campaign.metrics
        }
        baseline = None
        if campaign.baseline is not None:
            try:
                baseline = load_baseline(campaign.baseline.path)
            except (ValueError, OSError):
                baseline = None  # the verdict already reported it; history keeps going
        row = HistoryRow(
            campaign_name=view.name, campaign_id=view.id, commit=commit, dirty=dirty,
            status=view.status, passed=view.passed, n_runs=view.n_runs,
            n_succeeded=view.counts.get("succeeded", 0), metrics=metrics,
            checks=list((view.verdict or {}).get("checks", [])), baseline=baseline,
            finished_at=view.finished_at or utc_now(), recorded_at=utc_now(),
        )
        with Session(self._writer) as s, s.begin():
            s.execute(delete(HistoryRow).where(HistoryRow.campaign_id == campaign_id))
            s.add(row)
            s.flush()
            entry = _entry(row)
        return entry

    def entries(self, campaign_name: str, limit: int = 365) -> list[HistoryEntry]:
        """The last ``limit`` records of ``campaign_name``, oldest first."""
        with Session(self._reader) as s:
            rows = s.scalars(
                select(HistoryRow)
                .where(HistoryRow.campaign_name == campaign_name)
                .order_by(HistoryRow.finished_at.desc(), HistoryRow.id.desc())
                .limit(limit)
            ).all()
            return [_entry(r) for r in reversed(rows)]

    def names(self) -> list[tuple[str, int]]:
        """Every recorded campaign name with its number of records."""
        with Session(self._reader) as s:
            rows = s.execute(
                select(HistoryRow.campaign_name, func.count())
                .group_by(HistoryRow.campaign_name)
                .order_by(HistoryRow.campaign_name)
            ).all()
            return [(str(n), int(c)) for n, c in rows]
