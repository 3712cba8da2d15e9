"""Campaign expansion into runs, and dotted-key overrides."""

from __future__ import annotations

import itertools

import pytest
from campaign_fixtures import toy_campaign_text

from harness.campaigns.expand import expand_runs
from harness.campaigns.overrides import OverrideError, apply_overrides, parse_dotted_key
from harness.campaigns.schema import parse_campaign_text


def test_expansion_order_against_itertools_product() -> None:
    """Validation Test Description: cases × grid × zip × seeds expands in the documented
    order; the reference list is built independently with itertools.product; run indices
    are 0..N-1 and out_dir names are unique."""
    text = (
        "name: e\nscenario: s.yaml\nvary:\n"
        "  cases:\n    - {label: A, overrides: {comet.activity: 0.5}}\n"
        "    - {label: B, overrides: {comet.activity: 1.0}}\n"
        "  grid:\n    comet.jets.strength: [0, 10]\n    camera.size_px: [16, 32, 64]\n"
        "  zip:\n    dust.kicks[0].t_s: [1.0, 2.0]\n    dust.kicks[0].dL_Nms: [0.1, 0.2]\n"
        "monte_carlo: {seeds: 2, base_seed: 5}\n"
    )
    runs = expand_runs(parse_campaign_text(text), "cid", "/s.yaml", "/out")
    expected = [
        (lab, {"comet.activity": act, "comet.jets.strength": j, "camera.size_px": n,
               "dust.kicks[0].t_s": t, "dust.kicks[0].dL_Nms": dl}, seed)
        for (lab, act), j, n, (t, dl), seed in itertools.product(
            [("A", 0.5), ("B", 1.0)], [0, 10], [16, 32, 64], [(1.0, 0.1), (2.0, 0.2)], [5, 6]
        )
    ]
    assert len(runs) == 2 * 2 * 3 * 2 * 2
    assert [(lab, r.overrides, r.seed) for lab, r in runs] == expected
    assert [r.run_index for _, r in runs] == list(range(len(runs)))
    assert len({r.out_dir for _, r in runs}) == len(runs)
    again = expand_runs(parse_campaign_text(text), "cid", "/s.yaml", "/out")
    assert again == runs


def test_no_vary_gives_one_run_per_seed() -> None:
    """Validation Test Description: a campaign without vary gives seeds runs labelled
    'base' with no overrides and seeds base_seed + k."""
    runs = expand_runs(parse_campaign_text(toy_campaign_text(grid="{}", seeds=3)), "c", "s", "o")
    assert [(lab, r.overrides, r.seed) for lab, r in runs] == [("base", {}, s) for s in (7, 8, 9)]


def test_apply_overrides_sets_nested_and_indexed_keys() -> None:
    """Validation Test Description: dotted keys set nested mappings and list items, create
    missing mappings, leave the base untouched (deep copy) — compared with dicts by hand."""
    base = {"comet": {"activity": 1.0}, "dust": {"kicks": [{"t_s": 0.0}, {"t_s": 5.0}]}}
    out = apply_overrides(
        base, {"comet.activity": 0.5, "comet.jets.strength": 10, "dust.kicks[1].t_s": 7.0}
    )
    assert out == {
        "comet": {"activity": 0.5, "jets": {"strength": 10}},
        "dust": {"kicks": [{"t_s": 0.0}, {"t_s": 7.0}]},
    }
    assert base["comet"] == {"activity": 1.0} and base["dust"]["kicks"][1]["t_s"] == 5.0
    assert parse_dotted_key("dust.kicks[0].t_s") == ("dust", "kicks", 0, "t_s")


@pytest.mark.parametrize(
    ("key", "msg"),
    [
        ("dust.kicks[2].t_s", "expected a list with an item 2, got a list of 1"),
        ("comet.activity.x", "expected a mapping, got float"),
        ("comet..x", "expected a dotted key"),
    ],
)
def test_apply_overrides_errors(key: str, msg: str) -> None:
    """Validation Test Description: overrides that do not fit the structure raise
    OverrideError naming the key and what was expected."""
    with pytest.raises(OverrideError, match=msg.replace("[", r"\[")):
        apply_overrides({"comet": {"activity": 1.0}, "dust": {"kicks": [{"t_s": 0}]}}, {key: 1})
