"""The run interface: what one run of a campaign gets (:class:`RunSpec`) and gives back
(:class:`RunResult`), and how a run function is found from an import string.

A run function is any ``Callable[[RunSpec], RunResult]`` importable as ``"module:callable"``.
Executors import it inside each worker process (local or Ray), so it must be a module-level
name, and it must be deterministic in ``(scenario_path, overrides, seed)``: the same spec
gives the same metrics on every executor.

Assumptions and limitations: metrics are floats (a non-finite value is stored as null);
artifacts are paths of files the run wrote, preferably under ``out_dir``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = [
    "DEFAULT_RUNNER",
    "RunFunction",
    "RunResult",
    "RunSpec",
    "RunStatus",
    "RunnerImportError",
    "resolve_runner",
]

DEFAULT_RUNNER = "harness.orchestrator.run:run_spec"

RunStatus = Literal["succeeded", "failed", "cancelled", "interrupted"]


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run: a base scenario file, dotted-key overrides, a seed, an output folder."""

    campaign_id: str
    run_index: int
    scenario_path: str
    overrides: dict[str, Any]
    seed: int
    out_dir: str


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a run reports: its status, scalar metrics, artifact paths, and an error text."""

    status: RunStatus
    metrics: dict[str, float] = field(default_factory=dict)
    artifacts: dict[str, str] = field(default_factory=dict)
    error: str | None = None


RunFunction = Callable[[RunSpec], RunResult]


class RunnerImportError(ImportError):
    """A run function's import string does not name an importable callable."""


def resolve_runner(import_string: str) -> RunFunction:
    """Import ``"package.module:callable"`` and return the callable."""
    module_name, sep, attr = import_string.partition(":")
    if not sep or not module_name or not attr:
        raise RunnerImportError(
            f"expected a run function as 'module:callable', got {import_string!r}"
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise RunnerImportError(
            f"cannot import the run function's module {module_name!r} (from {import_string!r}): "
            f"{err}"
        ) from err
    fn = module
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise RunnerImportError(
                f"module {module_name!r} has no attribute {attr!r} (from {import_string!r})"
            )
    if not callable(fn):
        raise RunnerImportError(
            f"{import_string!r} names a {type(fn).__name__}, expected a callable"
        )
    return fn  # type: ignore[return-value]
