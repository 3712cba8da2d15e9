"""Pass/fail thresholds and the stored baseline: the nightly regression verdict.

Each threshold aggregates one metric over the campaign's succeeded runs (max, min, mean,
median or 95th percentile — numpy's linear interpolation) and compares it with its bound
(``le``: lower is better; ``ge``: higher is better). With a baseline, the same statistic must
also not be worse than the stored value by more than ``rel_tol·|baseline| + abs_tol``.
A failed run, or a run without the metric, fails the verdict: a regression that crashes
must not pass.

Assumptions and limitations: the baseline file is JSON ``{"<metric>:<stat>": value}``,
written by :func:`baseline_from_verdict` from a run one trusts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.campaigns.schema import Campaign, Threshold

__all__ = [
    "Check",
    "Verdict",
    "aggregate",
    "baseline_from_verdict",
    "evaluate",
    "load_baseline",
    "write_baseline",
]


@dataclass(frozen=True, slots=True)
class Check:
    metric: str
    stat: str
    value: float | None
    bound: float
    direction: str  # "le" or "ge"
    baseline: float | None
    passed: bool
    reason: str


@dataclass(frozen=True, slots=True)
class Verdict:
    passed: bool
    checks: tuple[Check, ...]
    failed_runs: tuple[int, ...]

    def as_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "checks": [asdict(c) for c in self.checks],
            "failed_runs": list(self.failed_runs),
        }


def aggregate(values: Sequence[float], stat: str) -> float:
    """``stat`` of ``values`` (non-empty)."""
    a = np.asarray(values, dtype=np.float64)
    if stat == "p95":
        return float(np.percentile(a, 95))
    return float({"max": np.max, "min": np.min, "mean": np.mean, "median": np.median}[stat](a))


def _key(t: Threshold) -> str:
    return f"{t.metric}:{t.stat}"


def _check(t: Threshold, values: list[float], base: float | None, rel: float, ab: float) -> Check:
    bound = t.le if t.le is not None else t.ge
    assert bound is not None
    direction = "le" if t.le is not None else "ge"
    if not values:
        return Check(t.metric, t.stat, None, bound, direction, base, False, "no run reported it")
    v = aggregate(values, t.stat)
    ok = v <= bound if direction == "le" else v >= bound
    reason = f"{t.stat}({t.metric}) = {v:.6g} {'≤' if direction == 'le' else '≥'} {bound:.6g}"
    if not ok:
        reason = f"{t.stat}({t.metric}) = {v:.6g} violates the bound {direction} {bound:.6g}"
    if ok and base is not None:
        slack = rel * abs(base) + ab
        worse = v - base if direction == "le" else base - v
        if worse > slack:
            ok = False
            reason = (
                f"{t.stat}({t.metric}) = {v:.6g} regressed from the baseline {base:.6g} "
                f"by {worse:.6g} (allowed {slack:.6g})"
            )
    return Check(t.metric, t.stat, v, bound, direction, base, ok, reason)


def evaluate(
    campaign: Campaign,
    runs: Sequence[tuple[int, str, dict[str, float | None]]],
    baseline: dict[str, float] | None = None,
) -> Verdict:
    """The verdict over ``runs`` = (run_index, status, metrics)."""
    failed = tuple(i for i, status, _ in runs if status != "succeeded")
    rel = campaign.baseline.rel_tol if campaign.baseline else 0.0
    ab = campaign.baseline.abs_tol if campaign.baseline else 0.0
    checks = []
    for t in campaign.thresholds:
        values = [
            float(m[t.metric])
            for _, status, m in runs
            if status == "succeeded"
            and m.get(t.metric) is not None
            and math.isfinite(float(m[t.metric]))  # type: ignore[arg-type]
        ]
        base = baseline.get(_key(t)) if baseline else None
        checks.append(_check(t, values, base, rel, ab))
    passed = not failed and all(c.passed for c in checks)
    return Verdict(passed=passed, checks=tuple(checks), failed_runs=failed)


def baseline_from_verdict(verdict: Verdict) -> dict[str, float]:
    return {f"{c.metric}:{c.stat}": c.value for c in verdict.checks if c.value is not None}


def load_baseline(path: str | Path, max_bytes: int = 1_000_000) -> dict[str, float] | None:
    """The baseline's values, or None if there is no file yet.

    Errors name the file, the line or the offending key, never the file's content (a
    baseline path comes from a campaign file, which may come from a client)."""
    p = Path(path)
    if not p.is_file():
        return None
    if p.stat().st_size > max_bytes:
        raise ValueError(f"{p.name}: a baseline of {p.stat().st_size} bytes (limit {max_bytes})")
    try:
        data = json.loads(p.read_text(), parse_constant=_refuse_constant)
    except (ValueError, RecursionError) as err:
        line = getattr(err, "lineno", None)
        raise ValueError(f"{p.name}:{line or '?'}: not a JSON baseline") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p.name}: expected a JSON object of metric:stat → number")
    bad = [k for k, v in data.items() if not isinstance(v, int | float) or isinstance(v, bool)]
    if bad:
        raise ValueError(
            f"{p.name}: expected a number for every metric:stat key; {len(bad)} are not"
        )
    return {str(k): float(v) for k, v in data.items()}


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a baseline value")


def write_baseline(path: str | Path, values: dict[str, float]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(values, indent=2, sort_keys=True) + "\n")
