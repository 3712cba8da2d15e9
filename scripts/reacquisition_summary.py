"""Summary of a reacquisition campaign folder: table, plot and JSON.

``python scripts/reacquisition_summary.py RUNS/<campaign id> [--out DIR]`` writes
``reacquisition_summary.{json,md,png}`` (harness.campaigns.reacquisition.write_summary) and
prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from harness.campaigns.reacquisition import write_summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("campaign_dir", type=Path)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    path = write_summary(args.campaign_dir, args.out)
    print(path.with_suffix(".md").read_text())
    print(f"wrote {path}, {path.with_suffix('.md')}, {path.with_suffix('.png')}")


if __name__ == "__main__":
    main()
