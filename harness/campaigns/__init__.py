"""Campaigns: YAML sweeps → runs → executors (local processes or Ray) → the run store.

The public surface: load a campaign, expand it, run it through an engine.
"""

from harness.campaigns.engine import CampaignEngine, CampaignManager, default_executor
from harness.campaigns.executors import LocalExecutor, RayExecutor, RunOutcome
from harness.campaigns.expand import expand_runs
from harness.campaigns.runner import DEFAULT_RUNNER, RunResult, RunSpec, resolve_runner
from harness.campaigns.schema import Campaign, load_campaign, parse_campaign_text
from harness.campaigns.store import Store

__all__ = [
    "DEFAULT_RUNNER",
    "Campaign",
    "CampaignEngine",
    "CampaignManager",
    "LocalExecutor",
    "RayExecutor",
    "RunOutcome",
    "RunResult",
    "RunSpec",
    "Store",
    "default_executor",
    "expand_runs",
    "load_campaign",
    "parse_campaign_text",
    "resolve_runner",
]
