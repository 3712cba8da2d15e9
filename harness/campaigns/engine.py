"""The campaign engine: a campaign → its runs in the store → an executor → results back into
the store, then the verdict, plots and report. And the manager that runs campaigns in the
background of the service, resumes them after a restart and cancels them.

Resume: the run list is fixed when the campaign is created (:func:`expand_runs` is
deterministic and stored), so a restarted engine re-runs only the runs that are not
finished — those left ``running`` by a dead process are marked ``interrupted`` first.
Cancel: a flag in the store (so a CLI engine and the service can cancel each other's
campaigns) plus an in-process event; in-flight runs are killed within a poll interval.

A resumed run never shares a folder with an earlier attempt: a run whose folder already
exists (an attempt before a crash left it) gets a fresh ``run_NNNNN.retryK`` folder.
The manager's campaign threads are daemons and its shutdown is bounded
(``shutdown_grace_s``), so SIGTERM stops the service within seconds whatever a campaign is
doing; a campaign cancelled while still queued is cancelled at once.

Assumptions and limitations: one engine per campaign at a time (the manager ensures it in
one service; two services on one database must not run the same campaign).
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import re
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from pathlib import Path

from harness.campaigns.benches import BenchBusyError
from harness.campaigns.executors import Executor, LocalExecutor, RayExecutor, RunOutcome
from harness.campaigns.expand import expand_runs
from harness.campaigns.report import write_plots, write_report
from harness.campaigns.runner import RunResult, RunSpec
from harness.campaigns.schema import Campaign, check_scenario_exists
from harness.campaigns.store import FINISHED_CAMPAIGN, FINISHED_RUN, Store
from harness.campaigns.thresholds import evaluate, load_baseline
from renderer.config_yaml import ConfigError

__all__ = ["CampaignEngine", "CampaignManager", "ExecutorFactory", "default_executor"]

log = logging.getLogger(__name__)
ExecutorFactory = Callable[[Campaign], Executor]
_CANCEL_POLL_S = 0.5
_RETRY_SUFFIX = re.compile(r"\.retry\d+$")


def fresh_out_dir(out_dir: str) -> str:
    """``out_dir`` if no attempt has written there yet, else the first free
    ``<out_dir>.retryK``: a resumed run never writes where an earlier attempt did."""
    base = _RETRY_SUFFIX.sub("", out_dir)
    if not Path(base).exists():
        return base
    k = 1
    while Path(f"{base}.retry{k}").exists():
        k += 1
    return f"{base}.retry{k}"


def default_executor(campaign: Campaign) -> Executor:
    """The executor a campaign file asks for (the command line's; the service builds its
    own from its settings)."""
    opts = campaign.executor
    if opts.kind == "ray":
        return RayExecutor(
            address=opts.address,
            num_gpus=opts.num_gpus,
            max_retries=opts.max_retries,
            run_timeout_s=opts.run_timeout_s,
        )
    return LocalExecutor(
        workers=opts.workers, max_retries=opts.max_retries, run_timeout_s=opts.run_timeout_s
    )


class CampaignEngine:
    """Creates campaigns in the store and runs them to completion (or cancellation)."""

    def __init__(
        self,
        store: Store,
        out_root: str | Path,
        executor_factory: ExecutorFactory = default_executor,
        allowed_runners: frozenset[str] | None = None,
    ) -> None:
        self.store = store
        self.out_root = Path(out_root)
        self.executor_factory = executor_factory
        self.allowed_runners = allowed_runners

    def create(
        self, campaign: Campaign, source_text: str, base_dir: str | Path, source: str = "<campaign>"
    ) -> str:
        """Store a new campaign with its runs (status queued); returns its id."""
        if self.allowed_runners is not None and campaign.runner not in self.allowed_runners:
            raise ConfigError(
                source,
                [
                    (
                        None,
                        "runner",
                        f"expected one of the configured runners {sorted(self.allowed_runners)}, "
                        f"got {campaign.runner!r}",
                    )
                ],
            )
        scenario = check_scenario_exists(campaign, base_dir, source)
        if campaign.baseline is not None:  # stored absolute: the engine may run elsewhere
            path = str((Path(base_dir) / campaign.baseline.path).resolve())
            baseline = campaign.baseline.model_copy(update={"path": path})
            campaign = campaign.model_copy(update={"baseline": baseline})
        campaign_id = str(uuid.uuid4())
        runs = expand_runs(campaign, campaign_id, scenario, self.out_root)
        holder = self.store.create_campaign(
            campaign_id,
            campaign.name,
            campaign.mode,
            campaign.bench if campaign.mode == "hil" else None,
            campaign.model_dump(mode="json"),
            source_text,
            runs,
        )
        if holder is not None:
            raise BenchBusyError(campaign.bench or "", holder)
        return campaign_id

    def cancel(self, campaign_id: str) -> None:
        self.store.request_cancel(campaign_id)

    def cancel_queued(self, campaign_id: str) -> None:
        """A campaign cancelled before it started: cancelled now, its bench released."""
        view = self.store.get_campaign(campaign_id)
        if view is None or view.status in FINISHED_CAMPAIGN:
            return
        self.store.set_run_status(campaign_id, [], "cancelled")
        self.store.set_campaign_status(campaign_id, "cancelled")
        if view.bench:
            self.store.release_bench(view.bench, campaign_id)

    def run(self, campaign_id: str, shutdown: threading.Event | None = None) -> str:
        """Run (or resume) a campaign; returns its final status ('interrupted' on shutdown)."""
        view = self.store.get_campaign(campaign_id)
        if view is None:
            raise KeyError(f"no campaign with id {campaign_id!r}")
        if view.status in FINISHED_CAMPAIGN:
            return view.status
        campaign = Campaign.model_validate(view.spec)
        try:
            return self._run(campaign_id, campaign, shutdown or threading.Event())
        except Exception as err:
            log.exception("campaign %s failed", campaign_id)
            self.store.set_run_status(campaign_id, [], "cancelled")
            error = f"{type(err).__name__}: {err}"
            self.store.set_campaign_status(campaign_id, "failed", error=error)
            if view.bench:
                self.store.release_bench(view.bench, campaign_id)
            return "failed"

    def _run(self, campaign_id: str, campaign: Campaign, shutdown: threading.Event) -> str:
        store = self.store
        store.mark_interrupted(campaign_id)
        store.set_campaign_status(campaign_id, "running")
        todo = [
            r.spec(campaign_id) for r in store.runs(campaign_id) if r.status not in FINISHED_RUN
        ]
        stop = threading.Event()
        cancelled = threading.Event()

        def watch() -> None:
            while not stop.is_set():
                if store.cancel_requested(campaign_id):
                    cancelled.set()
                    stop.set()
                elif shutdown.is_set():
                    stop.set()
                stop.wait(_CANCEL_POLL_S)

        watcher = threading.Thread(target=watch, name=f"watch-{campaign_id[:8]}", daemon=True)
        watcher.start()

        def dispatched() -> Iterator[RunSpec]:
            for spec in todo:
                if stop.is_set():
                    return
                spec = dataclasses.replace(spec, out_dir=fresh_out_dir(spec.out_dir))
                store.mark_running(campaign_id, [spec.run_index], out_dir=spec.out_dir)
                yield spec

        try:
            executor = self.executor_factory(campaign)
            for outcome in executor.map_unordered(dispatched(), campaign.runner, stop):
                self._record(campaign_id, campaign, outcome)
        finally:
            done_normally = not stop.is_set()
            stop.set()
            watcher.join()
        if cancelled.is_set() or store.cancel_requested(campaign_id):
            store.set_run_status(campaign_id, [], "cancelled")
            self._finish(campaign_id, campaign, "cancelled")
            return "cancelled"
        if not done_normally and shutdown.is_set():
            store.set_run_status(campaign_id, [], "interrupted")
            return "interrupted"
        return self._finish(campaign_id, campaign, "completed")

    def _record(self, campaign_id: str, campaign: Campaign, outcome: RunOutcome) -> None:
        run_index, result = outcome.spec.run_index, outcome.result
        if result.status == "interrupted":
            self.store.set_run_status(campaign_id, [run_index], "interrupted")
            return
        missing = [m for m in campaign.metrics if m not in result.metrics]
        if result.status == "succeeded" and missing:
            result = RunResult(
                status="failed",
                metrics=result.metrics,
                artifacts=result.artifacts,
                error=f"the run reported no value for the campaign's metrics {missing}",
            )
        self.store.record_result(campaign_id, run_index, result, outcome.attempts)

    def _finish(self, campaign_id: str, campaign: Campaign, status: str) -> str:
        runs = self.store.runs(campaign_id)
        baseline = None
        if campaign.baseline is not None:
            baseline = load_baseline(campaign.baseline.path)
        verdict = evaluate(campaign, [(r.run_index, r.status, r.metrics) for r in runs], baseline)
        out = self.out_root / campaign_id
        plots = write_plots(campaign, runs, out / "plots")
        report = write_report(campaign, campaign_id, status, runs, verdict, plots, out)
        self.store.set_campaign_status(
            campaign_id,
            status,
            passed=verdict.passed if status == "completed" else None,
            verdict=verdict.as_dict(),
            report={"plots": plots, **report},
        )
        view = self.store.get_campaign(campaign_id)
        if view is not None and view.bench:
            self.store.release_bench(view.bench, campaign_id)
        return status


class CampaignManager:
    """Runs campaigns in background threads (``max_concurrent`` at a time), resumes the
    unfinished ones on start, and interrupts the running ones on shutdown.

    The threads are daemons fed from a queue (not a ``ThreadPoolExecutor``, whose threads the
    interpreter joins at exit): a campaign stuck in a call that ignores the stop event cannot
    keep the process alive past ``shutdown_grace_s``."""

    def __init__(
        self, engine: CampaignEngine, max_concurrent: int = 2, shutdown_grace_s: float = 5.0
    ) -> None:
        self.engine = engine
        self.shutdown_grace_s = shutdown_grace_s
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._shutdown = threading.Event()
        self._futures: dict[str, Future[str]] = {}
        self._lock = threading.Lock()
        self._threads = [
            threading.Thread(target=self._work, name=f"campaign-{i}", daemon=True)
            for i in range(max_concurrent)
        ]
        for t in self._threads:
            t.start()

    def _work(self) -> None:
        while True:
            campaign_id = self._queue.get()
            if campaign_id is None:
                return
            with self._lock:
                fut = self._futures[campaign_id]
            if not fut.set_running_or_notify_cancel():
                continue  # cancelled while queued
            try:
                fut.set_result(self.engine.run(campaign_id, self._shutdown))
            except BaseException as err:  # the future carries it to whoever waits
                fut.set_exception(err)

    def submit(self, campaign_id: str) -> None:
        with self._lock:
            if campaign_id in self._futures and not self._futures[campaign_id].done():
                return
            self._futures[campaign_id] = Future()
        self._queue.put(campaign_id)

    def resume_unfinished(self) -> list[str]:
        ids = self.engine.store.unfinished_campaigns()
        for cid in ids:
            self.submit(cid)
        return ids

    def cancel(self, campaign_id: str) -> None:
        self.engine.cancel(campaign_id)
        with self._lock:
            fut = self._futures.get(campaign_id)
        if fut is not None and fut.cancel():  # never started: nothing to stop
            self.engine.cancel_queued(campaign_id)

    def wait(self, campaign_id: str, timeout_s: float | None = None) -> str:
        with self._lock:
            fut = self._futures[campaign_id]
        return fut.result(timeout=timeout_s)

    def shutdown(self) -> None:
        """Interrupt running campaigns (resumed on the next start); queued ones stay queued."""
        self._shutdown.set()
        with self._lock:
            for fut in self._futures.values():
                fut.cancel()
        for _ in self._threads:
            self._queue.put(None)
        deadline = time.monotonic() + self.shutdown_grace_s
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        stuck = [t.name for t in self._threads if t.is_alive()]
        if stuck:
            log.warning("campaign threads %s did not stop within %.1f s", stuck,
                        self.shutdown_grace_s)
