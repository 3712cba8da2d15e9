"""Schemathesis with hostile bodies: alias bombs, deep nesting, huge integers and strings,
paths out of the roots and NaN bounds, sent through the OpenAPI operation POST /campaigns.
Every one is refused with a 4xx (never a 5xx), a short body, and no file content."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st
from security_fixtures import AUTH, alias_bomb, campaign, make_settings

from harness.service.app import create_app

_TMP = Path(tempfile.mkdtemp(prefix="comet_hil_hostile_"))
_APP = create_app(make_settings(_TMP))
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)
_OUTSIDE = str(_TMP / "outside" / "secret.yaml")


@pytest.fixture(scope="module", autouse=True)
def _lifespan() -> Iterator[None]:
    with TestClient(_APP):
        yield
    shutil.rmtree(_TMP, ignore_errors=True)


_paths = st.sampled_from(["/etc/passwd", "/etc/shadow", _OUTSIDE, "../outside/secret.yaml",
                          "../../../../../../../../etc/passwd", "/proc/self/environ"])
_path_keys = st.sampled_from(["scene", "trajectory.file", "stars.path", "source_dir",
                              "comet.nucleus.mesh", "knobs.log_path"])


@st.composite
def hostile_bodies(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["bomb", "bomb-in-grid", "deep-flow", "deep-block", "digits",
                                 "string", "scenario", "override", "baseline", "nan", "size"]))
    if kind == "bomb":
        return alias_bomb(draw(st.integers(6, 12)), draw(st.integers(5, 12)))
    if kind == "bomb-in-grid":
        anchors = alias_bomb(draw(st.integers(6, 10))).replace("\n", "\n  ")
        top = "a" + str(anchors.count("&a") - 1)
        return f"x:\n  {anchors}\n" + campaign(grid=f"{{comet.activity: [*{top}]}}")
    if kind == "deep-flow":
        n = draw(st.integers(50, 50_000))
        return "name: x\ndescription: " + "[" * n + "]" * n + "\n"
    if kind == "deep-block":
        n = draw(st.integers(40, 400))
        return "name: x\nd:\n" + "".join(" " * i + "- \n" for i in range(1, n))
    if kind == "digits":
        return campaign().replace("seeds: 2", "seeds: " + "9" * draw(st.integers(31, 6000)))
    if kind == "string":
        return campaign() + "description: " + "x" * draw(st.integers(10_001, 900_000)) + "\n"
    if kind == "scenario":
        return campaign(scenario=draw(_paths))
    if kind == "override":
        return campaign(grid=f"{{{draw(_path_keys)}: [{draw(_paths)}]}}")
    if kind == "baseline":
        return campaign(extra=f"baseline: {{path: {draw(_paths)}}}\n")
    if kind == "nan":
        bound = draw(st.sampled_from([".nan", ".inf", "-.inf", ".NaN"]))
        return campaign(extra=f"thresholds: [{{metric: peak_i_over_f, le: {bound}}}]\n")
    return campaign(grid=f"{{camera.size_px: [{draw(st.integers(2049, 10**9))}]}}")


@given(body=hostile_bodies())
@settings(max_examples=40, deadline=None)
def test_hostile_bodies_are_refused_without_server_errors(body: str) -> None:
    """Validation Test Description: for 40 generated hostile bodies (alias bombs, 40–50 000
    levels of nesting, 31–6000-digit integers, 10 k–900 k-character strings, paths out of
    the roots in scenario/override/baseline, NaN/∞ bounds, size_px over the limit) POST
    /campaigns answers 413 or 422 — never 5xx, never 202 — with a body under 20 KB that
    quotes no planted file (schemathesis' not_a_server_error check on the operation)."""
    case = schema["/campaigns"]["POST"].Case(body=body, media_type="application/x-yaml",
                                             headers=dict(AUTH))
    response = case.call()
    assert response.status_code in (413, 422), (response.status_code, response.text[:300])
    assert len(response.content) < 20_000
    assert "secret-content" not in response.text and "root:x" not in response.text
    case.validate_response(response, checks=(schemathesis.checks.not_a_server_error,))
