"""Helpers of the security tests: a service whose campaigns folder is a scratch copy (so a
test can plant files and symlinks in it), and the hostile inputs the issue measured."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from campaign_fixtures import DATA_DIR, TOY_RUNNER, toy_campaign_text
from fastapi.testclient import TestClient
from service_fixtures import AUTH, TOKEN, YAML

from harness.service.app import create_app
from harness.service.settings import Settings

__all__ = ["AUTH", "TOKEN", "YAML", "alias_bomb", "campaign", "make_settings", "service"]

SECRET_LINE = "root:x:0:0:the-secret-content-of-a-file"  # planted outside the roots


def make_settings(tmp: Path, **overrides: Any) -> Settings:
    """Test settings: campaigns_dir is tmp/campaigns (with the toy scenario), data in tmp."""
    campaigns = tmp / "campaigns"
    if not campaigns.exists():
        campaigns.mkdir(parents=True)
        shutil.copy(DATA_DIR / "toy_scenario.yaml", campaigns / "toy_scenario.yaml")
        (tmp / "outside").mkdir()
        (tmp / "outside" / "secret.yaml").write_text(f"{SECRET_LINE}\n")
        (tmp / "outside" / "secret.json").write_text('{"x": "' + SECRET_LINE + '"}\n')
    fields: dict[str, Any] = {
        "environment": "test",
        "api_token": TOKEN,
        "database_url": f"sqlite:///{tmp / 'service.db'}",
        "data_dir": tmp / "data",
        "campaigns_dir": campaigns,
        "allowed_runners": (TOY_RUNNER,),
        "benches": ("bench-a",),
    }
    fields.update(overrides)
    return Settings(**fields)


@contextmanager
def service(tmp: Path, **overrides: Any) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp, **overrides))) as client:
        yield client


def campaign(**kwargs: Any) -> str:
    return toy_campaign_text(**kwargs)


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """The "billion laughs" document: ``width**levels`` strings from a few hundred bytes."""
    lines = ['a0: &a0 ["lol"]']
    for i in range(1, levels + 1):
        refs = ",".join(f"*a{i - 1}" for _ in range(width))
        lines.append(f"a{i}: &a{i} [{refs}]")
    return "\n".join(lines) + "\n"
