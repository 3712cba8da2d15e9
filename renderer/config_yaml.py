"""YAML → validated value types, with errors that name the file, the line and the key.

PyYAML's composer keeps every node's position; pydantic reports each error with the path
of keys that led to it. Joining the two gives messages like
``far.yaml:14: comet.nucleus.radius_km: Input should be greater than 0 (got -1.0)``.
The harness's scenario and campaign loaders use the same machinery.

Assumptions and limitations: one YAML document per file; anchors and aliases are resolved
by PyYAML (an error inside an alias is reported at the alias's line). Documents are bounded
(:class:`YamlLimits`: size, aliases, expanded size, depth, scalar length, integer digits) so
that a hostile file costs about what reading it costs.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import TypeAdapter, ValidationError

__all__ = [
    "DEFAULT_YAML_LIMITS",
    "ConfigError",
    "LineMap",
    "YamlLimits",
    "load_config",
    "load_yaml_with_lines",
    "validate_with_lines",
]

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


@dataclass(frozen=True, slots=True)
class YamlLimits:
    """Bounds on one YAML document, checked before anything is built from it.

    A few hundred bytes of nested aliases ("billion laughs") expand to gigabytes; a deeply
    nested document overflows the composer's stack; a huge integer costs quadratic time to
    convert. Every limit is checked on the parser's event stream (linear, nothing built) or
    on the composed node graph (aliases shared, counted once per use), so a refused document
    costs about as much as reading it.
    """

    max_bytes: int = 4_000_000  # [bytes] of UTF-8 text
    max_aliases: int = 100  # alias uses (*name) in the document
    max_nodes: int = 200_000  # nodes after expanding every alias (what the data will hold)
    max_depth: int = 64  # nested mappings/sequences
    max_scalar_chars: int = 100_000  # one scalar (string, number) [characters]
    max_int_digits: int = 100  # one integer [characters]


DEFAULT_YAML_LIMITS = YamlLimits()


class _LimitError(yaml.MarkedYAMLError):
    """A document over one of the :class:`YamlLimits` (reported like a syntax error)."""

    def __str__(self) -> str:  # no snippet of the text: the line number says where
        mark = self.problem_mark
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        return f"{self.problem}{where}"


def _check_events(text: str, limits: YamlLimits) -> None:
    """Depth, alias and scalar-size limits on the event stream (no node is built)."""
    depth = aliases = nodes = 0
    for ev in yaml.parse(text, Loader=_BoundedLoader):
        if isinstance(ev, yaml.NodeEvent) and not isinstance(ev, yaml.AliasEvent):
            nodes += 1  # the written values alone already over the expanded-size bound
            if nodes > limits.max_nodes:
                msg = f"more than {limits.max_nodes} values"
                raise _LimitError(problem=msg, problem_mark=ev.start_mark)
        if isinstance(ev, yaml.CollectionStartEvent):
            depth += 1
            if depth > limits.max_depth:
                msg = f"nesting deeper than {limits.max_depth} levels"
                raise _LimitError(problem=msg, problem_mark=ev.start_mark)
        elif isinstance(ev, yaml.CollectionEndEvent):
            depth -= 1
        elif isinstance(ev, yaml.AliasEvent):
            aliases += 1
            if aliases > limits.max_aliases:
                msg = f"more than {limits.max_aliases} aliases"
                raise _LimitError(problem=msg, problem_mark=ev.start_mark)
        elif isinstance(ev, yaml.ScalarEvent) and len(ev.value) > limits.max_scalar_chars:
            msg = f"a scalar of {len(ev.value)} characters (limit {limits.max_scalar_chars})"
            raise _LimitError(problem=msg, problem_mark=ev.start_mark)


def _check_expanded(root: yaml.Node, limits: YamlLimits) -> None:
    """The node count with every alias expanded, memoised on the shared nodes (linear)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:  # iterative post-order: depth is bounded, but keep the C stack out of it
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = 1
            continue
        kids = (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
        )
        if children_done:
            sizes[id(node)] = 1 + sum(sizes[id(k)] for k in kids)
            if sizes[id(node)] > limits.max_nodes:
                msg = f"more than {limits.max_nodes} values once aliases are expanded"
                raise _LimitError(problem=msg, problem_mark=node.start_mark)
        else:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in sizes)


class _BoundedLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """The safe loader (libyaml when present) with a cap on integer digits."""

    max_int_digits = DEFAULT_YAML_LIMITS.max_int_digits

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        if len(node.value) > self.max_int_digits:
            msg = f"an integer of {len(node.value)} characters (limit {self.max_int_digits})"
            raise _LimitError(problem=msg, problem_mark=node.start_mark)
        return super().construct_yaml_int(node)


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def load_yaml_with_lines(
    text: str, source: str = "<string>", limits: YamlLimits = DEFAULT_YAML_LIMITS
) -> tuple[Any, LineMap]:
    """Parse YAML text into plain Python data plus the line of every key, within ``limits``.

    The text is composed once; the data is constructed from that node graph (the same graph
    the line map is read from)."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > limits.max_bytes:
        raise ConfigError(source, [(None, "", f"{size} bytes exceed the limit {limits.max_bytes}")])
    loader: Any = None
    try:
        _check_events(text, limits)
        loader = _BoundedLoader(text)
        loader.max_int_digits = limits.max_int_digits
        node = loader.get_single_node()
        if node is not None:
            _check_expanded(node, limits)
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(source, [(line, "", f"not valid YAML: {err}")]) from err
    finally:
        if loader is not None:
            loader.dispose()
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
