"""Request and response models of the REST API (the OpenAPI document is built from them).

Assumptions and limitations: timestamps are UTC ISO-8601; metrics a run did not report
(or that were not finite) are null.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from harness.campaigns.store import CampaignView, RunView

__all__ = [
    "BenchPublic",
    "CampaignAccepted",
    "CampaignPublic",
    "CampaignSummary",
    "CampaignsPublic",
    "Health",
    "RunPublic",
]


class CampaignAccepted(BaseModel):
    id: str
    status: str
    n_runs: int
    location: str


class Progress(BaseModel):
    n_runs: int
    finished: int
    counts: dict[str, int]
    fraction: float = Field(ge=0, le=1)


class CampaignSummary(BaseModel):
    id: str
    name: str
    status: str
    mode: str
    bench: str | None
    passed: bool | None
    progress: Progress
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None

    @classmethod
    def from_view(cls, v: CampaignView) -> CampaignSummary:
        return cls(
            id=v.id,
            name=v.name,
            status=v.status,
            mode=v.mode,
            bench=v.bench,
            passed=v.passed,
            progress=Progress(
                n_runs=v.n_runs,
                finished=v.n_finished,
                counts=v.counts,
                fraction=v.n_finished / v.n_runs if v.n_runs else 1.0,
            ),
            created_at=v.created_at,
            started_at=v.started_at,
            finished_at=v.finished_at,
        )


class CampaignsPublic(BaseModel):
    data: list[CampaignSummary]
    count: int


class RunPublic(BaseModel):
    run_index: int
    label: str
    status: str
    overrides: dict[str, Any]
    seed: int
    attempts: int
    metrics: dict[str, float | None]
    artifacts: list[str]
    error: str | None
    started_at: datetime | None
    finished_at: datetime | None

    @classmethod
    def from_view(cls, r: RunView) -> RunPublic:
        return cls(
            run_index=r.run_index,
            label=r.label,
            status=r.status,
            overrides=r.overrides,
            seed=r.seed,
            attempts=r.attempts,
            metrics=r.metrics,
            artifacts=sorted(r.artifacts),
            error=r.error,
            started_at=r.started_at,
            finished_at=r.finished_at,
        )


class CampaignPublic(CampaignSummary):
    spec: dict[str, Any]
    verdict: dict[str, Any] | None
    plots: list[str]
    error: str | None
    runs: list[RunPublic]


class BenchPublic(BaseModel):
    name: str
    locked_by: str | None
    acquired_at: str | None


class Health(BaseModel):
    status: str
    database: str
