"""Request and response models of the REST API (the OpenAPI document is built from them).

Assumptions and limitations: timestamps are UTC ISO-8601; metrics a run did not report
(or that were not finite) are null.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from harness.campaigns.store import RAN_RUN, CampaignView, RunView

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
    """``finished``: runs that ran to an end (succeeded or failed); cancelled runs did not
    run, so a cancelled campaign shows how far it got, not 100 %."""

    n_runs: int
    finished: int
    counts: dict[str, int]
    fraction: float = Field(ge=0, le=1)

    @classmethod
    def from_counts(cls, n_runs: int, counts: dict[str, int]) -> Progress:
        ran = sum(counts.get(s, 0) for s in RAN_RUN)
        return cls(
            n_runs=n_runs, finished=ran, counts=counts, fraction=ran / n_runs if n_runs else 1.0
        )


_FROM_VIEW = ConfigDict(from_attributes=True)  # fields are read from the view by name


class CampaignSummary(BaseModel):
    model_config = _FROM_VIEW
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
        return cls.model_validate(_with_progress(v, cls))


def _with_progress(v: CampaignView, cls: type[BaseModel]) -> dict[str, Any]:
    """The model's fields read from the view, plus the computed progress."""
    data = {name: getattr(v, name) for name in cls.model_fields if hasattr(v, name)}
    data["progress"] = Progress.from_counts(v.n_runs, v.counts)
    return data


class CampaignsPublic(BaseModel):
    data: list[CampaignSummary]
    count: int


class RunPublic(BaseModel):
    model_config = _FROM_VIEW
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

    @field_validator("artifacts", mode="before")
    @classmethod
    def _names(cls, v: Any) -> Any:
        return sorted(v) if isinstance(v, dict) else v  # the names; paths stay server-side

    @classmethod
    def from_view(cls, r: RunView) -> RunPublic:
        return cls.model_validate(r)


class CampaignPublic(CampaignSummary):
    spec: dict[str, Any]
    verdict: dict[str, Any] | None
    plots: list[str]
    error: str | None
    runs: list[RunPublic]

    @classmethod
    def from_views(cls, v: CampaignView, runs: list[RunView]) -> CampaignPublic:  # type: ignore[override]
        data = _with_progress(v, cls)
        data["plots"] = sorted((v.report or {}).get("plots", {}))
        data["runs"] = [RunPublic.from_view(r) for r in runs]
        return cls.model_validate(data)


class BenchPublic(BaseModel):
    name: str
    locked_by: str | None
    acquired_at: str | None


class Health(BaseModel):
    status: str
    database: str
