"""Start-up: every camera's DPU reports ready (processor built and warm) before tick 0.

The DPU processes were started together (``open_dpu_session`` only spawns them), so their
Python start-up, imports, catalogue loading and warm-up frame overlap; ``start_dpus`` then
waits for each one's handshake (``DpuStatus`` READY) on its own thread, under one start-up
time-out that is separate from the per-frame watchdog, and shows the wait on a progress bar.

Assumptions and limitations: each session's link is touched only by its own waiting thread
until ``start_dpus`` returns; the first failure (with the DPU's log tail in its message) is
raised once every wait has ended, so no thread outlives the call.
"""

from __future__ import annotations

import concurrent.futures
import time
from collections.abc import Sequence

from harness.orchestrator.dpu_session import DpuSession

__all__ = ["start_dpus"]


def start_dpus(
    sessions: Sequence[tuple[str, DpuSession]], timeout_s: float, progress: bool = False
) -> float:
    """Wait until every DPU is ready; returns the seconds it took. Raises the first DPU's
    ``DpuStartupError`` (what it waited for, the DPU's log tail) if one is not ready within
    ``timeout_s``."""
    if not timeout_s > 0.0:
        raise ValueError(f"The DPU start-up time-out must be > 0 s, got {timeout_s!r}")
    t0 = time.monotonic()
    if not sessions:
        return 0.0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(sessions), unit="DPU", desc="DPU start-up", dynamic_ncols=True)
        bar.set_postfix_str(f"waiting for {', '.join(n for n, _ in sessions)} "
                            f"(time-out {timeout_s:.0f} s)")
    errors: list[BaseException] = []
    with concurrent.futures.ThreadPoolExecutor(len(sessions), "dpu-startup") as pool:
        futures = {pool.submit(s.wait_ready, timeout_s): name for name, s in sessions}
        waiting = set(futures.values())
        for fut in concurrent.futures.as_completed(futures):
            waiting.discard(futures[fut])
            err = fut.exception()
            if err is not None:
                errors.append(err)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(
                    f"waiting for {', '.join(sorted(waiting))}" if waiting else "all ready"
                )
    if bar is not None:
        bar.close()
    if errors:
        raise errors[0]
    return time.monotonic() - t0
