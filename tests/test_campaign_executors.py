"""The local executor: results equal direct calls, crashes retried, backpressure, stop."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from campaign_fixtures import TOY_RUNNER, TOY_SCENARIO
from campaign_toy_runner import run_spec

from harness.campaigns.executors import LocalExecutor
from harness.campaigns.runner import RunSpec


def _specs(tmp: Path, overrides: list[dict[str, object]]) -> list[RunSpec]:
    return [
        RunSpec("c", i, str(TOY_SCENARIO), o, 11 + i, str(tmp / f"run_{i}"))
        for i, o in enumerate(overrides)
    ]


def test_local_results_equal_direct_calls_and_crashes_are_retried(tmp_path: Path) -> None:
    """Validation Test Description: through two spawned workers, succeeded runs give exactly
    the metrics of calling the run function in this process (bitwise equal floats); a run
    that kills its process once succeeds on attempt 2; one that always dies fails after
    1 + max_retries attempts; one that raises fails on attempt 1 (not retried)."""
    overrides = [
        {"comet.activity": 0.5},
        {"comet.activity": 1.0, "knobs.crash": "once"},
        {"knobs.crash": "always"},
        {"knobs.fail": True},
        {"comet.activity": 1.5},
    ]
    specs = _specs(tmp_path, overrides)
    out = {o.spec.run_index: o for o in LocalExecutor(workers=2, max_retries=1).map_unordered(
        specs, TOY_RUNNER)}
    assert sorted(out) == [0, 1, 2, 3, 4]
    for i in (0, 1, 4):
        assert out[i].result.status == "succeeded"
        ref_dir = tmp_path / f"ref_{i}"
        ref = run_spec(RunSpec("c", i, str(TOY_SCENARIO), {**overrides[i], "knobs.crash": "never"},
                               11 + i, str(ref_dir)))
        assert out[i].result.metrics == ref.metrics
    assert out[0].attempts == 1 and out[1].attempts == 2
    assert out[2].result.status == "failed" and out[2].attempts == 2
    assert "died (exit code 17) on each of 2 attempts" in (out[2].result.error or "")
    assert out[3].result.status == "failed" and out[3].attempts == 1
    assert "ValueError: run 3 was told to fail" in (out[3].result.error or "")


def test_backpressure_and_stop(tmp_path: Path) -> None:
    """Validation Test Description: specs are pulled lazily — never more than `workers`
    beyond the results already yielded (counted by an instrumented generator); setting
    the stop event ends the stream within 3 s (runs sleep 2 s each) and reports the
    in-flight runs as interrupted."""
    pulled = 0
    specs = _specs(tmp_path, [{"knobs.sleep_s": 0.3}] * 6 + [{"knobs.sleep_s": 5.0}] * 20)

    def gen():
        nonlocal pulled
        for s in specs:
            pulled += 1
            yield s

    stop = threading.Event()
    seen = []
    t_stop = None
    for outcome in LocalExecutor(workers=2).map_unordered(gen(), TOY_RUNNER, stop):
        seen.append(outcome)
        assert pulled <= len([o for o in seen if o.result.status == "succeeded"]) + 2
        if len(seen) == 6 and t_stop is None:
            t_stop = time.monotonic()
            stop.set()
    elapsed = time.monotonic() - t_stop
    assert elapsed < 3.0
    assert [o.result.status for o in seen[:6]] == ["succeeded"] * 6
    assert {o.result.status for o in seen[6:]} <= {"interrupted"}
    assert pulled <= 8


def test_timeout_kills_a_stuck_run(tmp_path: Path) -> None:
    """Validation Test Description: a run sleeping 30 s with run_timeout_s = 1 is killed
    and failed with a message naming the timeout, well before 30 s."""
    t0 = time.monotonic()
    [o] = list(LocalExecutor(workers=1, run_timeout_s=1.0).map_unordered(
        _specs(tmp_path, [{"knobs.sleep_s": 30.0}]), TOY_RUNNER))
    assert o.result.status == "failed" and "timeout of 1.0 s" in (o.result.error or "")
    assert time.monotonic() - t0 < 15
