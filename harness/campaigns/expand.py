"""A campaign → the deterministic, ordered list of its runs.

Order (and so ``run_index``): cases (file order) × grid (cartesian product, keys in file
order, last key fastest) × zip (lists advanced together) × seeds (``base_seed + k``). The
same file always gives the same list, which is what lets a restarted campaign skip the runs
it already finished.

Assumptions and limitations: a key set by a case and by grid/zip takes the grid/zip value
(the later, more specific source wins); the case label is passed as no override.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from harness.campaigns.runner import RunSpec
from harness.campaigns.schema import Campaign

__all__ = ["expand_runs", "run_dir_name", "parameter_points"]


def parameter_points(campaign: Campaign) -> list[tuple[str, dict[str, Any]]]:
    """(case label, overrides) for every parameter point, seeds not included."""
    cases = [(c.label, dict(c.overrides)) for c in campaign.vary.cases] or [("base", {})]
    grid_keys = list(campaign.vary.grid)
    grid = list(itertools.product(*campaign.vary.grid.values())) if grid_keys else [()]
    zip_keys = list(campaign.vary.zip)
    zipped = list(zip(*campaign.vary.zip.values(), strict=True)) if zip_keys else [()]
    points = []
    for (label, case_overrides), g, z in itertools.product(cases, grid, zipped):
        overrides = {**case_overrides, **dict(zip(grid_keys, g, strict=True))}
        overrides.update(zip(zip_keys, z, strict=True))
        points.append((label, overrides))
    return points


def run_dir_name(run_index: int) -> str:
    return f"run_{run_index:05d}"


def expand_runs(
    campaign: Campaign, campaign_id: str, scenario_path: str | Path, out_root: str | Path
) -> list[tuple[str, RunSpec]]:
    """(case label, RunSpec) for every run, in run-index order."""
    seeds = [campaign.monte_carlo.base_seed + k for k in range(campaign.monte_carlo.seeds)]
    out = Path(out_root) / campaign_id
    runs = []
    for i, ((label, overrides), seed) in enumerate(
        itertools.product(parameter_points(campaign), seeds)
    ):
        spec = RunSpec(
            campaign_id=campaign_id,
            run_index=i,
            scenario_path=str(scenario_path),
            overrides=overrides,
            seed=seed,
            out_dir=str(out / run_dir_name(i)),
        )
        runs.append((label, spec))
    return runs
