"""Executors: run many :class:`RunSpec` through a run function and stream the results back.

Both executors share one interface, :class:`Executor.map_unordered`: specs are pulled from
the iterable only when a slot is free (backpressure: a million-run campaign is never queued
at once), and each :class:`RunOutcome` is yielded as soon as its run finishes. Setting the
``stop`` event ends the stream promptly: in-flight runs are killed and reported as
"interrupted" (the engine decides whether that means cancelled or to be resumed).

- :class:`LocalExecutor`: worker processes started with ``spawn`` (no fork of a threaded
  service). Hand-written on ``multiprocessing`` rather than ``ProcessPoolExecutor`` because
  a dying worker breaks a ``ProcessPoolExecutor`` whole and does not say which task killed
  it; here each worker holds one run, so a crash is charged to exactly that run, which is
  retried up to ``max_retries`` times while the other runs continue.
- :class:`RayExecutor`: one Ray task per run (``num_cpus``/``num_gpus`` per run), Ray's own
  ``max_retries`` for tasks whose worker died, ``ray.cancel(force=True)`` to stop.

A run function that raises is a failed run, not retried (it would fail the same way again);
only a dead process is retried. A run past ``run_timeout_s`` is killed and failed.

No orphans: a local worker leads its own process group (so killing it takes the DPU
processes its run started), asks the kernel for a signal when its parent dies
(``PR_SET_PDEATHSIG``) and, as a second guard, watches its parent id; either way it kills its
whole group. A service killed with SIGKILL therefore leaves no run behind writing files.
Ray: the cluster is reached under ``connect_timeout_s`` (a TCP probe, then ``ray.init`` in
a thread), and a process stays on the first cluster it joined — another address is an error.

Assumptions and limitations: Ray hides its retries, so a Ray outcome reports attempts = 1;
the parent-death signal is Linux's (elsewhere the parent-id watch alone stops a worker
within a second).
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from harness.campaigns.runner import RunResult, RunSpec, resolve_runner

__all__ = [
    "Executor",
    "ExecutorConnectError",
    "LocalExecutor",
    "RayExecutor",
    "RunOutcome",
    "call_runner",
]

_POLL_S = 0.1
_PARENT_WATCH_S = 0.5
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class ExecutorConnectError(ConnectionError):
    """The executor's cluster could not be reached (or is not the one this process joined)."""
_INTERRUPTED = RunResult(status="interrupted", error="stopped before it finished")


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """A finished run: its spec, its result and how many processes it took."""

    spec: RunSpec
    result: RunResult
    attempts: int


class Executor:
    """Runs specs, yielding each outcome as it finishes. A backend writes :meth:`_map`;
    the public :meth:`map_unordered` hands it the specs as an iterator and a stop event
    (a set event: finish what runs, start nothing more, yield the rest as interrupted)."""

    __slots__ = ()

    def map_unordered(
        self,
        specs: Iterable[RunSpec],
        runner: str,
        stop: threading.Event | None = None,
    ) -> Iterator[RunOutcome]:
        return self._map(iter(specs), runner, stop or threading.Event())

    def _map(
        self, specs: Iterator[RunSpec], runner: str, stop: threading.Event
    ) -> Iterator[RunOutcome]:
        raise NotImplementedError


def call_runner(runner: str, spec: RunSpec) -> RunResult:
    """Resolve and call the run function; an exception becomes a failed result."""
    try:
        result = resolve_runner(runner)(spec)
        if not isinstance(result, RunResult):
            raise TypeError(f"the run function returned a {type(result).__name__}, not RunResult")
        return result
    except Exception as err:  # a run's failure must not end the campaign
        tb = traceback.format_exc(limit=8)
        return RunResult(status="failed", error=f"{type(err).__name__}: {err}\n{tb}")


def _kill_own_group(*_: object) -> None:
    """Kill this worker's process group: the worker and every process its run started."""
    with contextlib.suppress(OSError):
        os.killpg(os.getpgid(0), signal.SIGKILL)
    os._exit(1)


def _die_with_parent(parent_pid: int) -> None:
    """Become a process-group leader and end the group when the parent (the engine) dies."""
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)
    signal.signal(signal.SIGTERM, _kill_own_group)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)

    def watch() -> None:  # the signal is lost if the parent died before prctl: check too
        while os.getppid() == parent_pid:
            time.sleep(_PARENT_WATCH_S)
        _kill_own_group()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _worker_main(conn: Connection, runner: str, parent_pid: int | None = None) -> None:
    """Worker process: receive specs, send results, until told to stop (None) or EOF."""
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        result = call_runner(runner, spec)
        try:
            conn.send(result)
        except (BrokenPipeError, OSError):
            return


@dataclass(slots=True)
class _Worker:
    proc: Any
    conn: Connection
    job: tuple[RunSpec, int] | None = None  # (spec, attempt)
    started_s: float = 0.0


@dataclass(slots=True)
class LocalExecutor(Executor):
    """Local worker processes (``spawn``), one run per worker at a time."""

    workers: int = 2
    max_retries: int = 2
    run_timeout_s: float | None = None
    _ctx: Any = field(default_factory=lambda: mp.get_context("spawn"))

    def _start(self, runner: str) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main, args=(child, runner, os.getpid()), daemon=True
        )
        proc.start()
        child.close()
        return _Worker(proc=proc, conn=parent)

    @staticmethod
    def _kill(w: _Worker) -> None:
        if w.proc.is_alive():
            try:  # the worker leads its group: take the processes its run started too
                os.killpg(w.proc.pid, signal.SIGKILL)
            except OSError:
                w.proc.kill()
        w.proc.join(timeout=5)
        w.conn.close()

    def _map(
        self, pending: Iterator[RunSpec], runner: str, stop: threading.Event
    ) -> Iterator[RunOutcome]:
        retries: deque[tuple[RunSpec, int]] = deque()
        exhausted = False
        pool = [self._start(runner) for _ in range(self.workers)]
        try:
            while True:
                if stop.is_set():
                    for w in pool:
                        if w.job is not None:
                            yield RunOutcome(w.job[0], _INTERRUPTED, w.job[1])
                    return
                for w in pool:
                    if w.job is not None:
                        continue
                    if retries:
                        w.job = retries.popleft()
                    elif not exhausted:
                        nxt = next(pending, None)
                        if nxt is None:
                            exhausted = True
                            continue
                        w.job = (nxt, 1)
                    else:
                        continue
                    w.started_s = time.monotonic()
                    w.conn.send(w.job[0])
                busy = [w for w in pool if w.job is not None]
                if not busy:
                    return
                wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=_POLL_S)
                for i, w in enumerate(pool):
                    if w.job is None:
                        continue
                    outcome = self._collect(w, i, pool, runner, retries)
                    if outcome is not None:
                        yield outcome
        finally:
            for w in pool:
                if w.job is None and w.proc.is_alive():
                    try:
                        w.conn.send(None)
                    except OSError:
                        pass
            for w in pool:
                w.proc.join(timeout=0.5 if w.job is None else 0)
                self._kill(w)

    def _collect(
        self,
        w: _Worker,
        i: int,
        pool: list[_Worker],
        runner: str,
        retries: deque[tuple[RunSpec, int]],
    ) -> RunOutcome | None:
        assert w.job is not None
        spec, attempt = w.job
        if w.conn.poll():
            try:
                result = w.conn.recv()
            except (EOFError, OSError):
                result = None
            if result is not None:
                w.job = None
                return RunOutcome(spec, result, attempt)
        elif w.proc.is_alive():
            if self.run_timeout_s is None or time.monotonic() - w.started_s < self.run_timeout_s:
                return None
            self._kill(w)
            pool[i] = self._start(runner)
            return RunOutcome(
                spec,
                RunResult(
                    status="failed",
                    error=f"run exceeded its timeout of {self.run_timeout_s} s and was killed",
                ),
                attempt,
            )
        # The worker died holding this run: charge the crash to it alone.
        w.proc.join(timeout=5)
        code = w.proc.exitcode
        self._kill(w)
        pool[i] = self._start(runner)
        if attempt <= self.max_retries:
            retries.append((spec, attempt + 1))
            return None
        return RunOutcome(
            spec,
            RunResult(
                status="failed",
                error=f"the worker process died (exit code {code}) on each of {attempt} attempts",
            ),
            attempt,
        )


def _ray_task(runner: str, spec: RunSpec) -> RunResult:
    return call_runner(runner, spec)


_ray_joined: list[str | None] = []  # the address this process joined (Ray is per process)


def _probe(address: str, timeout_s: float) -> None:
    """A TCP connection to a ``host:port`` (or ``ray://host:port``) address within the
    time-out: an unreachable cluster fails here instead of hanging ``ray.init``."""
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise ExecutorConnectError(f"expected a Ray address 'host:port', got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        raise ExecutorConnectError(
            f"cannot reach the Ray cluster at {address!r} within {timeout_s} s: {err}"
        ) from None


def join_ray(address: str | None, timeout_s: float) -> None:
    """Join (or start) Ray once per process, under a time-out."""
    if _ray_joined:
        if address is not None and _ray_joined[0] != address:
            raise ExecutorConnectError(
                f"this process is connected to the Ray cluster {_ray_joined[0]!r}; it cannot "
                f"also join {address!r}"
            )
        return
    if address not in (None, "auto", "local"):
        _probe(address, timeout_s)  # before importing Ray: an unreachable cluster fails fast
    import ray

    if ray.is_initialized():  # initialised by the embedding program (tests: num_cpus=2)
        return
    failure: list[BaseException] = []

    def init() -> None:
        try:
            ray.init(address=address)
        except BaseException as err:  # reported by the caller
            failure.append(err)

    t = threading.Thread(target=init, name="ray-init", daemon=True)
    t.start()
    t.join(timeout_s * 3)  # a probe passed: give the handshake a little longer
    if t.is_alive():
        raise ExecutorConnectError(
            f"joining the Ray cluster at {address!r} took longer than {timeout_s * 3} s"
        )
    if failure:
        raise ExecutorConnectError(f"cannot join the Ray cluster at {address!r}: {failure[0]}")
    _ray_joined.append(address)


@dataclass(slots=True)
class RayExecutor(Executor):
    """Ray tasks; joins ``address`` (or the already initialised Ray) when first used."""

    address: str | None = None
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    max_retries: int = 2
    max_in_flight: int | None = None  # default: twice the cluster's CPUs
    run_timeout_s: float | None = None
    connect_timeout_s: float = 10.0

    def _map(
        self, specs: Iterator[RunSpec], runner: str, stop: threading.Event
    ) -> Iterator[RunOutcome]:
        import ray
        from ray.exceptions import RayError

        join_ray(self.address, self.connect_timeout_s)
        limit = self.max_in_flight or max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(_ray_task).options(
            num_cpus=self.num_cpus,
            num_gpus=self.num_gpus,
            max_retries=self.max_retries,
            retry_exceptions=False,
        )
        pending = iter(specs)
        in_flight: dict[Any, RunSpec] = {}
        started: dict[Any, float] = {}
        exhausted = False
        try:
            while True:
                while not exhausted and len(in_flight) < limit:
                    nxt = next(pending, None)
                    if nxt is None:
                        exhausted = True
                    else:
                        ref = task.remote(runner, nxt)
                        in_flight[ref], started[ref] = nxt, time.monotonic()
                if not in_flight:
                    return
                if stop.is_set():
                    for ref, spec in in_flight.items():
                        ray.cancel(ref, force=True)
                        yield RunOutcome(spec, _INTERRUPTED, 1)
                    in_flight.clear()
                    return
                done, _ = ray.wait(list(in_flight), num_returns=1, timeout=_POLL_S)
                if self.run_timeout_s is not None:
                    now = time.monotonic()
                    for ref in [r for r in in_flight if r not in done]:
                        if now - started[ref] > self.run_timeout_s:
                            ray.cancel(ref, force=True)
                            msg = f"run exceeded its timeout of {self.run_timeout_s} s; killed"
                            yield RunOutcome(in_flight.pop(ref), RunResult("failed", error=msg), 1)
                for ref in done:
                    spec = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except RayError as err:
                        result = RunResult(status="failed", error=f"Ray task failed: {err}")
                    yield RunOutcome(spec, result, 1)
        finally:
            for ref in in_flight:
                ray.cancel(ref, force=True)
