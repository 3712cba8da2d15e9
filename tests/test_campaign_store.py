"""The run store on SQLite (WAL) and PostgreSQL: records, events, resume marks, bench locks."""

from __future__ import annotations

import threading

import pytest
from campaign_fixtures import pg_url, store_url  # noqa: F401  (fixtures)
from sqlalchemy import text

from harness.campaigns.runner import RunResult, RunSpec
from harness.campaigns.store import Store


def _runs(cid: str, n: int) -> list[tuple[str, RunSpec]]:
    return [("base", RunSpec(cid, i, "/s.yaml", {"a.b": i}, 100 + i, f"/o/{i}")) for i in range(n)]


def test_campaign_lifecycle_and_events(store_url: str) -> None:  # noqa: F811
    """Validation Test Description: a campaign with 3 runs is stored; results, statuses and
    an interrupted mark round-trip exactly; a finished run keeps its first result when a
    second is recorded; event ids increase and ``events_after`` resumes after any id."""
    st = Store(store_url)
    try:
        assert st.create_campaign("c1", "n", "sil", None, {"k": 1}, "yaml", _runs("c1", 3)) is None
        st.set_campaign_status("c1", "running")
        st.mark_running("c1", [0, 1])
        st.record_result("c1", 0, RunResult("succeeded", {"m": 1.5, "nan": float("nan")},
                                            {"img": "/o/0/i.npy"}), 2)
        st.record_result("c1", 0, RunResult("failed", {"m": 9.0}), 1)  # ignored
        assert st.mark_interrupted("c1") == 1
        view = st.get_campaign("c1")
        assert view is not None and view.counts == {"succeeded": 1, "interrupted": 1, "pending": 1}
        r0 = st.runs("c1")[0]
        assert (r0.status, r0.metrics, r0.attempts) == ("succeeded", {"m": 1.5, "nan": None}, 2)
        assert r0.artifacts == {"img": "/o/0/i.npy"} and r0.overrides == {"a.b": 0}
        assert r0.spec("c1") == _runs("c1", 1)[0][1]
        events = st.events_after("c1")
        assert [e.kind for e in events] == ["status", "status", "run", "interrupted"]
        ids = [e.id for e in events]
        assert ids == sorted(ids) and len(set(ids)) == 4
        assert [e.kind for e in st.events_after("c1", ids[1])] == ["run", "interrupted"]
        assert st.unfinished_campaigns() == ["c1"]
        st.set_campaign_status("c1", "completed", passed=True)
        assert st.unfinished_campaigns() == []
        assert st.get_campaign("c1").finished_at is not None  # type: ignore[union-attr]
    finally:
        st.close()


def test_bench_lock_is_exclusive(store_url: str) -> None:  # noqa: F811
    """Validation Test Description: a campaign created on a bench takes its lock; a second
    campaign on the same bench is refused (the holder's id is returned, nothing created);
    after release the second can be created."""
    st = Store(store_url)
    try:
        assert st.create_campaign("a", "n", "hil", "b1", {}, "", _runs("a", 1)) is None
        assert st.create_campaign("b", "n", "hil", "b1", {}, "", _runs("b", 1)) == "a"
        assert st.get_campaign("b") is None
        assert [(lk.bench, lk.campaign_id) for lk in st.bench_locks()] == [("b1", "a")]
        st.release_bench("b1", "someone-else")
        assert st.bench_holder("b1") == "a"
        st.release_bench("b1", "a")
        assert st.create_campaign("b", "n", "hil", "b1", {}, "", _runs("b", 1)) is None
    finally:
        st.close()


def test_concurrent_writers_do_not_lose_results(store_url: str) -> None:  # noqa: F811
    """Validation Test Description: 4 threads record 25 results each at once; all 100 are
    stored (no 'database is locked' on SQLite thanks to BEGIN IMMEDIATE + busy_timeout)."""
    st = Store(store_url)
    try:
        st.create_campaign("c", "n", "sil", None, {}, "", _runs("c", 100))
        errors: list[BaseException] = []

        def write(k: int) -> None:
            try:
                for i in range(k, 100, 4):
                    st.record_result("c", i, RunResult("succeeded", {"i": float(i)}), 1)
            except BaseException as err:  # collected and asserted below
                errors.append(err)

        threads = [threading.Thread(target=write, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []
        assert [r.metrics["i"] for r in st.runs("c")] == [float(i) for i in range(100)]
    finally:
        st.close()


@pytest.mark.parametrize("pragma", ["journal_mode", "busy_timeout"])
def test_sqlite_pragmas(tmp_path, pragma: str) -> None:
    """Validation Test Description: the SQLite store runs in WAL mode with a 30 s busy
    timeout (read back with PRAGMA)."""
    st = Store(f"sqlite:///{tmp_path / 'p.db'}")
    try:
        with st._writer.connect() as conn:
            value = conn.execute(text(f"PRAGMA {pragma}")).scalar()
        assert str(value) == {"journal_mode": "wal", "busy_timeout": "30000"}[pragma]
    finally:
        st.close()
