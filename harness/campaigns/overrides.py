"""Dotted-key overrides of a nested scenario mapping: ``comet.jets.strength``,
``dust.kicks[0].t_s``.

Pure functions on plain data (what ``yaml.safe_load`` returns). Run functions call
:func:`apply_overrides` on the base scenario before validating it.

Assumptions and limitations: keys are identifiers (letters, digits, ``_``); a missing
mapping key is created (a scenario may leave a default out), a missing list index is an
error (inventing list items would hide a typo).
"""

from __future__ import annotations

import copy
import re
from typing import Any

__all__ = ["DOTTED_KEY_PATTERN", "OverrideError", "apply_overrides", "parse_dotted_key"]

DOTTED_KEY_PATTERN = r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$"
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


class OverrideError(KeyError):
    """A dotted key does not fit the scenario's structure."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def parse_dotted_key(key: str) -> tuple[str | int, ...]:
    """``"dust.kicks[0].t_s"`` → ``("dust", "kicks", 0, "t_s")``."""
    if not re.match(DOTTED_KEY_PATTERN, key):
        raise OverrideError(
            f"expected a dotted key like 'comet.activity' or 'dust.kicks[0].t_s', got {key!r}"
        )
    return tuple(
        m.group(1) if m.group(1) is not None else int(m.group(2)) for m in _PART.finditer(key)
    )


def apply_overrides(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of ``base`` with each dotted key set to its value."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        parts = parse_dotted_key(key)
        node: Any = out
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = key if depth == 0 else f"{key} (at {parts[depth]!r})"
            if isinstance(part, int):
                if not isinstance(node, list) or not -len(node) <= part < len(node):
                    size = len(node) if isinstance(node, list) else None
                    raise OverrideError(
                        f"override {where}: expected a list with an item {part}, got "
                        f"{'a list of ' + str(size) if size is not None else type(node).__name__}"
                    )
            elif not isinstance(node, dict):
                raise OverrideError(
                    f"override {where}: expected a mapping, got {type(node).__name__}"
                )
            if last:
                node[part] = copy.deepcopy(value)
            else:
                if isinstance(node, dict) and part not in node:
                    node[part] = [] if isinstance(parts[depth + 1], int) else {}
                node = node[part]
    return out
