"""Fixtures shared by the campaign and service tests: store URLs for SQLite and PostgreSQL,
the toy scenario and runner, and a campaign-text builder."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

TESTS_DIR = Path(__file__).resolve().parent
DATA_DIR = TESTS_DIR / "campaign_data"
TOY_SCENARIO = DATA_DIR / "toy_scenario.yaml"
TOY_RUNNER = "campaign_toy_runner:run_spec"
PG_HOST = os.environ.get("COMET_HIL_TEST_PG_HOST", "127.0.0.1")  # CI containers: "postgres"
PG_ADMIN = f"host={PG_HOST} port=5432 user=postgres dbname=postgres"


def toy_campaign_text(
    name: str = "toy",
    grid: str = "{comet.activity: [0.5, 1.0]}",
    seeds: int = 2,
    extra: str = "",
    scenario: str = "toy_scenario.yaml",
) -> str:
    return (
        f"name: {name}\n"
        f"scenario: {scenario}\n"
        f"runner: {TOY_RUNNER}\n"
        f"vary:\n  grid: {grid}\n"
        f"monte_carlo: {{seeds: {seeds}, base_seed: 7}}\n"
        "metrics: [peak_i_over_f, mean_i_over_f]\n"
        f"{extra}"
    )


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL database, dropped afterwards."""
    import psycopg

    name = f"comet_hil_test_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"postgresql+psycopg://postgres@{PG_HOST}:5432/{name}"
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """The store's URL, once for SQLite (WAL file) and once for PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'store.db'}"
    return request.getfixturevalue("pg_url")
