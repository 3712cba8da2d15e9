"""Size figures of the harness: its longest functions and its orchestrator modules' lengths.

``python scripts/code_figures.py [--top N] [--root DIR]`` prints the N longest functions under
``harness/`` (lines from ``def`` to the function's last line, decorators left out, nested
functions counted in their parent and again on their own) and the line count of each
``harness/orchestrator/*.py``, longest first. Issue #19 asks for the longest function
<= 80 lines and no orchestrator module over 500 lines; the figures are printed, not enforced.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path
from typing import NamedTuple


class FunctionLength(NamedTuple):
    """One function's span: ``lines`` = end_lineno - lineno + 1 of its ``def``."""

    lines: int
    path: str
    name: str
    lineno: int


def function_lengths(root: Path, package: str = "harness") -> list[FunctionLength]:
    """Every (async) function and method under ``root/package``, longest first."""
    found: list[FunctionLength] = []
    for path in sorted((root / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None  # ast.parse always sets it
                span = node.end_lineno - node.lineno + 1
                found.append(
                    FunctionLength(span, str(path.relative_to(root)), node.name, node.lineno)
                )
    return sorted(found, key=lambda f: (-f.lines, f.path, f.lineno))


def module_lengths(root: Path, folder: str = "harness/orchestrator") -> list[tuple[int, str]]:
    """(line count, path) of each module in ``root/folder``, longest first."""
    sizes = [
        (len(p.read_text(encoding="utf-8").splitlines()), str(p.relative_to(root)))
        for p in sorted((root / folder).glob("*.py"))
    ]
    return sorted(sizes, key=lambda s: (-s[0], s[1]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--top", type=int, default=10)
    p.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    args = p.parse_args()
    print(f"longest functions in harness/ (top {args.top}):")
    for f in function_lengths(args.root)[: args.top]:
        print(f"  {f.lines:4d}  {f.path}:{f.lineno}  {f.name}")
    print("orchestrator modules:")
    for lines, path in module_lengths(args.root):
        print(f"  {lines:4d}  {path}")


if __name__ == "__main__":
    main()
