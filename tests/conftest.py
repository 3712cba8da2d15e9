"""Shared fixtures and hypothesis settings for the comet-hil test suite."""

from __future__ import annotations

import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).parent))  # test helpers (reference_quadrature, …)

# CI machines are shared and noisy: no deadlines, derandomised for reproducible CI runs.
settings.register_profile(
    "ci", deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci")
