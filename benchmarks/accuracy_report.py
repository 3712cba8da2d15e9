"""The accuracy–cost report (harness.effects.report): every benchmark table on one page.

Writes benchmarks/results/accuracy_report.md and accuracy_report.png; ``--plot-copy
docs/images/accuracy_pareto.png`` keeps a tracked copy of the plot; ``--costs`` measures
each effect's cost when on at ``--cost-size``² (default 1024) into effect_costs.json.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.effects.report import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
