"""No orphans and a prompt stop: workers (and the processes their runs started) die with
the service; SIGTERM stops it within seconds; shutdown is bounded even if a campaign hangs."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import httpx
import pytest
from campaign_fixtures import DATA_DIR, toy_campaign_text
from service_fixtures import AUTH, YAML, free_port, start_service

from harness.campaigns.engine import CampaignEngine, CampaignManager
from harness.campaigns.runner import RunSpec
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.store import Store


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc; any thread may have started them)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pids: Iterable[int]) -> list[int]:
    alive = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":  # a zombie has exited; only its parent's wait is missing
            alive.append(p)
    return alive


def _gone_within(pids: list[int], timeout_s: float) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while _alive(pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return _alive(pids)


def _running_service(tmp: Path) -> tuple[object, str, list[int], list[int]]:
    """A service running a campaign of 2 runs that sleep 60 s, each with a child process;
    returns (process, base URL, worker pids, the runs' child pids)."""
    scenario = (DATA_DIR / "toy_scenario.yaml").read_text().replace("child: false", "child: true")
    (tmp / "toy_scenario.yaml").write_text(scenario.replace("sleep_s: 0.0", "sleep_s: 60.0"))
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_service(tmp, f"sqlite:///{tmp / 'svc.db'}", port, campaigns_dir=tmp)
    text = toy_campaign_text(grid="{comet.activity: [0.5]}", seeds=2)
    r = httpx.post(f"{base}/campaigns", content=text, headers=YAML, timeout=30)
    assert r.status_code == 202, r.text
    cid = r.json()["id"]
    deadline = time.monotonic() + 60
    pid_files: list[Path] = []
    while len(pid_files) < 2 and time.monotonic() < deadline:
        pid_files = list((tmp / "data" / cid).glob("run_*/child.pid"))
        time.sleep(0.1)
    assert len(pid_files) == 2, "the runs did not start their child processes"
    grandchildren = [int(p.read_text()) for p in pid_files]
    workers = [c for c in _children(proc.pid)  # type: ignore[attr-defined]
               if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
    assert len(workers) == 2, workers
    httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=10)
    return proc, base, workers, grandchildren


def _cleanup(proc, pids: list[int]) -> None:  # noqa: ANN001
    for p in [proc.pid, *pids]:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    proc.wait(timeout=10)


@pytest.mark.slow
def test_workers_and_their_children_die_when_the_service_is_killed(tmp_path: Path) -> None:
    """Validation Test Description: SIGKILL of the service process alone (not its group)
    mid-campaign: both worker processes and the child process each run started are gone
    within 10 s (old code: the workers ran on, ~37 % CPU each, and wrote into the run
    folders the resumed runs used)."""
    _signal_mid_campaign(tmp_path, signal.SIGKILL, exit_within_s=10)


@pytest.mark.slow
def test_sigterm_stops_the_service_and_its_workers(tmp_path: Path) -> None:
    """Validation Test Description: SIGTERM to the service while two 60 s runs are in
    flight: the service exits within 15 s (a time-out on the wait, not a timing claim) and
    no worker or run child process is left."""
    _signal_mid_campaign(tmp_path, signal.SIGTERM, exit_within_s=15)


def _signal_mid_campaign(tmp_path: Path, sig: int, exit_within_s: float) -> None:
    """Send ``sig`` to the service alone while its runs are in flight; it must exit within
    ``exit_within_s`` and leave no worker or run child process after a further 10 s."""
    proc, _, workers, children = _running_service(tmp_path)
    try:
        os.kill(proc.pid, sig)  # type: ignore[attr-defined]
        proc.wait(timeout=exit_within_s)  # type: ignore[attr-defined]
        assert _gone_within(workers + children, 10.0) == []
    finally:
        _cleanup(proc, workers + children)


class _HungExecutor:
    """An executor stuck in a call that ignores the stop event (as ``ray.init`` on an
    address that never answers was)."""

    def __init__(self, release: threading.Event) -> None:
        self.release = release

    def map_unordered(self, specs: Iterable[RunSpec], runner: str,
                      stop: threading.Event | None = None) -> Iterator[object]:
        self.release.wait(120)
        return iter(())


def test_shutdown_is_bounded_when_a_campaign_hangs(tmp_path: Path) -> None:
    """Validation Test Description: a manager whose campaign is stuck in an executor call
    that ignores the stop event still returns from shutdown() (within its 1 s grace; the
    test waits up to 20 s), so SIGTERM can stop the service (old code: shutdown waited for
    the campaign thread forever)."""
    release = threading.Event()
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out", executor_factory=lambda c: _HungExecutor(
        release))
    text = toy_campaign_text(seeds=1)
    cid = engine.create(parse_campaign_text(text), text, DATA_DIR)
    manager = CampaignManager(engine, 1, shutdown_grace_s=1.0)
    manager.submit(cid)
    deadline = time.monotonic() + 30
    while st.get_campaign(cid).status != "running" and time.monotonic() < deadline:  # type: ignore[union-attr]
        time.sleep(0.05)
    t = threading.Thread(target=manager.shutdown, daemon=True)
    t.start()
    t.join(20)
    stuck = t.is_alive()
    release.set()
    assert not stuck
    st.close()
