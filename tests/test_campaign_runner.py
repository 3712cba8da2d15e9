"""The run interface: resolving run functions from import strings."""

from __future__ import annotations

import pytest

from harness.campaigns.runner import RunnerImportError, resolve_runner


def test_resolve_runner_finds_a_callable() -> None:
    """Validation Test Description: 'campaign_toy_runner:run_spec' resolves to the test
    runner's function object itself (identity)."""
    import campaign_toy_runner

    assert resolve_runner("campaign_toy_runner:run_spec") is campaign_toy_runner.run_spec


@pytest.mark.parametrize(
    ("spec", "msg"),
    [
        ("no_colon", "expected a run function as 'module:callable'"),
        ("harness.no_such_module_xyz:run_spec", "cannot import the run function's module"),
        ("campaign_toy_runner:missing", "has no attribute 'missing'"),
        ("campaign_toy_runner:TOY", "names a"),
    ],
)
def test_resolve_runner_errors(spec: str, msg: str) -> None:
    """Validation Test Description: malformed or unresolvable import strings raise
    RunnerImportError saying what was expected and quoting the string."""
    import campaign_toy_runner

    campaign_toy_runner.TOY = 1  # a non-callable attribute for the last case
    with pytest.raises(RunnerImportError, match=msg):
        resolve_runner(spec)
