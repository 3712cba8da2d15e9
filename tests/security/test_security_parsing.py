"""Bounded parsing: aliases, depth, integer digits, string sizes and body size are limited;
parsing runs off the event loop under a time limit; 422s echo only short excerpts."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from security_fixtures import AUTH, YAML, alias_bomb, campaign, service

import harness.service.routes.campaigns as campaign_routes
from renderer.config_yaml import ConfigError, load_yaml_with_lines

JSON = {**AUTH, "Content-Type": "application/json"}


def _problem_text(r) -> str:  # noqa: ANN001
    assert r.status_code == 422, r.text[:300]
    return " ".join(p["msg"] for p in r.json()["detail"])


def test_alias_bomb_is_refused_by_the_loader() -> None:
    """Validation Test Description: a ~500-byte document whose aliases expand to 9⁹ ≈ 4·10⁸
    strings is refused by the YAML loader (ConfigError naming the alias budget) without
    being expanded (old code: 9 GB RSS, minutes)."""
    text = alias_bomb()
    assert len(text) < 600
    with pytest.raises(ConfigError, match="aliases"):
        load_yaml_with_lines(text, "<bomb>")


def test_expanded_size_is_bounded_within_the_alias_budget() -> None:
    """Validation Test Description: 40 aliases (inside the alias budget) that nest to
    2⁴⁰ values are refused on their expanded size, counted on the shared node graph."""
    lines = ["a0: &a0 [x, x]"] + [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}]" for i in range(1, 21)]
    with pytest.raises(ConfigError, match="once aliases are expanded"):
        load_yaml_with_lines("\n".join(lines), "<nest>")


def test_alias_bomb_in_a_grid_value_is_refused(tmp_path: Path) -> None:
    """Validation Test Description: the bomb placed inside a campaign's grid value → 422;
    nothing stored (old code: 202, 8 MB of spec and 8 MB of overrides stored, GET 14 MB)."""
    text = "anchors: &root\n  " + alias_bomb(levels=6).replace("\n", "\n  ") + "\n" + campaign(
        grid="{comet.activity: [*a6]}")
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=text, headers=YAML)
        assert r.status_code == 422 and len(r.content) < 20_000
        assert client.get("/campaigns", headers=AUTH).json()["count"] == 0


@pytest.mark.parametrize("kind", ["yaml-block", "yaml-flow", "json"])
def test_deep_nesting_is_a_422_not_a_500(tmp_path: Path, kind: str) -> None:
    """Validation Test Description: 100 000-deep nesting (YAML flow, JSON) and 500-deep
    block YAML → 422
    naming the nesting limit (old code: 500 RecursionError)."""
    depth = 100_000
    if kind == "json":
        body, headers = '{"name": "x", "description": ' + "[" * depth + "]" * depth + "}", JSON
    elif kind == "yaml-flow":
        body, headers = "name: x\ndescription: " + "[" * depth + "]" * depth + "\n", YAML
    else:
        body = "name: x\nd:\n" + "".join(" " * i + "- \n" for i in range(1, 500))
        headers = YAML
    with service(tmp_path) as client:
        text = _problem_text(client.post("/campaigns", content=body, headers=headers))
        assert "nesting" in text or "depth" in text


@pytest.mark.parametrize("headers", [YAML, JSON], ids=["yaml", "json"])
def test_huge_integer_is_a_422_not_a_500(tmp_path: Path, headers: dict[str, str]) -> None:
    """Validation Test Description: an integer of 5000 digits (over CPython's 4300-digit
    conversion limit) → 422 naming the digit limit (old code: 500 ValueError)."""
    digits = "9" * 5000
    if headers is JSON:
        body = '{"name": "x", "scenario": "toy_scenario.yaml", "monte_carlo": {"seeds": '
        body += digits + "}}"
    else:
        body = campaign().replace("seeds: 2", f"seeds: {digits}")
    with service(tmp_path) as client:
        text = _problem_text(client.post("/campaigns", content=body, headers=headers))
        assert "an integer of 5000" in text


def test_huge_string_and_long_description_echo_only_an_excerpt(tmp_path: Path) -> None:
    """Validation Test Description: a 900 KB description → 422 whose body is under 5 KB
    (old code: the whole 900 KB echoed back)."""
    body = campaign() + "description: " + "x" * 900_000 + "\n"
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=body, headers=YAML)
        assert r.status_code == 422 and len(r.content) < 5_000, len(r.content)


def test_body_over_the_limit_is_413_before_it_is_read(tmp_path: Path) -> None:
    """Validation Test Description: a Content-Length over max_body_bytes → 413 naming the
    limit, and so does a body that passes it while streaming."""
    with service(tmp_path, max_body_bytes=10_000) as client:
        r = client.post("/campaigns", content=b"x" * 20_000, headers=YAML)
        assert r.status_code == 413 and r.json() == {"detail": "body over 10000 bytes"}

        def chunks():  # no Content-Length: the limit must hold while streaming
            for _ in range(20):
                yield b"x" * 1000

        r = client.post("/campaigns", content=chunks(), headers=YAML)
        assert r.status_code == 413


def test_parsing_runs_off_the_event_loop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                         ) -> None:
    """Validation Test Description: while a submission's parse is held (a parse that blocks
    until released), GET /health answers — so the parse is not on the event loop (old code:
    parsing ran on the loop, /health waited for it)."""
    release, entered = threading.Event(), threading.Event()
    real = campaign_routes.parse_submission

    def held(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        entered.set()
        release.wait(30)
        return real(*args, **kwargs)

    monkeypatch.setattr(campaign_routes, "parse_submission", held)
    with service(tmp_path) as client:
        result: dict[str, int] = {}
        t = threading.Thread(target=lambda: result.setdefault(
            "submit", client.post("/campaigns", content=campaign(), headers=YAML).status_code))
        t.start()
        assert entered.wait(30)
        health = client.get("/health")
        submit_done_before_health = "submit" in result
        release.set()
        t.join(30)
        assert health.status_code == 200 and not submit_done_before_health
        assert result["submit"] == 202


def test_parsing_has_a_time_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Validation Test Description: a parse that takes longer than parse_timeout_s → 422
    naming the limit; nothing stored."""
    release = threading.Event()

    def slow(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        release.wait(30)
        raise AssertionError("released")

    monkeypatch.setattr(campaign_routes, "parse_submission", slow)
    with service(tmp_path, parse_timeout_s=0.5) as client:
        r = client.post("/campaigns", content=campaign(), headers=YAML)
        release.set()
        assert r.status_code == 422 and "longer than 0.5 s" in r.text
        assert client.get("/campaigns", headers=AUTH).json()["count"] == 0


def test_nan_threshold_is_refused(tmp_path: Path) -> None:
    """Validation Test Description: a threshold bound of .nan (YAML) → 422 naming
    ``thresholds[0].le`` (old code: accepted; every comparison with NaN is false)."""
    extra = "thresholds: [{metric: peak_i_over_f, le: .nan}]\n"
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=campaign(extra=extra), headers=YAML)
        assert r.status_code == 422 and r.json()["detail"][0]["key"] == "thresholds[0].le"


def test_alias_budget_and_value_count_are_checked_on_the_event_stream() -> None:
    """Validation Test Description: 101 uses of one scalar anchor exceed the 100-alias
    budget; a flat list of 250 000 numbers exceeds the 200 000-value bound while it is
    still being read (both ConfigError naming the line; old code: both accepted)."""
    with pytest.raises(ConfigError, match="more than 100 aliases"):
        load_yaml_with_lines("a: &x 1\nb: [" + ", ".join(["*x"] * 101) + "]\n", "<aliases>")
    with pytest.raises(ConfigError, match="more than 200000 values"):
        load_yaml_with_lines("a: [" + ",".join(["1"] * 250_000) + "]\n", "<wide>")
