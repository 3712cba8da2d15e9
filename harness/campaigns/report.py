"""Campaign plots (metric against a varied key, one line per group, error bars over seeds)
and a self-contained HTML report (plots embedded, so it opens anywhere without the service).

Assumptions and limitations: x values are plotted in first-seen order as categories when
they are not all numbers; the standard deviation over seeds needs ≥ 2 seeds (else 0).
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from harness.campaigns.schema import Campaign, PlotSpec
from harness.campaigns.store import RunView
from harness.campaigns.thresholds import Verdict

__all__ = ["default_plots", "write_plots", "write_report"]


def default_plots(campaign: Campaign) -> list[PlotSpec]:
    """The campaign's plots, or each metric against the first varied axis."""
    if campaign.plots:
        return list(campaign.plots)
    keys = campaign.varied_keys()
    x = "case" if campaign.vary.cases or not keys else keys[0]
    group = keys[0] if campaign.vary.cases and keys else (keys[1] if len(keys) > 1 else None)
    return [PlotSpec(metric=m, x=x, group=group) for m in campaign.metrics]


def _axis_value(run: RunView, key: str) -> Any:
    return run.label if key == "case" else run.overrides.get(key)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_plots(campaign: Campaign, runs: Sequence[RunView], out_dir: Path) -> dict[str, str]:
    """One PNG per plot spec; returns {plot name: path}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for spec in default_plots(campaign):
        series: dict[Any, dict[Any, list[float]]] = defaultdict(lambda: defaultdict(list))
        for r in runs:
            v = r.metrics.get(spec.metric)
            if r.status == "succeeded" and v is not None:
                g = _axis_value(r, spec.group) if spec.group else None
                series[json.dumps(g)][json.dumps(_axis_value(r, spec.x))].append(float(v))
        if not series:
            continue
        xs_all = list(dict.fromkeys(x for s in series.values() for x in s))
        numeric = all(isinstance(json.loads(x), int | float) for x in xs_all)
        fig, ax = plt.subplots(figsize=(6, 4))
        for g, pts in series.items():
            xs = [x for x in xs_all if x in pts]
            pos = [json.loads(x) if numeric else xs_all.index(x) for x in xs]
            mean = [float(np.mean(pts[x])) for x in xs]
            std = [float(np.std(pts[x], ddof=1)) if len(pts[x]) > 1 else 0.0 for x in xs]
            label = None if spec.group is None else f"{spec.group} = {json.loads(g)}"
            ax.errorbar(pos, mean, yerr=std, marker="o", capsize=3, label=label)
        if not numeric:
            ax.set_xticks(range(len(xs_all)), [str(json.loads(x)) for x in xs_all])
        ax.set_xlabel(spec.x)
        ax.set_ylabel(spec.metric)
        ax.set_title(f"{campaign.name}: {spec.metric}")
        ax.grid(alpha=0.3)
        if spec.group is not None:
            ax.legend()
        fig.tight_layout()
        name = _safe(f"{spec.metric}_vs_{spec.x}")
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written[name] = str(path)
    return written


def write_report(
    campaign: Campaign,
    campaign_id: str,
    status: str,
    runs: Sequence[RunView],
    verdict: Verdict,
    plots: dict[str, str],
    out_dir: Path,
) -> dict[str, str]:
    """report.html (plots embedded) and report.json; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    e = html.escape
    rows = "".join(
        f"<tr><td>{r.run_index}</td><td>{e(r.label)}</td><td>{e(json.dumps(r.overrides))}</td>"
        f"<td>{r.seed}</td><td>{e(r.status)}</td>"
        f"<td>{e(', '.join(f'{k}={v:.6g}' for k, v in r.metrics.items() if v is not None))}</td>"
        "</tr>"
        for r in runs
    )
    checks = "".join(
        f"<tr><td>{'PASS' if c.passed else 'FAIL'}</td><td>{e(c.reason)}</td></tr>"
        for c in verdict.checks
    )
    imgs = "".join(
        f'<figure><img alt="{e(n)}" src="data:image/png;base64,'
        f'{base64.b64encode(Path(p).read_bytes()).decode()}"><figcaption>{e(n)}</figcaption>'
        "</figure>"
        for n, p in plots.items()
    )
    doc = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{e(campaign.name)}</title>"
        "<style>body{font-family:sans-serif;margin:2em}td,th{border:1px solid #ccc;"
        "padding:2px 6px}table{border-collapse:collapse}</style></head><body>"
        f"<h1>Campaign {e(campaign.name)}</h1><p>id {e(campaign_id)} · status {e(status)} · "
        f"verdict <b>{'PASS' if verdict.passed else 'FAIL'}</b></p>"
        f"<p>{e(campaign.description)}</p><h2>Thresholds</h2><table>{checks}</table>"
        f"<h2>Plots</h2>{imgs}<h2>Runs</h2><table><tr><th>#</th><th>case</th>"
        f"<th>overrides</th><th>seed</th><th>status</th><th>metrics</th></tr>{rows}</table>"
        "</body></html>"
    )
    html_path = out_dir / "report.html"
    html_path.write_text(doc)
    json_path = out_dir / "report.json"
    json_path.write_text(
        json.dumps(
            {
                "campaign_id": campaign_id,
                "name": campaign.name,
                "status": status,
                "verdict": verdict.as_dict(),
                "runs": [
                    {
                        "run_index": r.run_index,
                        "label": r.label,
                        "overrides": r.overrides,
                        "seed": r.seed,
                        "status": r.status,
                        "metrics": r.metrics,
                    }
                    for r in runs
                ],
            },
            indent=1,
        )
    )
    return {"html": str(html_path), "json": str(json_path)}
