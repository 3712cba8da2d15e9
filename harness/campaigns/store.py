"""The run store: campaigns, runs, progress events and bench locks in SQL (SQLAlchemy 2).

SQLite by default (a file, WAL journal so readers never wait for the writer,
``busy_timeout`` so concurrent writers queue instead of failing, ``BEGIN IMMEDIATE`` for
writers so a read-then-write transaction cannot deadlock on lock upgrade — the recipe in
SQLAlchemy's pysqlite notes); PostgreSQL (or anything SQLAlchemy speaks) by URL.

Every state change is one short transaction, and each appends an event row, whose integer id
is the Server-Sent Events id: a client resumes with ``Last-Event-ID`` and misses nothing,
also across a service restart.

Assumptions and limitations: one engine (writer) per campaign at a time — per-campaign event
ids are then increasing; non-finite metric values are stored as null (JSON has no NaN).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Engine,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    func,
    select,
    update,
)
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from harness.campaigns.runner import RunResult, RunSpec

__all__ = [
    "FINISHED_RUN",
    "RAN_RUN",
    "BenchLockView",
    "CampaignView",
    "EventView",
    "RunView",
    "Store",
    "utc_now",
]

FINISHED_RUN = ("succeeded", "failed", "cancelled")
RAN_RUN = ("succeeded", "failed")  # finished by running (a cancelled run never ran)
FINISHED_CAMPAIGN = ("completed", "failed", "cancelled")
_MAX_ERROR_CHARS = 4000  # a stored run error: enough for a traceback, bounded
_Id = BigInteger().with_variant(Integer, "sqlite")  # SQLite autoincrements INTEGER only


def utc_now() -> datetime:
    return datetime.now(UTC)


def _aware(t: datetime | None) -> datetime | None:
    # SQLite hands back naive datetimes; everything stored is UTC.
    return t.replace(tzinfo=UTC) if t is not None and t.tzinfo is None else t


def _finite(metrics: dict[str, float]) -> dict[str, float | None]:
    return {k: (float(v) if math.isfinite(float(v)) else None) for k, v in metrics.items()}


def _columns(row: Base, view: type, exclude: frozenset[str] | set[str] = frozenset()) -> dict:
    """The view's fields read from the row by name: datetimes made UTC-aware, JSON mappings
    never None. A field added to a view and its row needs no copying code."""
    out: dict[str, Any] = {}
    for f in fields(view):
        if f.name in exclude:
            continue
        v = getattr(row, f.name)
        if isinstance(v, datetime):
            v = _aware(v)
        elif v is None and f.name in ("metrics", "artifacts"):
            v = {}
        out[f.name] = v
    return out


class Base(DeclarativeBase):
    pass


class CampaignRow(Base):
    __tablename__ = "campaigns"
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    status: Mapped[str] = mapped_column(String(20), index=True)
    mode: Mapped[str] = mapped_column(String(8))
    bench: Mapped[str | None] = mapped_column(String(64), nullable=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    source_text: Mapped[str] = mapped_column(Text)
    n_runs: Mapped[int] = mapped_column(Integer)
    passed: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    verdict: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    report: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class RunRow(Base):
    __tablename__ = "runs"
    __table_args__ = (UniqueConstraint("campaign_id", "run_index"),)
    id: Mapped[int] = mapped_column(_Id, primary_key=True, autoincrement=True)
    campaign_id: Mapped[str] = mapped_column(ForeignKey("campaigns.id"), index=True)
    run_index: Mapped[int] = mapped_column(Integer)
    label: Mapped[str] = mapped_column(String(64))
    status: Mapped[str] = mapped_column(String(20), index=True)
    scenario_path: Mapped[str] = mapped_column(Text)
    overrides: Mapped[dict[str, Any]] = mapped_column(JSON)
    seed: Mapped[int] = mapped_column(BigInteger)
    out_dir: Mapped[str] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    artifacts: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class EventRow(Base):
    __tablename__ = "events"
    id: Mapped[int] = mapped_column(_Id, primary_key=True, autoincrement=True)
    campaign_id: Mapped[str] = mapped_column(ForeignKey("campaigns.id"), index=True)
    kind: Mapped[str] = mapped_column(String(20))
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class BenchLockRow(Base):
    __tablename__ = "bench_locks"
    bench: Mapped[str] = mapped_column(String(64), primary_key=True)
    campaign_id: Mapped[str] = mapped_column(ForeignKey("campaigns.id"))
    acquired_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


@dataclass(frozen=True, slots=True)
class RunView:
    run_index: int
    label: str
    status: str
    overrides: dict[str, Any]
    seed: int
    attempts: int
    metrics: dict[str, float | None]
    artifacts: dict[str, str]
    error: str | None
    out_dir: str
    scenario_path: str
    started_at: datetime | None
    finished_at: datetime | None

    def spec(self, campaign_id: str) -> RunSpec:
        return RunSpec(
            campaign_id=campaign_id,
            run_index=self.run_index,
            scenario_path=self.scenario_path,
            overrides=dict(self.overrides),
            seed=self.seed,
            out_dir=self.out_dir,
        )


@dataclass(frozen=True, slots=True)
class CampaignView:
    id: str
    name: str
    status: str
    mode: str
    bench: str | None
    spec: dict[str, Any]
    source_text: str
    n_runs: int
    counts: dict[str, int]
    passed: bool | None
    verdict: dict[str, Any] | None
    report: dict[str, Any] | None
    error: str | None
    cancel_requested: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None

    @property
    def n_finished(self) -> int:
        return sum(self.counts.get(s, 0) for s in FINISHED_RUN)


@dataclass(frozen=True, slots=True)
class EventView:
    id: int
    campaign_id: str
    kind: str
    data: dict[str, Any]
    created_at: datetime


@dataclass(frozen=True, slots=True)
class BenchLockView:
    bench: str
    campaign_id: str
    acquired_at: datetime


def _sqlite_engines(url: str) -> tuple[Engine, Engine]:
    def _pragmas(dbapi_conn: Any, _record: Any) -> None:
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.close()

    def _writer_connect(dbapi_conn: Any, record: Any) -> None:
        dbapi_conn.isolation_level = None  # let SQLAlchemy emit BEGIN itself
        _pragmas(dbapi_conn, record)

    def _begin_immediate(conn: Any) -> None:
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    args = {"connect_args": {"check_same_thread": False, "timeout": 30}}
    writer = create_engine(url, **args)
    event.listen(writer, "connect", _writer_connect)
    event.listen(writer, "begin", _begin_immediate)
    reader = create_engine(url, **args)
    event.listen(reader, "connect", _pragmas)
    return writer, reader


class Store:
    """Campaign and run records behind one small API; every method is one transaction."""

    def __init__(self, url: str = "sqlite:///comet_hil.db") -> None:
        self.url = url
        if url.startswith("sqlite"):
            self._writer, self._reader = _sqlite_engines(url)
        else:
            self._writer = self._reader = create_engine(url, pool_pre_ping=True)
        Base.metadata.create_all(self._writer)

    def close(self) -> None:
        self._writer.dispose()
        self._reader.dispose()

    # writers -------------------------------------------------------------------------

    def _event(self, s: Session, campaign_id: str, kind: str, data: dict[str, Any]) -> None:
        s.add(EventRow(campaign_id=campaign_id, kind=kind, data=data, created_at=utc_now()))

    def create_campaign(
        self,
        campaign_id: str,
        name: str,
        mode: str,
        bench: str | None,
        spec: dict[str, Any],
        source_text: str,
        runs: Sequence[tuple[str, RunSpec]],
    ) -> str | None:
        """Create the campaign and its pending runs; with a bench, take its lock in the same
        transaction. Returns the holder's id (and creates nothing) if the bench is busy."""
        with Session(self._writer) as s, s.begin():
            if bench is not None:
                held = s.get(BenchLockRow, bench)
                if held is not None:
                    return held.campaign_id
            s.add(
                CampaignRow(
                    id=campaign_id,
                    name=name,
                    status="queued",
                    mode=mode,
                    bench=bench,
                    spec=spec,
                    source_text=source_text,
                    n_runs=len(runs),
                    created_at=utc_now(),
                )
            )
            s.flush()
            s.add_all(
                RunRow(
                    campaign_id=campaign_id,
                    run_index=r.run_index,
                    label=label,
                    status="pending",
                    scenario_path=r.scenario_path,
                    overrides=r.overrides,
                    seed=r.seed,
                    out_dir=r.out_dir,
                    attempts=0,
                    metrics={},
                    artifacts={},
                )
                for label, r in runs
            )
            if bench is not None:
                s.add(BenchLockRow(bench=bench, campaign_id=campaign_id, acquired_at=utc_now()))
            self._event(s, campaign_id, "status", {"status": "queued", "n_runs": len(runs)})
        return None

    def set_campaign_status(self, campaign_id: str, status: str, **fields: Any) -> None:
        now = utc_now()
        values: dict[str, Any] = {"status": status, **fields}
        if status == "running":
            values.setdefault("started_at", now)
        if status in FINISHED_CAMPAIGN:
            values["finished_at"] = now
        with Session(self._writer) as s, s.begin():
            s.execute(update(CampaignRow).where(CampaignRow.id == campaign_id).values(**values))
            data = {"status": status}
            if "passed" in fields:
                data["passed"] = fields["passed"]
            if fields.get("error"):
                data["error"] = fields["error"]
            self._event(s, campaign_id, "status", data)

    def request_cancel(self, campaign_id: str) -> None:
        with Session(self._writer) as s, s.begin():
            s.execute(
                update(CampaignRow)
                .where(CampaignRow.id == campaign_id)
                .values(cancel_requested=True)
            )
            self._event(s, campaign_id, "cancel", {"requested": True})

    def mark_running(
        self, campaign_id: str, run_indices: Iterable[int], out_dir: str | None = None
    ) -> None:
        """Runs dispatched; ``out_dir``: the folder this attempt writes (a fresh one on resume)."""
        values: dict[str, Any] = {"status": "running", "started_at": utc_now()}
        if out_dir is not None:
            values["out_dir"] = out_dir
        with Session(self._writer) as s, s.begin():
            s.execute(
                update(RunRow)
                .where(RunRow.campaign_id == campaign_id, RunRow.run_index.in_(list(run_indices)))
                .values(**values)
            )

    def record_result(
        self, campaign_id: str, run_index: int, result: RunResult, attempts: int
    ) -> None:
        """Store a run's outcome, once: a run already finished keeps its first result."""
        metrics = _finite(result.metrics)
        with Session(self._writer) as s, s.begin():
            done = s.execute(
                update(RunRow)
                .where(
                    RunRow.campaign_id == campaign_id,
                    RunRow.run_index == run_index,
                    RunRow.status.not_in(FINISHED_RUN),
                )
                .values(
                    status=result.status,
                    metrics=metrics,
                    artifacts=dict(result.artifacts),
                    error=None if result.error is None else result.error[:_MAX_ERROR_CHARS],
                    attempts=RunRow.attempts + attempts,
                    finished_at=utc_now(),
                )
            ).rowcount
            if done:
                self._event(
                    s,
                    campaign_id,
                    "run",
                    {
                        "run_index": run_index,
                        "status": result.status,
                        "metrics": metrics,
                        "error": (result.error or "")[:500] or None,
                    },
                )

    def mark_interrupted(self, campaign_id: str) -> int:
        """Runs left 'running' by a dead process become 'interrupted' (to be re-run)."""
        with Session(self._writer) as s, s.begin():
            n = s.execute(
                update(RunRow)
                .where(RunRow.campaign_id == campaign_id, RunRow.status == "running")
                .values(status="interrupted")
            ).rowcount
            if n:
                self._event(s, campaign_id, "interrupted", {"runs": n})
            return int(n)

    def set_run_status(self, campaign_id: str, run_indices: Iterable[int], status: str) -> int:
        """Set unfinished runs (all if ``run_indices`` is empty) to ``status``."""
        idx = list(run_indices)
        with Session(self._writer) as s, s.begin():
            q = update(RunRow).where(
                RunRow.campaign_id == campaign_id, RunRow.status.not_in(FINISHED_RUN)
            )
            if idx:
                q = q.where(RunRow.run_index.in_(idx))
            values: dict[str, Any] = {"status": status}
            if status in FINISHED_RUN:
                values["finished_at"] = utc_now()
            n = int(s.execute(q.values(**values)).rowcount)
            if n:
                self._event(s, campaign_id, "runs", {"status": status, "runs": n})
            return n

    def acquire_bench(self, bench: str, campaign_id: str) -> str | None:
        """Take ``bench`` for ``campaign_id``; returns the holder if another campaign has it."""
        try:
            with Session(self._writer) as s, s.begin():
                row = s.get(BenchLockRow, bench)
                if row is not None:
                    return None if row.campaign_id == campaign_id else row.campaign_id
                s.add(BenchLockRow(bench=bench, campaign_id=campaign_id, acquired_at=utc_now()))
        except IntegrityError:
            holder = self.bench_holder(bench)
            return None if holder == campaign_id else holder
        return None

    def release_bench(self, bench: str, campaign_id: str) -> None:
        with Session(self._writer) as s, s.begin():
            row = s.get(BenchLockRow, bench)
            if row is not None and row.campaign_id == campaign_id:
                s.delete(row)

    # readers -------------------------------------------------------------------------

    def _view(self, s: Session, row: CampaignRow) -> CampaignView:
        counts = dict(
            s.execute(
                select(RunRow.status, func.count())
                .where(RunRow.campaign_id == row.id)
                .group_by(RunRow.status)
            ).all()
        )
        return CampaignView(
            **_columns(row, CampaignView, exclude={"counts"}),
            counts={str(k): int(v) for k, v in counts.items()},
        )

    def get_campaign(self, campaign_id: str) -> CampaignView | None:
        with Session(self._reader) as s:
            row = s.get(CampaignRow, campaign_id)
            return None if row is None else self._view(s, row)

    def list_campaigns(self, limit: int = 100, offset: int = 0) -> list[CampaignView]:
        with Session(self._reader) as s:
            rows = s.scalars(
                select(CampaignRow)
                .order_by(CampaignRow.created_at.desc(), CampaignRow.id)
                .limit(limit)
                .offset(offset)
            ).all()
            return [self._view(s, r) for r in rows]

    def unfinished_campaigns(self) -> list[str]:
        with Session(self._reader) as s:
            return list(
                s.scalars(
                    select(CampaignRow.id)
                    .where(CampaignRow.status.in_(("queued", "running")))
                    .order_by(CampaignRow.created_at)
                ).all()
            )

    def runs(self, campaign_id: str) -> list[RunView]:
        with Session(self._reader) as s:
            rows = s.scalars(
                select(RunRow).where(RunRow.campaign_id == campaign_id).order_by(RunRow.run_index)
            ).all()
            return [RunView(**_columns(r, RunView)) for r in rows]

    def events_after(
        self, campaign_id: str, after_id: int = 0, limit: int = 500
    ) -> list[EventView]:
        with Session(self._reader) as s:
            rows = s.scalars(
                select(EventRow)
                .where(EventRow.campaign_id == campaign_id, EventRow.id > after_id)
                .order_by(EventRow.id)
                .limit(limit)
            ).all()
            return [
                EventView(r.id, r.campaign_id, r.kind, r.data, _aware(r.created_at) or utc_now())
                for r in rows
            ]

    def cancel_requested(self, campaign_id: str) -> bool:
        with Session(self._reader) as s:
            return bool(
                s.scalar(select(CampaignRow.cancel_requested).where(CampaignRow.id == campaign_id))
            )

    def bench_locks(self) -> list[BenchLockView]:
        with Session(self._reader) as s:
            rows = s.scalars(select(BenchLockRow).order_by(BenchLockRow.bench)).all()
            return [
                BenchLockView(r.bench, r.campaign_id, _aware(r.acquired_at) or utc_now())
                for r in rows
            ]

    def bench_holder(self, bench: str) -> str | None:
        with Session(self._reader) as s:
            row = s.get(BenchLockRow, bench)
            return None if row is None else row.campaign_id
