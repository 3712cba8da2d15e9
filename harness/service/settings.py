"""Service settings, validated at startup: from a YAML config file and ``COMET_HIL_*``
environment variables (the environment wins).

The API token comes from ``api_token`` in the config or ``COMET_HIL_API_TOKEN``; it is a
``SecretStr`` (its repr is masked, so it never reaches a log line). The development default
token is refused unless ``environment`` is ``development``.

Every limit the service enforces is a setting here (the README's "Security" section lists
them): file roots, body and YAML bounds, the parse time-out, image size, workers, run time,
runs per campaign, the executors (kind and Ray address are the server's, never a client's)
and the HIL benches.

Assumptions and limitations: one token (a bench or CI job per token is future work); Ray is
one connection per process, so every Ray executor must name the same address.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, SecretStr, ValidationError, model_validator

from renderer.config_yaml import YamlLimits

__all__ = ["DEV_TOKEN", "ExecutorSetting", "Settings", "SettingsError", "load_settings"]

DEV_TOKEN = "changethis"
_ENV = {
    "environment": "COMET_HIL_ENVIRONMENT",
    "api_token": "COMET_HIL_API_TOKEN",
    "database_url": "COMET_HIL_DATABASE_URL",
    "data_dir": "COMET_HIL_DATA_DIR",
    "campaigns_dir": "COMET_HIL_CAMPAIGNS_DIR",
}


class SettingsError(ValueError):
    """The settings are invalid; the message names each key and never carries a value."""


class ExecutorSetting(BaseModel):
    """A configured executor a campaign may pick by name (``executor.name``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["local", "ray"] = "local"
    address: str | None = None  # Ray only: "host:port", "ray://host:port" or None (local Ray)
    max_workers: int = Field(default=4, ge=1, le=256)  # local processes per campaign
    connect_timeout_s: float = Field(default=10.0, gt=0, le=600)  # Ray: reach the cluster


class Settings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    environment: Literal["development", "test", "production"] = "production"
    api_token: SecretStr = SecretStr(DEV_TOKEN)
    database_url: str = "sqlite:///comet_hil.db"
    data_dir: Path = Path("runs/service")  # run outputs, plots, reports
    campaigns_dir: Path = Path("campaigns")  # submitted scenario paths resolve here
    # the campaign run functions a submission may name: a scenario run, and a kicked run
    # paired with its control run (campaigns/reacquisition.yaml)
    allowed_runners: tuple[str, ...] = (
        "harness.orchestrator.run:run_spec",
        "harness.campaigns.reacquisition:run_kick_pair",
    )
    benches: tuple[str, ...] = ()
    max_concurrent_campaigns: int = Field(default=2, ge=1, le=64)
    max_queued_campaigns: int = Field(default=10_000, ge=1)
    max_body_bytes: int = Field(default=1_000_000, ge=1000)
    # Files: every path a campaign, scenario, override or baseline names must resolve
    # (symlinks followed) inside campaigns_dir, data_dir or one of these.
    allowed_paths: tuple[Path, ...] = ()
    # Parsing: YAML bounds (see renderer.config_yaml.YamlLimits) and the parse time-out.
    max_yaml_aliases: int = Field(default=100, ge=0, le=10_000)
    max_yaml_nodes: int = Field(default=50_000, ge=100, le=10_000_000)
    max_nesting_depth: int = Field(default=32, ge=4, le=200)
    max_string_chars: int = Field(default=100_000, ge=100)
    max_int_digits: int = Field(default=30, ge=5, le=4000)
    parse_timeout_s: float = Field(default=10.0, gt=0, le=600)
    # Resources of a campaign.
    max_runs_per_campaign: int = Field(default=10_000, ge=1, le=100_000)
    max_size_px: int = Field(default=2048, ge=8, le=16_384)  # any size_px a scenario asks for
    default_run_timeout_s: float = Field(default=3600.0, gt=0)
    max_run_timeout_s: float = Field(default=6 * 3600.0, gt=0)
    executors: dict[str, ExecutorSetting] = Field(
        default_factory=lambda: {"local": ExecutorSetting()}, min_length=1
    )
    default_executor: str = "local"
    shutdown_grace_s: float = Field(default=5.0, gt=0, le=600)  # SIGTERM → stopped

    @model_validator(mode="after")
    def _no_default_secret(self) -> Settings:
        token = self.api_token.get_secret_value()
        if self.environment != "development" and token == DEV_TOKEN:
            raise ValueError(
                f"the API token is the development default {DEV_TOKEN!r} but environment is "
                f"{self.environment!r}: set COMET_HIL_API_TOKEN (or api_token in the config)"
            )
        if len(token.strip()) < 8 or token != token.strip():
            raise ValueError(
                "the API token must have at least 8 characters other than white space and "
                "no leading or trailing white space"
            )
        return self

    @model_validator(mode="after")
    def _executors(self) -> Settings:
        if self.default_executor not in self.executors:
            raise ValueError(
                f"default_executor {self.default_executor!r} is not among the configured "
                f"executors {sorted(self.executors)}"
            )
        ray_addresses = {e.address for e in self.executors.values() if e.kind == "ray"}
        if len(ray_addresses) > 1:
            raise ValueError(
                "every Ray executor must name the same address (one Ray connection per "
                f"process), got {len(ray_addresses)} different ones"
            )
        if self.default_run_timeout_s > self.max_run_timeout_s:
            raise ValueError("default_run_timeout_s must not exceed max_run_timeout_s")
        return self

    def yaml_limits(self) -> YamlLimits:
        return YamlLimits(
            max_bytes=self.max_body_bytes,
            max_aliases=self.max_yaml_aliases,
            max_nodes=self.max_yaml_nodes,
            max_depth=self.max_nesting_depth,
            max_scalar_chars=self.max_string_chars,
            max_int_digits=self.max_int_digits,
        )

    def roots(self) -> tuple[Path, ...]:
        """The folders client-named paths must resolve inside (symlinks resolved)."""
        return tuple(p.resolve() for p in (self.campaigns_dir, self.data_dir, *self.allowed_paths))


def load_settings(config_path: str | Path | None = None, **overrides: object) -> Settings:
    """Config file (``COMET_HIL_CONFIG`` if not given), then environment, then ``overrides``."""
    data: dict[str, object] = {}
    path = config_path or os.environ.get("COMET_HIL_CONFIG")
    if path:
        loaded = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(loaded, dict):
            kind = type(loaded).__name__
            raise SettingsError(f"{path}: expected a mapping of settings, got {kind}")
        data.update(loaded)
    for field, var in _ENV.items():
        if var in os.environ:
            data[field] = os.environ[var]
    for field, var in (("allowed_runners", "COMET_HIL_RUNNERS"), ("benches", "COMET_HIL_BENCHES")):
        if var in os.environ:
            data[field] = tuple(s for s in os.environ[var].split(",") if s)
    if "COMET_HIL_ALLOWED_PATHS" in os.environ:  # folders, separated like PATH
        data["allowed_paths"] = tuple(
            s for s in os.environ["COMET_HIL_ALLOWED_PATHS"].split(os.pathsep) if s
        )
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Settings.model_validate(data)
    except ValidationError as err:
        # pydantic's text quotes the input (the whole mapping, token included): name the
        # keys and the rule only.
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or 'settings'}: {e['msg']}"
            for e in err.errors(include_input=False, include_url=False)
        )
        raise SettingsError(f"invalid settings: {problems}") from None
