"""The real-time pacer's late-tick policy (harness.orchestrator.schedule.Pacer): in
``hil-realtime`` a tick that could only begin after its slot had passed is dropped, counted
and logged, and the loop realigns to its schedule; ``sil-free`` keeps running late ticks at
once. All on a simulated wall clock, so the outcome is deterministic."""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
import pytest

import harness.orchestrator.schedule as schedule
from harness.metrics import table_arrays
from harness.orchestrator.expose import ExposeStage
from harness.orchestrator.run import run_scenario
from harness.orchestrator.schedule import Pacer
from harness.orchestrator.telemetry import read_rows

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"
DT = 0.1  # [s] the slot at 10 Hz


class FakeClock:
    """A wall clock that moves only when told to (a stage's cost) or slept on."""

    def __init__(self) -> None:
        self.t = 1000.0

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def _pace(drop_late: bool, costs: list[float]) -> tuple[list[bool], list[bool], list[float]]:
    """The loop's use of the pacer with tick costs ``costs`` [slot] (a dropped tick costs
    nothing): per tick (ran, missed, begin time from t0 [slot])."""
    clock = FakeClock()
    p = Pacer(True, DT, clock.now(), drop_late=drop_late, clock=clock.now, sleep=clock.sleep)
    ran, missed, begin = [], [], []
    for k, c in enumerate(costs):
        on = p.begin(k)
        begin.append((clock.now() - p.t_wall0) / DT)
        if on:
            clock.t += c * DT
        ran.append(on)
        missed.append(p.missed(k) or not on)
    return ran, missed, begin


def test_one_overrun_drops_one_tick_and_the_loop_realigns() -> None:
    """Validation Test Description: ticks costing 0.97 of the slot, tick 2 injected slow
    (1.5 slots). Dropping: tick 2 misses, tick 3 (begun half a slot late) is dropped and
    counted missed, tick 4 and every later tick begin exactly on their slots and meet them.
    Catching up instead (no drop, the policy before; sil-free's): from tick 2 on every tick
    begins late and misses — the failure a tick cost close to the slot never recovers from.
    Reference: the schedule's arithmetic (slot k begins at k·dt)."""
    costs = [0.97] * 10
    costs[2] = 1.5
    ran, missed, begin = _pace(True, costs)
    assert ran == [True] * 3 + [False] + [True] * 6
    assert missed == [False, False, True, True] + [False] * 6
    np.testing.assert_allclose([b for b, r in zip(begin, ran, strict=True) if r][3:], range(4, 10))
    ran, missed, _ = _pace(False, costs)
    assert all(ran) and missed == [False, False] + [True] * 8


def test_a_late_tick_expected_to_fit_its_slot_runs() -> None:
    """Validation Test Description: ticks costing half a slot, tick 2 injected slow (1.3
    slots). Tick 3 begins 0.3 slot late; its kind's median cost (0.5) says it ends at 0.8 of
    its slot, so it runs and meets it: one overrun costs one missed tick, not two, and tick 4
    begins on its slot. With ticks of 0.75 slot the same overrun leaves too little (0.3 +
    0.75 > 1): tick 3 is dropped. A tick late by less than LATE_START_FRACTION always runs;
    one late by more with no history of its kind is dropped. Reference: the schedule's
    arithmetic."""
    costs = [0.5] * 8
    costs[2] = 1.3
    ran, missed, begin = _pace(True, costs)
    assert all(ran)
    assert missed == [False, False, True] + [False] * 5
    np.testing.assert_allclose(begin[3:], [3.3, 4, 5, 6, 7])
    costs = [0.75] * 8
    costs[2] = 1.3
    ran, missed, _ = _pace(True, costs)
    assert ran == [True] * 3 + [False] + [True] * 4
    assert missed == [False, False, True, True] + [False] * 4
    clock = FakeClock()
    p = Pacer(True, DT, clock.now(), drop_late=True, clock=clock.now, sleep=clock.sleep)
    clock.t += 0.05 * DT
    assert p.begin(0, kind="a")  # within the wake-up tolerance
    clock.t += 0.5 * DT
    p.missed(0)
    clock.t = p.t_wall0 + 1.3 * DT
    assert not p.begin(1, kind="b")  # 0.3 late, nothing known of kind b
    assert p.begin(1, kind="a")  # 0.3 late, kind a costs 0.5: ends at 0.8


def test_lock_step_never_waits_drops_or_misses() -> None:
    """Validation Test Description: a lock-step pacer (realtime False) with a slow clock
    runs every tick and never counts one missed. Reference: the lock-step definition."""
    clock = FakeClock()
    p = Pacer(False, DT, clock.now(), drop_late=True, clock=clock.now, sleep=clock.sleep)
    for k in range(5):
        assert p.begin(k)
        clock.t += 3 * DT
        assert not p.missed(k)


@pytest.mark.slow
def test_dropped_frame_counted_logged_and_schedule_realigned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Validation Test Description: 0.8 s of HIL real-time at 10 Hz, 64², DPU in process, on
    a simulated wall clock where each exposure costs 0.6 slot and the exposure of tick 3 1.5
    slots (an injected slow stage). Tick 3 misses; tick 4 begins half a slot late, with too
    little of its slot left for its expected 0.6, and its frame is dropped: no exposure, a
    ``frame_dropped`` event for tick 4, timing.csv's ``dropped_frames`` 1 there,
    status.json's ``dropped_frames`` 1 and ``deadline_misses`` 2 (ticks 3 and 4); tick 5
    exposes at the start of its own slot, with the next frame id (none spent on the dropped
    frame), and every tick runs its truth and GNC (8 telemetry rows). Reference: the
    schedule's arithmetic."""
    clock = FakeClock()
    monkeypatch.setattr(
        schedule, "time", types.SimpleNamespace(perf_counter=clock.now, sleep=clock.sleep)
    )
    begun: dict[int, float] = {}
    expose = ExposeStage.expose

    def slow_expose(self, u, k, now):  # noqa: ANN001, ANN202 - the stage's own signature
        begun[k] = clock.now()
        clock.t += (1.5 if k == 3 else 0.6) * DT
        return expose(self, u, k, now)

    monkeypatch.setattr(ExposeStage, "expose", slow_expose)
    base = tmp_path / "base.yaml"
    base.write_text(f"name: drop\nscene: {SCENE}\nseed: 7\nrender: {{backend: gl}}\n")
    rt = {"mode": "hil-realtime", "time.t_start_s": -20.0, "time.t_end_s": -19.2}
    rt |= {"time.camera_rate_hz": 10.0, "render.size_px": 64, "dpu.link": "inprocess"}
    summary, _ = run_scenario(base, tmp_path / "rt", rt)
    assert summary.complete, summary.error
    assert sorted(begun) == [0, 1, 2, 3, 5, 6, 7]
    t0 = begun[0]
    np.testing.assert_allclose([(begun[k] - t0) / DT for k in (5, 6, 7)], [5, 6, 7])
    timing = table_arrays(read_rows(tmp_path / "rt" / "timing.csv"))
    np.testing.assert_array_equal(timing["dropped_frames"], [0, 0, 0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(
        np.asarray(timing["deadline_missed"], dtype=bool), [0, 0, 0, 1, 1, 0, 0, 0]
    )
    status = json.loads((tmp_path / "rt" / "status.json").read_text())
    assert status["dropped_frames"] == 1 and status["deadline_misses"] == 2
    assert summary.dropped_frames == 1
    drops = [e for e in summary.events if e.get("kind", e.get("event")) == "frame_dropped"]
    assert len(drops) == 1 and drops[0]["tick"] == 4
    assert drops[0]["late_ms"] == pytest.approx(50.0)
    tel = table_arrays(read_rows(tmp_path / "rt" / "telemetry.csv"))
    np.testing.assert_array_equal(tel["frame_id"], [0, 1, 2, 3, -1, 4, 5, 6])
