"""What the service checks before it accepts a campaign: file confinement and resource limits.

Every path a client can name — the campaign's ``scenario`` and ``baseline.path``, every
path-like key of the scenario file, of the scene files it names and of every override
value — must resolve (symlinks followed) inside the server's roots (``campaigns_dir``,
``data_dir``, ``allowed_paths``). A path-like key is ``scene``, ``file``, ``path``,
``mesh`` (unless a shipped mesh name), or a key ending in ``_file``, ``_path``, ``_dir``
(and their plurals); ``source_dir`` is set by the loader and never taken from a client.
Image sizes (``size_px``, ``width_px``, ``height_px``) anywhere in those files are bounded,
as are workers, run time, runs per campaign and the executor (one the server configured).

Errors name the file as the client wrote it, the line and the key — never an absolute
path the server resolved (which would tell a client what exists where) and never any of a
file's content.

Assumptions and limitations: path-like keys are found by name, so a new scenario key that
holds a path must follow the naming rule to be checked; scene files are read one level
deep (the files they name are data, checked for confinement but not opened).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from harness.campaigns.overrides import OverrideError, parse_dotted_key
from harness.campaigns.schema import Campaign, count_text
from harness.service.settings import Settings
from renderer.config_yaml import ConfigError, LineMap, load_yaml_with_lines
from renderer.nucleus import SHIPPED_MESHES


def excerpt(text: str, limit: int = 200) -> str:
    """At most ``limit`` characters of ``text`` (an error never echoes a whole input)."""
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text)} characters)"

__all__ = ["admit", "excerpt", "is_path_key"]

Problem = tuple[int | None, str, str]
_PATH_KEYS = frozenset({"scene", "file", "path", "files", "paths", "mesh", "source_dir"})
_PATH_SUFFIXES = ("_file", "_path", "_dir", "_files", "_paths", "_dirs")
_SIZE_KEYS = frozenset({"size_px", "width_px", "height_px"})
_MAX_SCENES = 50  # distinct scene files one campaign may name (each is read and checked)


def is_path_key(key: object) -> bool:
    return isinstance(key, str) and (key in _PATH_KEYS or key.endswith(_PATH_SUFFIXES))


def _inside(path: Path, roots: tuple[Path, ...]) -> bool:
    return any(path == r or path.is_relative_to(r) for r in roots)


def _confine(value: str, base: Path, roots: tuple[Path, ...]) -> Path | str:
    """The resolved path, or why it is refused (no resolved path in the reason)."""
    if "\x00" in value or len(value) > 1000:
        return "expected a file path (≤ 1000 characters, no NUL)"
    p = Path(value)
    try:
        resolved = (p if p.is_absolute() else base / p).resolve()  # follows every symlink
    except (OSError, RuntimeError):  # a name too long, a symlink loop
        return f"{excerpt(value, 100)!r} is not a usable path"
    if not _inside(resolved, roots):
        return (
            f"{excerpt(value, 100)!r} resolves outside the server's file roots "
            "(campaigns_dir, data_dir, allowed_paths)"
        )
    return resolved


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except OSError:  # e.g. a component over NAME_MAX
        return False


def _walk(data: Any, prefix: str = "") -> Iterator[tuple[tuple[Any, ...], str, str, Any]]:
    """(key path, dotted key, last key, value) of every mapping entry, iteratively."""
    stack: list[tuple[Any, tuple[Any, ...], str]] = [(data, (), prefix)]
    while stack:
        node, path, dotted = stack.pop()
        if isinstance(node, dict):
            for k, v in node.items():
                key = f"{dotted}.{k}" if dotted else str(k)
                yield (*path, k), key, str(k), v
                stack.append((v, (*path, k), key))
        elif isinstance(node, list):
            stack.extend((v, (*path, i), f"{dotted}[{i}]") for i, v in enumerate(node))


def _path_values(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return [v for v in value if isinstance(v, str)]
    return []


class _Checker:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.roots = settings.roots()
        self.problems: list[Problem] = []

    def entry(
        self, line: int | None, where: str, key: str, last: str, value: Any, base: Path
    ) -> list[Path]:
        """Check one mapping entry; returns the confined paths it named."""
        found: list[Path] = []
        if last == "source_dir":
            self.problems.append((line, where, f"{key}: set by the server, not by a campaign"))
        elif last == "mesh" and isinstance(value, str) and value in SHIPPED_MESHES:
            pass
        elif is_path_key(last):
            for v in _path_values(value):
                r = _confine(v, base, self.roots)
                if isinstance(r, str):
                    self.problems.append((line, where, f"{key}: {r}"))
                else:
                    found.append(r)
        elif last in _SIZE_KEYS and isinstance(value, int) and not isinstance(value, bool):
            if value > self.settings.max_size_px:
                self.problems.append(
                    (
                        line,
                        where,
                        f"{key}: {value} px exceeds the service's limit max_size_px = "
                        f"{self.settings.max_size_px}",
                    )
                )
        return found

    def file(self, path: Path, shown: str, where: str) -> tuple[Any, LineMap]:
        """Read and parse a confined YAML file within the service's bounds (None: refused)."""
        try:
            size = path.stat().st_size
            if size > self.settings.max_body_bytes:
                self.problems.append((None, where, f"{shown}: {size} bytes over the limit"))
                return None, LineMap({})
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            self.problems.append((None, where, f"{shown}: cannot be read as a UTF-8 text file"))
            return None, LineMap({})
        try:
            data, lines = load_yaml_with_lines(text, shown, self.settings.yaml_limits())
        except ConfigError as err:  # name the line, drop the message (it may quote the file)
            line = next((ln for ln, _, _ in err.problems if ln is not None), None)
            self.problems.append((None, where, f"{shown}:{line or '?'}: not a valid YAML file"))
            return None, LineMap({})
        return data, lines

    def tree(self, data: Any, lines: LineMap, shown: str, where: str, base: Path) -> list[Path]:
        """Check every entry of a parsed file; returns the scene files it names."""
        found: list[Path] = []
        for path, key, last, value in _walk(data):
            line = lines.line_of(path)
            f = self.entry(None, where, f"{shown}:{line or '?'}: {key}", last, value, base)
            if last == "scene":
                found.extend(f)
        return found


def _overrides(c: Campaign, lines: LineMap) -> Iterator[tuple[int | None, str, str, Any]]:
    """(line, campaign key, dotted override key, value) of every override a run may get."""
    for i, case in enumerate(c.vary.cases):
        for k, v in case.overrides.items():
            yield lines.line_of(("vary", "cases", i, "overrides", k)), f"vary.cases[{i}]", k, v
    for section, table in (("grid", c.vary.grid), ("zip", c.vary.zip)):
        for k, values in table.items():
            for j, v in enumerate(values):
                yield lines.line_of(("vary", section, k, j)), f"vary.{section}.{k}", k, v


def _executor(c: Campaign, settings: Settings, lines: LineMap, problems: list[Problem]) -> Campaign:
    ex = c.executor
    line = lines.line_of(("executor",))
    if ex.address is not None:
        problems.append(
            (
                lines.line_of(("executor", "address")),
                "executor.address",
                "the Ray address is a server setting; pick one of the configured executors "
                f"{sorted(settings.executors)} with executor.name",
            )
        )
    name = ex.name
    if name is None:
        default = settings.executors[settings.default_executor]
        if default.kind == ex.kind:
            name = settings.default_executor
        else:
            name = next((n for n, e in settings.executors.items() if e.kind == ex.kind), None)
            if name is None:
                problems.append(
                    (line, "executor.kind", f"no {ex.kind!r} executor is configured on this "
                     f"service (configured: {sorted(settings.executors)})")
                )
                return c
    conf = settings.executors.get(name)
    if conf is None:
        problems.append(
            (line, "executor.name", f"expected one of the configured executors "
             f"{sorted(settings.executors)}, got {name!r}")
        )
        return c
    if conf.kind == "local" and ex.workers > conf.max_workers:
        problems.append(
            (lines.line_of(("executor", "workers")), "executor.workers",
             f"{ex.workers} workers exceed executor {name!r}'s max_workers = {conf.max_workers}")
        )
    timeout = ex.run_timeout_s if ex.run_timeout_s is not None else settings.default_run_timeout_s
    if timeout > settings.max_run_timeout_s:
        problems.append(
            (lines.line_of(("executor", "run_timeout_s")), "executor.run_timeout_s",
             f"{timeout} s exceeds the service's max_run_timeout_s = "
             f"{settings.max_run_timeout_s}")
        )
    resolved = ex.model_copy(update={"name": name, "kind": conf.kind, "run_timeout_s": timeout})
    return c.model_copy(update={"executor": resolved})


def admit(campaign: Campaign, lines: LineMap, settings: Settings, source: str) -> Campaign:
    """The campaign as the service will run it (executor resolved, run time-out set), or a
    :class:`ConfigError` listing every refused key. Reads the scenario and scene files."""
    c = campaign
    problems: list[Problem] = []
    if c.mode == "hil" and c.bench is not None and c.bench not in settings.benches:
        problems.append(
            (lines.line_of(("bench",)), "bench",
             f"expected one of the configured benches {sorted(settings.benches)}, got {c.bench!r}")
        )
    n = c.n_runs()
    if n > settings.max_runs_per_campaign:
        problems.append(
            (lines.line_of(("vary",)), "vary",
             f"{count_text(n)} runs exceed the service's max_runs_per_campaign = "
             f"{settings.max_runs_per_campaign}")
        )
    c = _executor(c, settings, lines, problems)
    check = _Checker(settings)
    base = settings.campaigns_dir.resolve()
    if c.baseline is not None:
        r = _confine(c.baseline.path, base, check.roots)
        if isinstance(r, str):
            problems.append((lines.line_of(("baseline", "path")), "baseline.path", r))
    scenario = _confine(c.scenario, base, check.roots)
    if isinstance(scenario, str):
        problems.append((lines.line_of(("scenario",)), "scenario", scenario))
    elif not _is_file(scenario):
        problems.append(
            (lines.line_of(("scenario",)), "scenario",
             f"expected an existing scenario file, got {excerpt(c.scenario, 100)!r}")
        )
    if problems:  # nothing is opened before the campaign's own paths are known to be inside
        raise ConfigError(source, problems)
    assert isinstance(scenario, Path)
    data, scenario_lines = check.file(scenario, c.scenario, "scenario")
    scenes = set(check.tree(data, scenario_lines, c.scenario, "scenario", scenario.parent))
    for line, where, key, value in _overrides(c, lines):
        try:
            parts = parse_dotted_key(key)
        except OverrideError:
            continue  # the schema already refused it
        last = next((p for p in reversed(parts) if isinstance(p, str)), "")
        if "source_dir" in parts:
            last = "source_dir"
        found = check.entry(line, where, key, last, value, scenario.parent)
        if last == "scene":
            scenes.update(found)
        for _, sub, sub_last, sub_value in _walk(value, key):  # a mapping given as a value
            found = check.entry(line, where, sub, sub_last, sub_value, scenario.parent)
            if sub_last == "scene":
                scenes.update(found)
    if len(scenes) > _MAX_SCENES:
        problems.append((None, "vary", f"{len(scenes)} scene files (limit {_MAX_SCENES})"))
    else:
        for scene in sorted(scenes):
            shown = scene.name
            if not _is_file(scene):
                check.problems.append((None, "scenario", f"scene {shown!r} does not exist"))
                continue
            scene_data, scene_lines = check.file(scene, shown, "scenario")
            check.tree(scene_data, scene_lines, shown, "scenario", scene.parent)
    problems.extend(check.problems)
    if problems:
        raise ConfigError(source, problems)
    return c
