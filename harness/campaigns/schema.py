"""Campaign files: a base scenario, what varies, mode, metrics, plots and pass/fail thresholds.

```yaml
name: activity-sweep
scenario: scenarios/flyby_navcam.yaml # relative to this file
mode: sil                             # or hil, with bench: <name>
vary:
  cases:                              # named override sets (D0, D50, ..., J10)
    - {label: D0, overrides: {comet.activity: 0.0}}
  grid: {comet.jets.strength: [0, 10]}          # cartesian product, in file order
  zip: {dust.kicks[0].t_s: [1, 2], dust.kicks[0].dL_Nms: [0.1, 0.3]}  # varied together
monte_carlo: {seeds: 5, base_seed: 0}
metrics: [cob_error_rms_urad]
thresholds:
  - {metric: cob_error_rms_urad, stat: max, le: 50.0}
baseline: {path: baselines/nightly.json, rel_tol: 0.1}
```

Validated with pydantic; errors are :class:`renderer.config_yaml.ConfigError` naming file,
line and dotted key. Cross-field rules (equal zip lengths, a bench for HIL, thresholds on
declared metrics) are checked after the field types, with the line of the offending key.

Assumptions and limitations: the scenario file's own schema belongs to the orchestrator; here
it is only a path (its existence is checked by :func:`check_scenario_exists`, not on load,
so a campaign can be validated before its scenario is written).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, model_validator

from harness.campaigns.overrides import DOTTED_KEY_PATTERN
from harness.campaigns.runner import DEFAULT_RUNNER
from renderer.config_yaml import (
    DEFAULT_YAML_LIMITS,
    ConfigError,
    LineMap,
    YamlLimits,
    load_yaml_with_lines,
    validate_with_lines,
)

__all__ = [
    "Baseline",
    "Campaign",
    "Case",
    "ExecutorOptions",
    "MonteCarlo",
    "PlotSpec",
    "Threshold",
    "Vary",
    "campaign_from_data",
    "check_scenario_exists",
    "count_text",
    "load_campaign",
    "parse_campaign_text",
]

DottedKey = Annotated[str, StringConstraints(pattern=DOTTED_KEY_PATTERN, max_length=200)]
Label = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_.+-]{1,64}$")]
ImportString = Annotated[
    str, StringConstraints(pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$", max_length=200)
]
Scalar = bool | int | float | str | None
OverrideValue = Scalar | list[Any] | dict[str, Any]

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class Case(BaseModel):
    """A named set of overrides (one of the seed paper's cases, e.g. D100 or J10)."""

    model_config = _FROZEN
    label: Label
    overrides: dict[DottedKey, OverrideValue] = Field(default_factory=dict)


class Vary(BaseModel):
    """What varies: cases × grid (cartesian, file order) × zip (lists advanced together)."""

    model_config = _FROZEN
    cases: list[Case] = Field(default_factory=list, max_length=10_000)
    grid: dict[DottedKey, list[OverrideValue]] = Field(default_factory=dict)
    zip: dict[DottedKey, list[OverrideValue]] = Field(default_factory=dict)


class MonteCarlo(BaseModel):
    """``seeds`` runs per parameter point, seeded ``base_seed + k`` (common random numbers:
    every parameter point sees the same seeds, so differences between points are the
    parameters', not the noise's)."""

    model_config = _FROZEN
    seeds: int = Field(default=1, ge=1, le=100_000)
    base_seed: int = Field(default=0, ge=0, lt=2**63)


class ExecutorOptions(BaseModel):
    """How to run: local worker processes or Ray, retries for crashed runs, GPUs per run.

    Through the service, ``name`` picks one of the server's configured executors (its kind
    and Ray address are the server's); ``address`` is for the command line only."""

    model_config = _FROZEN
    name: Label | None = None  # a configured executor of the service
    kind: Literal["local", "ray"] = "local"
    workers: int = Field(default=2, ge=1, le=256)  # local worker processes
    max_retries: int = Field(default=2, ge=0, le=10)  # re-runs of a run whose process died
    run_timeout_s: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    num_gpus: float = Field(default=0.0, ge=0, le=64, allow_inf_nan=False)  # per run, Ray only
    address: Annotated[str, StringConstraints(max_length=300)] | None = None  # CLI only


class Threshold(BaseModel):
    """A pass/fail rule on one metric aggregated over runs: ``stat(metric) <= le``/``>= ge``."""

    model_config = _FROZEN
    metric: Annotated[str, StringConstraints(pattern=r"^\w{1,100}$")]
    stat: Literal["max", "min", "mean", "median", "p95"] = "max"
    le: float | None = Field(default=None, allow_inf_nan=False)
    ge: float | None = Field(default=None, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_bound(self) -> Threshold:
        if (self.le is None) == (self.ge is None):
            raise ValueError(f"give exactly one of le or ge for metric {self.metric!r}")
        return self


class Baseline(BaseModel):
    """A stored baseline (JSON of threshold stats) that a run must not regress from."""

    model_config = _FROZEN
    path: Annotated[str, StringConstraints(min_length=1, max_length=1000)]
    rel_tol: float = Field(default=0.1, ge=0, allow_inf_nan=False)
    abs_tol: float = Field(default=0.0, ge=0, allow_inf_nan=False)


class PlotSpec(BaseModel):
    """A plot of ``metric`` against the varied key ``x`` (or the case label), one line per
    value of ``group`` (another varied key), error bars over seeds."""

    model_config = _FROZEN
    metric: Annotated[str, StringConstraints(pattern=r"^\w{1,100}$")]
    x: Annotated[str, StringConstraints(max_length=200)] = "case"
    group: Annotated[str, StringConstraints(max_length=200)] | None = None


class Campaign(BaseModel):
    """A campaign file, validated."""

    model_config = _FROZEN
    name: Label
    description: str = Field(default="", max_length=10_000)
    scenario: Annotated[str, StringConstraints(min_length=1, max_length=1000)]
    mode: Literal["sil", "hil"] = "sil"
    bench: Label | None = None
    runner: ImportString = DEFAULT_RUNNER
    executor: ExecutorOptions = ExecutorOptions()
    vary: Vary = Vary()
    monte_carlo: MonteCarlo = MonteCarlo()
    metrics: list[Annotated[str, StringConstraints(pattern=r"^\w{1,100}$")]] = Field(
        default_factory=list, max_length=1000
    )
    plots: list[PlotSpec] = Field(default_factory=list, max_length=100)
    thresholds: list[Threshold] = Field(default_factory=list, max_length=1000)
    baseline: Baseline | None = None

    def n_runs(self) -> int:
        n_zip = len(next(iter(self.vary.zip.values()))) if self.vary.zip else 1
        n = max(len(self.vary.cases), 1) * n_zip * self.monte_carlo.seeds
        for values in self.vary.grid.values():
            n *= len(values)
        return n

    def varied_keys(self) -> list[str]:
        return [*self.vary.grid, *self.vary.zip]


MAX_RUNS = 100_000


def count_text(n: int) -> str:
    """``n`` for a message: a grid of thousands of keys multiplies to more digits than
    ``str(int)`` converts (CPython's 4300-digit limit), so large counts are bounded."""
    return str(n) if n < 10**15 else "more than 10^15"


def _semantic_problems(c: Campaign, lines: LineMap) -> list[tuple[int | None, str, str]]:
    problems: list[tuple[int | None, str, str]] = []
    if c.mode == "hil" and c.bench is None:
        problems.append((lines.line_of(("mode",)), "bench", "a HIL campaign needs a bench name"))
    if c.mode == "sil" and c.bench is not None:
        problems.append(
            (lines.line_of(("bench",)), "bench", f"a SIL campaign takes no bench, got {c.bench!r}")
        )
    lengths = {k: len(v) for k, v in c.vary.zip.items()}
    if len(set(lengths.values())) > 1:
        first = next(iter(lengths))
        for k, n in lengths.items():
            if n != lengths[first]:
                problems.append(
                    (
                        lines.line_of(("vary", "zip", k)),
                        f"vary.zip.{k}",
                        f"zipped lists must have equal lengths: {first} has {lengths[first]} "
                        f"values, this one {n}",
                    )
                )
    for k, v in [*c.vary.grid.items(), *c.vary.zip.items()]:
        if not v:
            section = "grid" if k in c.vary.grid else "zip"
            problems.append(
                (lines.line_of(("vary", section, k)), f"vary.{section}.{k}", "expected ≥ 1 value")
            )
    both = set(c.vary.grid) & set(c.vary.zip)
    for k in sorted(both):
        problems.append(
            (lines.line_of(("vary", "zip", k)), f"vary.zip.{k}", "key is also in vary.grid")
        )
    labels = [case.label for case in c.vary.cases]
    for i, case in enumerate(c.vary.cases):
        if labels.index(case.label) != i:
            problems.append(
                (
                    lines.line_of(("vary", "cases", i)),
                    f"vary.cases[{i}].label",
                    f"duplicate case label {case.label!r}",
                )
            )
    declared = set(c.metrics)
    for i, t in enumerate(c.thresholds):
        if declared and t.metric not in declared:
            problems.append(
                (
                    lines.line_of(("thresholds", i, "metric")),
                    f"thresholds[{i}].metric",
                    f"{t.metric!r} is not among the campaign's metrics {sorted(declared)}",
                )
            )
    axes = {"case", *c.varied_keys()}
    for i, p in enumerate(c.plots):
        for attr in ("x", "group"):
            value = getattr(p, attr)
            if value is not None and value not in axes:
                problems.append(
                    (
                        lines.line_of(("plots", i, attr)),
                        f"plots[{i}].{attr}",
                        f"expected 'case' or a varied key {sorted(axes - {'case'})}, got {value!r}",
                    )
                )
    if not problems and c.n_runs() > MAX_RUNS:
        problems.append(
            (lines.line_of(("vary",)), "vary", f"{count_text(c.n_runs())} runs exceed the "
             f"limit {MAX_RUNS}")
        )
    return problems


def campaign_from_data(data: Any, lines: LineMap | None = None, source: str = "<json>") -> Campaign:
    """Validate parsed data (a mapping) as a campaign; errors name lines where known."""
    lines = lines if lines is not None else LineMap({})
    if not isinstance(data, dict):
        raise ConfigError(
            source, [(1, "", f"expected a mapping of keys, got {type(data).__name__}")]
        )
    campaign = validate_with_lines(Campaign, data, lines, source)
    problems = _semantic_problems(campaign, lines)
    if problems:
        raise ConfigError(source, problems)
    return campaign


def parse_campaign_text(
    text: str, source: str = "<string>", limits: YamlLimits = DEFAULT_YAML_LIMITS
) -> Campaign:
    """Parse and validate a campaign from YAML (or JSON, a subset of YAML) text."""
    data, lines = load_yaml_with_lines(text, source, limits)
    return campaign_from_data(data, lines, source)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(str(p), [(None, "", f"cannot read the file: {err.strerror}")]) from err
    return parse_campaign_text(text, str(p))


def check_scenario_exists(campaign: Campaign, base_dir: str | Path, source: str) -> Path:
    """The campaign's scenario resolved against ``base_dir``; a ConfigError if it is missing."""
    path = (Path(base_dir) / campaign.scenario).resolve()
    if not path.is_file():  # the path as given: the resolved one would tell what exists where
        raise ConfigError(
            source,
            [(None, "scenario", f"expected an existing scenario file, got {campaign.scenario!r}")],
        )
    return path
