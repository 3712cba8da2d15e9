"""Campaign files: schema, error messages with file/line/key, the shipped campaigns."""

from __future__ import annotations

from pathlib import Path

import pytest
from campaign_fixtures import DATA_DIR, toy_campaign_text

from harness.campaigns.schema import check_scenario_exists, load_campaign, parse_campaign_text
from renderer.config_yaml import ConfigError

REPO = Path(__file__).resolve().parent.parent
SHIPPED = ["demo.yaml", "activity_sweep.yaml", "reacquisition.yaml", "nightly.yaml"]


def test_valid_campaign_parses_with_counts() -> None:
    """Validation Test Description: a grid of 2 × 3 values with 4 seeds parses and counts
    2·3·4 = 24 runs (product rule), with the defaults of omitted sections."""
    c = parse_campaign_text(
        toy_campaign_text(grid="{comet.activity: [0.5, 1.0], camera.range_km: [1, 2, 3]}", seeds=4)
    )
    assert c.n_runs() == 24
    assert c.mode == "sil" and c.executor.kind == "local" and c.bench is None
    assert c.varied_keys() == ["comet.activity", "camera.range_km"]


@pytest.mark.parametrize(
    ("extra_or_edit", "line", "key", "msg"),
    [
        ("monte_carlo: {seeds: 0, base_seed: 7}", 6, "monte_carlo.seeds", "greater than or equal"),
        ("colour: blue", 8, "colour", "unknown key"),
        ("mode: hil", 8, "bench", "a HIL campaign needs a bench name"),
        ("thresholds:\n  - {metric: peak_i_over_f, le: 1, ge: 0}", 9, "thresholds[0]", "exactly"),
        ("thresholds:\n  - {metric: nope, le: 1}", 9, "thresholds[0].metric", "not among"),
    ],
)
def test_errors_name_line_and_key(extra_or_edit: str, line: int, key: str, msg: str) -> None:
    """Validation Test Description: each malformed campaign raises ConfigError whose text
    starts ``<source>:<line>: <key>:`` with the line counted by hand in the fixture text."""
    text = toy_campaign_text()
    if extra_or_edit.startswith("monte_carlo"):
        text = text.replace("monte_carlo: {seeds: 2, base_seed: 7}", extra_or_edit)
    else:
        text += extra_or_edit + "\n"
    with pytest.raises(ConfigError) as info:
        parse_campaign_text(text, "bad.yaml")
    assert f"bad.yaml:{line}: {key}: " in str(info.value)
    assert msg in str(info.value)


def test_zip_length_mismatch_names_the_short_list() -> None:
    """Validation Test Description: zipped lists of lengths 2 and 3 are refused at the line
    of the mismatching key, with both lengths in the message."""
    text = (
        "name: z\nscenario: s.yaml\nvary:\n  zip:\n"
        "    dust.kicks[0].t_s: [1, 2]\n    dust.kicks[0].dL_Nms: [0.1, 0.2, 0.3]\n"
    )
    with pytest.raises(ConfigError, match=r"z.yaml:6: vary.zip.dust.kicks\[0\].dL_Nms: .*2.*3"):
        parse_campaign_text(text, "z.yaml")


def test_bad_dotted_key_and_missing_scenario() -> None:
    """Validation Test Description: a grid key that is not a dotted identifier path is
    refused at its line; a missing scenario file is refused by name."""
    with pytest.raises(ConfigError, match=r"k.yaml:5: vary.grid.comet..activity"):
        parse_campaign_text("name: k\nscenario: s.yaml\nvary:\n  grid:\n    comet..activity: [1]\n",
                            "k.yaml")
    c = parse_campaign_text(toy_campaign_text(scenario="missing.yaml"))
    with pytest.raises(ConfigError, match="expected an existing scenario file"):
        check_scenario_exists(c, DATA_DIR, "x")
    assert check_scenario_exists(parse_campaign_text(toy_campaign_text()), DATA_DIR, "x").is_file()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_campaigns_validate(name: str) -> None:
    """Validation Test Description: every shipped campaign file passes the schema, names a
    scenario under campaigns/scenarios/, and expands to a positive number of runs."""
    c = load_campaign(REPO / "campaigns" / name)
    assert c.scenario.startswith("scenarios/")
    assert c.n_runs() >= 1
