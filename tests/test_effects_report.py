"""The accuracy–cost report (harness.effects.report): Pareto front, decision table, files.

References: a brute-force dominance check for the Pareto front; the planner's own
decisions for the table; the written files for main().
"""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path

import numpy as np

from harness.effects.report import decision_table, main, pareto_front

RESULTS = Path(__file__).parent.parent / "benchmarks" / "results"


def test_pareto_front_against_brute_force() -> None:
    """Validation Test Description: on 40 random (cost, error) points with ties, a point is
    on the front exactly when no other point is ≤ in both and < in one (checked pairwise)."""
    rng = np.random.default_rng(3)
    c = rng.integers(0, 8, 40).astype(float)
    e = rng.integers(0, 8, 40).astype(float)
    front = pareto_front(list(c), list(e))
    for i in range(40):
        dominated = any(
            c[j] <= c[i] and e[j] <= e[i] and (c[j] < c[i] or e[j] < e[i])
            for j, _ in itertools.product(range(40), [0])
        )
        assert front[i] == (not dominated)


def test_decision_table_far_tail_inside_grains() -> None:
    """Validation Test Description: the report's decision table (planner defaults) has the
    far scene running the tail and skipping the grains, and the inside scene the reverse."""
    _, table = decision_table()
    assert table["far"]["tail"]["on"] and not table["far"]["grains"]["on"]
    assert table["inside"]["grains"]["on"] and not table["inside"]["tail"]["on"]


def test_main_writes_markdown_and_plots(tmp_path: Path) -> None:
    """Validation Test Description: main() on a copy of two results files writes the
    markdown (with the effects figures and the missing files named) and both PNGs."""
    for name in ("effects", "integrator_accuracy"):
        shutil.copy(RESULTS / f"{name}.json", tmp_path / f"{name}.json")
    copy = tmp_path / "docs" / "pareto.png"
    assert main(["--results", str(tmp_path), "--plot-copy", str(copy)]) == 0
    md = (tmp_path / "accuracy_report.md").read_text()
    speedup = json.loads((tmp_path / "effects.json").read_text())["speedup_far"]
    assert f"{speedup:.3g}" in md
    assert "Missing results: accuracy_vs_time" in md
    assert (tmp_path / "accuracy_report.png").stat().st_size > 1000
    assert copy.read_bytes() == (tmp_path / "accuracy_report.png").read_bytes()
