"""The service's executors: built from its settings, never from a client's campaign.

A campaign names one of ``settings.executors`` (admission resolved and stored the name);
the kind, the Ray address, the worker ceiling and the connect time-out are the server's.

Assumptions and limitations: a campaign whose executor was removed from the settings
between submission and a resume fails with an error naming it.
"""

from __future__ import annotations

from harness.campaigns.executors import Executor, LocalExecutor, RayExecutor
from harness.campaigns.schema import Campaign
from harness.service.settings import Settings

__all__ = ["ConfiguredExecutors", "ExecutorNotConfiguredError"]


class ExecutorNotConfiguredError(LookupError):
    """The campaign names an executor the service does not (or no longer) configure."""


class ConfiguredExecutors:
    """``ExecutorFactory`` of the service: campaign → one of the configured executors."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    def __call__(self, campaign: Campaign) -> Executor:
        s, opts = self.settings, campaign.executor
        name = opts.name or s.default_executor
        conf = s.executors.get(name)
        if conf is None:
            raise ExecutorNotConfiguredError(
                f"executor {name!r} is not configured on this service "
                f"(configured: {sorted(s.executors)})"
            )
        timeout = min(opts.run_timeout_s or s.default_run_timeout_s, s.max_run_timeout_s)
        retry = {"max_retries": opts.max_retries, "run_timeout_s": timeout}  # either backend
        if conf.kind == "ray":
            return RayExecutor(
                address=conf.address, num_gpus=opts.num_gpus,
                connect_timeout_s=conf.connect_timeout_s, **retry,
            )
        return LocalExecutor(workers=min(opts.workers, conf.max_workers), **retry)
