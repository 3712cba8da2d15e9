"""Ray executor against a local Ray (``ray.init(num_cpus=2)``) started in the test."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from campaign_fixtures import DATA_DIR, TESTS_DIR, toy_campaign_text

from harness.campaigns.engine import CampaignEngine
from harness.campaigns.executors import LocalExecutor, RayExecutor
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.store import Store


@pytest.fixture(scope="session")
def local_ray() -> Iterator[object]:
    """One local Ray for the session (its start-up takes seconds); workers find the
    repository and the test runner through PYTHONPATH."""
    import ray

    path = os.pathsep.join([str(TESTS_DIR.parent), str(TESTS_DIR)])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_16_runs_match_local_executor(local_ray: object, tmp_path: Path) -> None:
    """Validation Test Description: a 16-run campaign (4 activities × 4 seeds) run
    through Ray with 2 CPUs gives metrics bitwise equal to
    the same campaign through the local executor (same seeds → same numbers)."""
    text = toy_campaign_text(grid="{comet.activity: [0.0, 0.5, 1.0, 1.5]}", seeds=4)
    campaign = parse_campaign_text(text)
    metrics = {}
    for name, executor in (("local", LocalExecutor(workers=2)), ("ray", RayExecutor())):
        st = Store(f"sqlite:///{tmp_path / name}.db")
        engine = CampaignEngine(st, tmp_path / name, executor_factory=lambda _c, e=executor: e)
        cid = engine.create(campaign, text, DATA_DIR)
        assert engine.run(cid) == "completed"
        runs = st.runs(cid)
        assert [r.status for r in runs] == ["succeeded"] * 16
        metrics[name] = [(r.overrides, r.seed, r.metrics) for r in runs]
        st.close()
    assert metrics["ray"] == metrics["local"]
