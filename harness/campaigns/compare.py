"""Campaign results side by side: per-metric statistics over runs, their units, and the
deltas between two campaigns (or one campaign and its stored baseline) with their
run-to-run spread.

A delta is ``a − b`` of the means over succeeded runs. Its spread is the standard error of
that difference, ``se = sqrt(s_a²/n_a + s_b²/n_b)`` with ``s`` the sample standard deviation
over runs (ddof = 1; Welch's unequal-variance form), so ``z = delta / se`` says how many
spreads apart the campaigns are. With the campaigns' common random numbers (every point sees
the same seeds) this is conservative. Against a baseline (one stored value per
``metric:stat``) the delta is ``stat(a) − baseline`` and the allowance is the campaign's own
``rel_tol·|baseline| + abs_tol`` — the same rule as the nightly verdict.

Assumptions and limitations: a metric's unit is read from its name's suffix (the project's
convention, DESIGN.md §3); a metric without a known suffix has no unit. Runs are grouped by
case label and the overrides beyond the case's own (grid and zip values; seeds pooled);
groups are matched between campaigns by that key, so the same case of two campaigns whose
cases differ in a setting (the change under test) is compared case by case.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from harness.campaigns.schema import Campaign
from harness.campaigns.store import CampaignView, RunView
from harness.campaigns.thresholds import aggregate

__all__ = [
    "MetricDelta",
    "Stats",
    "compare_campaigns",
    "compare_with_baseline",
    "case_overrides",
    "group_key",
    "group_runs",
    "metric_stats",
    "unit_of",
]

# Longest suffix first: "_urad2_hz" must win over "_hz".
_UNITS: tuple[tuple[str, str], ...] = (
    ("_urad2_hz", "µrad²/Hz"),
    ("_urad", "µrad"),
    ("_arcsec", "arcsec"),
    ("_deg", "deg"),
    ("_rad_s", "rad/s"),
    ("_rad", "rad"),
    ("_km_s", "km/s"),
    ("_km", "km"),
    ("_ms", "ms"),
    ("_hz", "Hz"),
    ("_s", "s"),
    ("_fraction", "fraction"),
    ("_i_over_f", "I/F"),
    ("packets_lost", "packets"),
    ("impacts", "count"),
    ("frames", "count"),
)


def unit_of(metric: str) -> str:
    """The unit a metric's name carries (``cob_error_rms_urad`` → ``µrad``), or ``""``.

    >>> unit_of("cob_error_psd_peak_urad2_hz"), unit_of("lock_fraction"), unit_of("x")
    ('µrad²/Hz', 'fraction', '')
    """
    for suffix, unit in _UNITS:
        if metric.endswith(suffix):
            return unit
    return ""


@dataclass(frozen=True, slots=True)
class Stats:
    """A metric over runs: count, mean, sample standard deviation (None below 2 runs)."""

    n: int
    mean: float | None
    std: float | None
    min: float | None
    max: float | None

    @classmethod
    def of(cls, values: Sequence[float]) -> Stats:
        a = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
        if a.size == 0:
            return cls(0, None, None, None, None)
        std = float(np.std(a, ddof=1)) if a.size > 1 else None
        return cls(int(a.size), float(a.mean()), std, float(a.min()), float(a.max()))


def _values(runs: Sequence[RunView], metric: str) -> list[float]:
    return [
        float(v)
        for r in runs
        if r.status == "succeeded" and (v := r.metrics.get(metric)) is not None
    ]


def metric_stats(runs: Sequence[RunView], metric: str) -> Stats:
    """``metric`` over the succeeded runs that reported it."""
    return Stats.of(_values(runs, metric))


def group_key(run: RunView, case_overrides: dict[str, dict[str, Any]] | None = None) -> str:
    """Case label and the overrides the case itself does not set (grid, zip): the runs that
    differ only by seed share it. Without ``case_overrides`` every override is shown."""
    own = (case_overrides or {}).get(run.label, {})
    extra = {k: v for k, v in run.overrides.items() if k not in own or own[k] != v}
    if not extra:
        return run.label
    return f"{run.label} {json.dumps(extra, sort_keys=True)}"


def case_overrides(spec: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """{case label: its overrides} of a stored campaign spec."""
    return {c.label: dict(c.overrides) for c in Campaign.model_validate(spec).vary.cases}


def group_runs(
    runs: Sequence[RunView], cases: dict[str, dict[str, Any]] | None = None
) -> dict[str, list[RunView]]:
    """Runs by :func:`group_key`, groups in run-index order of their first run."""
    groups: dict[str, list[RunView]] = {}
    for r in sorted(runs, key=lambda r: r.run_index):
        groups.setdefault(group_key(r, cases), []).append(r)
    return groups


def better_direction(campaign: Campaign, metric: str) -> str | None:
    """``"lower"`` or ``"higher"`` from the campaign's threshold on ``metric`` (None: none)."""
    for t in campaign.thresholds:
        if t.metric == metric:
            return "lower" if t.le is not None else "higher"
    return None


@dataclass(frozen=True, slots=True)
class MetricDelta:
    """``a − b`` of one metric with its spread; ``worse`` uses the threshold's direction."""

    metric: str
    unit: str
    a: Stats
    b: Stats
    delta: float | None
    se: float | None  # standard error of the delta [metric's unit]
    z: float | None  # delta / se
    better: str | None  # "lower" | "higher" | None
    worse: bool | None  # a is worse than b by more than 2 spreads

    @classmethod
    def of(cls, metric: str, a: Stats, b: Stats, better: str | None) -> MetricDelta:
        delta = se = z = None
        worse = None
        if a.mean is not None and b.mean is not None:
            delta = a.mean - b.mean
            parts = [s * s / n for s, n in ((a.std, a.n), (b.std, b.n)) if s is not None]
            se = math.sqrt(sum(parts)) if parts else None
            z = delta / se if se else None
            if better is not None:
                signed = delta if better == "lower" else -delta
                worse = bool(signed > 2.0 * se) if se else bool(signed > 0)
        return cls(metric, unit_of(metric), a, b, delta, se, z, better, worse)


def _summary(view: CampaignView) -> dict[str, Any]:
    return {"id": view.id, "name": view.name, "status": view.status, "n_runs": view.n_runs,
            "passed": view.passed, "created_at": view.created_at.isoformat()}


def compare_campaigns(
    a: CampaignView, runs_a: Sequence[RunView], b: CampaignView, runs_b: Sequence[RunView]
) -> dict[str, Any]:
    """Every metric of ``a`` (then those only ``b`` has): deltas overall and per group."""
    camp_a = Campaign.model_validate(a.spec)
    camp_b = Campaign.model_validate(b.spec)
    metrics = list(dict.fromkeys([*camp_a.metrics, *camp_b.metrics]))

    def deltas(ra: Sequence[RunView], rb: Sequence[RunView]) -> list[dict[str, Any]]:
        return [
            asdict(MetricDelta.of(m, metric_stats(ra, m), metric_stats(rb, m),
                                  better_direction(camp_a, m) or better_direction(camp_b, m)))
            for m in metrics
        ]

    ga = group_runs(runs_a, case_overrides(a.spec))
    gb = group_runs(runs_b, case_overrides(b.spec))
    groups = [
        {"group": k, "metrics": deltas(ga[k], gb[k])} for k in ga if k in gb
    ]
    return {
        "kind": "campaigns",
        "a": _summary(a),
        "b": _summary(b),
        "metrics": deltas(runs_a, runs_b),
        "groups": groups,
        "unmatched_groups": {"a": [k for k in ga if k not in gb],
                             "b": [k for k in gb if k not in ga]},
    }


def compare_with_baseline(
    a: CampaignView, runs_a: Sequence[RunView], baseline: dict[str, float]
) -> dict[str, Any]:
    """Each threshold statistic of ``a`` against the stored baseline value."""
    camp = Campaign.model_validate(a.spec)
    rel = camp.baseline.rel_tol if camp.baseline else 0.0
    ab = camp.baseline.abs_tol if camp.baseline else 0.0
    rows = []
    for t in camp.thresholds:
        key = f"{t.metric}:{t.stat}"
        values = _values(runs_a, t.metric)
        value = aggregate(values, t.stat) if values else None
        base = baseline.get(key)
        delta = value - base if value is not None and base is not None else None
        allowed = rel * abs(base) + ab if base is not None else None
        better = "lower" if t.le is not None else "higher"
        worse = None
        if delta is not None and allowed is not None:
            worse = bool((delta if better == "lower" else -delta) > allowed)
        rows.append({
            "metric": t.metric, "stat": t.stat, "unit": unit_of(t.metric), "value": value,
            "baseline": base, "delta": delta, "allowed": allowed,
            "spread": asdict(Stats.of(values)), "better": better, "worse": worse,
        })
    return {"kind": "baseline", "a": _summary(a),
            "b": {"baseline": camp.baseline.path if camp.baseline else None,
                  "rel_tol": rel, "abs_tol": ab},
            "metrics": rows}
