"""Thresholds, the stored baseline, and the CLI's exit status (the nightly signal)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from campaign_fixtures import DATA_DIR, toy_campaign_text

from harness.campaigns.cli import campaign_main
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.thresholds import aggregate, evaluate

TEXT = toy_campaign_text(extra=(
    "thresholds:\n  - {metric: peak_i_over_f, stat: max, le: 1.0}\n"
    "  - {metric: mean_i_over_f, stat: mean, ge: 0.0}\n"
    "baseline: {path: base.json, rel_tol: 0.1, abs_tol: 0.0}\n"
))


def test_aggregates_against_numpy_free_hand_values() -> None:
    """Validation Test Description: max/min/mean/median/p95 of [1, 2, 3, 4] equal the hand
    values 4, 1, 2.5, 2.5 and 3.85 (linear interpolation: 3 + 0.85·1), to 1e-12."""
    v = [1.0, 2.0, 3.0, 4.0]
    got = [aggregate(v, s) for s in ("max", "min", "mean", "median", "p95")]
    assert got == pytest.approx([4.0, 1.0, 2.5, 2.5, 3.85], abs=1e-12)


def test_verdict_bounds_baseline_and_failed_runs() -> None:
    """Validation Test Description: a max over [0.2, 0.4] passes le 1.0 and a baseline of
    0.38 (+10 % slack 0.038 ≥ 0.02 worse), fails a baseline of 0.3 (0.1 worse > 0.03
    allowed); a failed run fails the verdict even when the bounds hold."""
    c = parse_campaign_text(TEXT)
    runs = [(0, "succeeded", {"peak_i_over_f": 0.2, "mean_i_over_f": 0.1}),
            (1, "succeeded", {"peak_i_over_f": 0.4, "mean_i_over_f": 0.1})]
    assert evaluate(c, runs, {"peak_i_over_f:max": 0.38}).passed
    bad = evaluate(c, runs, {"peak_i_over_f:max": 0.3})
    assert not bad.passed and "regressed from the baseline 0.3" in bad.checks[0].reason
    failed = evaluate(c, [*runs, (2, "failed", {})])
    assert not failed.passed and failed.failed_runs == (2,)


def test_cli_exit_status_follows_the_baseline(tmp_path: Path) -> None:
    """Validation Test Description: the CLI runs the toy campaign locally: --update-baseline
    writes base.json (exit 0); a rerun against it passes (exit 0, same seeds → same
    numbers); after the baseline is edited to a 50 % better peak, the rerun exits 1; a bad
    file exits 2."""
    camp = tmp_path / "nightly.yaml"
    camp.write_text(TEXT.replace("scenario: toy_scenario.yaml",
                                 f"scenario: {DATA_DIR / 'toy_scenario.yaml'}"))
    args = [str(camp), "--out", str(tmp_path / "out"), "--workers", "1"]
    assert campaign_main([*args, "--update-baseline"]) == 0
    base = json.loads((tmp_path / "base.json").read_text())
    assert set(base) == {"peak_i_over_f:max", "mean_i_over_f:mean"}
    assert campaign_main(args) == 0
    base["peak_i_over_f:max"] *= 0.5
    (tmp_path / "base.json").write_text(json.dumps(base))
    assert campaign_main(args) == 1
    (tmp_path / "bad.yaml").write_text("name: [\n")
    assert campaign_main([str(tmp_path / "bad.yaml")]) == 2
