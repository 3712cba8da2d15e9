"""Service settings, validated at startup: from a YAML config file and ``COMET_HIL_*``
environment variables (the environment wins).

The API token comes from ``api_token`` in the config or ``COMET_HIL_API_TOKEN``; it is a
``SecretStr`` (its repr is masked, so it never reaches a log line). The development default
token is refused unless ``environment`` is ``development``.

Assumptions and limitations: one token (a bench or CI job per token is future work).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, SecretStr, model_validator

__all__ = ["DEV_TOKEN", "Settings", "load_settings"]

DEV_TOKEN = "changethis"
_ENV = {
    "environment": "COMET_HIL_ENVIRONMENT",
    "api_token": "COMET_HIL_API_TOKEN",
    "database_url": "COMET_HIL_DATABASE_URL",
    "data_dir": "COMET_HIL_DATA_DIR",
    "campaigns_dir": "COMET_HIL_CAMPAIGNS_DIR",
}


class Settings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    environment: Literal["development", "test", "production"] = "production"
    api_token: SecretStr = SecretStr(DEV_TOKEN)
    database_url: str = "sqlite:///comet_hil.db"
    data_dir: Path = Path("runs/service")  # run outputs, plots, reports
    campaigns_dir: Path = Path("campaigns")  # submitted scenario paths resolve here
    allowed_runners: tuple[str, ...] = ("harness.orchestrator.run:run_spec",)
    benches: tuple[str, ...] = ()
    max_concurrent_campaigns: int = Field(default=2, ge=1, le=64)
    max_queued_campaigns: int = Field(default=10_000, ge=1)
    max_body_bytes: int = Field(default=1_000_000, ge=1000)

    @model_validator(mode="after")
    def _no_default_secret(self) -> Settings:
        if self.environment != "development" and self.api_token.get_secret_value() == DEV_TOKEN:
            raise ValueError(
                f"the API token is the development default {DEV_TOKEN!r} but environment is "
                f"{self.environment!r}: set COMET_HIL_API_TOKEN (or api_token in the config)"
            )
        if len(self.api_token.get_secret_value()) < 8:
            raise ValueError("the API token must have at least 8 characters")
        return self


def load_settings(config_path: str | Path | None = None, **overrides: object) -> Settings:
    """Config file (``COMET_HIL_CONFIG`` if not given), then environment, then ``overrides``."""
    data: dict[str, object] = {}
    path = config_path or os.environ.get("COMET_HIL_CONFIG")
    if path:
        loaded = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"{path}: expected a mapping of settings, got {type(loaded).__name__}")
        data.update(loaded)
    for field, var in _ENV.items():
        if var in os.environ:
            data[field] = os.environ[var]
    for field, var in (("allowed_runners", "COMET_HIL_RUNNERS"), ("benches", "COMET_HIL_BENCHES")):
        if var in os.environ:
            data[field] = tuple(s for s in os.environ[var].split(",") if s)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return Settings.model_validate(data)
