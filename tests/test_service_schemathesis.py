"""Property-based API tests from the OpenAPI document (schemathesis): no 500s anywhere."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import settings
from service_fixtures import TOKEN, service_settings

from harness.service.app import create_app

# schemathesis parametrizes at import time, so the app (and its scratch dir) exist then;
# the module fixture runs its lifespan and removes the dir afterwards.
_TMP = Path(tempfile.mkdtemp(prefix="comet_hil_schemathesis_"))
_APP = create_app(service_settings(_TMP))
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)


@pytest.fixture(scope="module", autouse=True)
def _lifespan() -> Iterator[None]:
    with TestClient(_APP):  # store and manager stay up for the module
        yield
    shutil.rmtree(_TMP, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=25, deadline=None)
def test_no_server_errors(case: schemathesis.Case) -> None:
    """Validation Test Description: for generated requests to every operation (valid and
    invalid bodies, parameters and headers, with the valid token) the service never
    answers 5xx (schemathesis' not_a_server_error check)."""
    case.headers = {**(case.headers or {}), "Authorization": f"Bearer {TOKEN}"}
    response = case.call()
    assert response.status_code < 500, response.text
    case.validate_response(response, checks=(schemathesis.checks.not_a_server_error,))
