"""YAML → validated value types, with errors that name the file, the line and the key.

PyYAML's composer keeps every node's position; pydantic reports each error with the path
of keys that led to it. Joining the two gives messages like
``far.yaml:14: comet.nucleus.radius_km: Input should be greater than 0 (got -1.0)``.
The harness's scenario and campaign loaders use the same machinery.

Assumptions and limitations: one YAML document per file; anchors and aliases are resolved
by PyYAML (an error inside an alias is reported at the alias's line).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import TypeAdapter, ValidationError

__all__ = ["ConfigError", "LineMap", "load_yaml_with_lines", "validate_with_lines", "load_config"]

T = TypeVar("T")
KeyPath = tuple[Hashable, ...]


class ConfigError(ValueError):
    """A configuration file is malformed; ``problems`` lists (line, dotted key, message)."""

    def __init__(self, source: str, problems: list[tuple[int | None, str, str]]) -> None:
        self.source = source
        self.problems = problems
        lines = [
            f"{source}:{line if line is not None else '?'}: {key or '<top level>'}: {msg}"
            for line, key, msg in problems
        ]
        super().__init__("\n".join(lines))


class LineMap:
    """Maps key paths of a YAML document to the 1-based line where each key (or item) sits."""

    def __init__(self, lines: dict[KeyPath, int]) -> None:
        self._lines = lines

    def line_of(self, path: KeyPath) -> int | None:
        """The line of ``path``, or of its deepest prefix present in the document."""
        p = tuple(path)
        while p:
            if p in self._lines:
                return self._lines[p]
            p = p[:-1]
        return self._lines.get((), None)


def _walk(
    node: yaml.Node, path: KeyPath, out: dict[KeyPath, int], source: str = "<string>"
) -> None:
    """Record the line of every key and item; a key repeated in one mapping is an error
    (PyYAML keeps the last silently: a second ``time:`` block would reset the first)."""
    if isinstance(node, yaml.MappingNode):
        seen: dict[Hashable, int] = {}
        for key_node, value_node in node.value:
            key = key_node.value
            line = key_node.start_mark.line + 1
            if isinstance(key, str) and key_node.tag != "tag:yaml.org,2002:merge":
                if key in seen:
                    raise ConfigError(
                        source,
                        [(line, _dotted((*path, key)),
                          f"duplicate key (first given at line {seen[key]})")],
                    )
                seen[key] = line
            out[(*path, key)] = line
            _walk(value_node, (*path, key), out, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out[(*path, i)] = item.start_mark.line + 1
            _walk(item, (*path, i), out, source)


def load_yaml_with_lines(text: str, source: str = "<string>") -> tuple[Any, LineMap]:
    """Parse YAML text into plain Python data plus the line of every key."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(source, [(line, "", f"not valid YAML: {err}")]) from err
    lines: dict[KeyPath, int] = {(): 1}
    if node is not None:
        _walk(node, (), lines, source)
    return data, LineMap(lines)


def _dotted(path: KeyPath) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def validate_with_lines(
    cls: type[T] | Any, data: Any, lines: LineMap, source: str, key_prefix: KeyPath = ()
) -> T:
    """Validate ``data`` as ``cls`` (a pydantic dataclass/model or type); errors name lines."""
    try:
        return TypeAdapter(cls).validate_python(data)
    except ValidationError as err:
        problems = []
        for e in err.errors():
            loc = tuple(
                p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-"))
            )
            path = (*key_prefix, *loc)
            msg = e["msg"]
            if e["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
                msg = "unknown key"
            elif "input" in e and not isinstance(e["input"], dict | list):
                msg = f"{msg} (got {e['input']!r})"
            problems.append((lines.line_of(path), _dotted(path), msg))
        raise ConfigError(source, problems) from err


def load_config(
    path: str | Path,
    cls: type[T],
    preprocess: Callable[[Any, LineMap, str], Any] | None = None,
) -> T:
    """Read a YAML file and validate it as ``cls``; ``preprocess`` may expand shorthands."""
    p = Path(path)
    source = str(p)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(source, [(None, "", f"cannot read the file: {err.strerror}")]) from err
    data, lines = load_yaml_with_lines(text, source)
    if not isinstance(data, dict):
        raise ConfigError(
            source, [(1, "", f"expected a mapping of keys, got {type(data).__name__}")]
        )
    if preprocess is not None:
        data = preprocess(data, lines, source)
    return validate_with_lines(cls, data, lines, source)
