"""Server-rendered HTML fragments of the results pages: a campaign (metrics table, runs with
their figures, timelines), a comparison, a nightly history. The page shell
(``static/view.html``) fetches a fragment with the bearer token and places it; images that
need the token are marked ``data-src`` and fetched by the same small script.

Every value from the store or a run is escaped (``html.escape``); nothing here reads a path
from a request.

Assumptions and limitations: the run cards show the first ``MAX_CARDS`` runs and the
timelines the first ``MAX_TIMELINE_RUNS`` (a campaign of thousands of runs is read through
its table and report).
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Sequence
from datetime import datetime
from typing import Any
from urllib.parse import quote

from harness.campaigns.compare import case_overrides, group_runs, metric_stats, unit_of
from harness.campaigns.history import HistoryEntry
from harness.campaigns.result_plots import TimelineMark
from harness.campaigns.schema import Campaign, Threshold
from harness.campaigns.store import CampaignView, EventView, RunView

__all__ = [
    "campaign_fragment",
    "compare_fragment",
    "history_fragment",
    "progress_text",
]

MAX_CARDS = 48
MAX_TIMELINE_RUNS = 60
THUMBS = (("fig_errors", "errors"), ("fig_psd", "PSD"), ("fig_shutter", "shutter"),
          ("fig_pointing", "pointing"))
e = html.escape


def _num(v: float | None, digits: int = 4) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:.{digits}g}"


def _signed(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:+.4g}"


def _png_img(png: bytes, alt: str, cls: str = "plot") -> str:
    data = base64.b64encode(png).decode()
    return f'<img class="{cls}" alt="{e(alt)}" src="data:image/png;base64,{data}">'


def progress_text(view: CampaignView) -> str:
    """'4 of 6 runs done (4 succeeded), 2 cancelled' — cancelled runs are not 'done'."""
    c = view.counts
    done = c.get("succeeded", 0) + c.get("failed", 0)
    parts = [f"{c[s]} {s}" for s in ("succeeded", "failed") if c.get(s)]
    text = f"{done} of {view.n_runs} runs done" + (f" ({', '.join(parts)})" if parts else "")
    rest = [f"{c[s]} {s}" for s in ("cancelled", "running", "interrupted", "pending")
            if c.get(s)]
    return text + (", " + ", ".join(rest) if rest else "")


def _verdict(passed: bool | None) -> str:
    if passed is None:
        return '<span class="verdict none">no verdict</span>'
    word = "PASS" if passed else "FAIL"
    return f'<span class="verdict {word.lower()}">{word}</span>'


def _bound_text(t: Threshold) -> str:
    return f"{t.stat} {'≤' if t.le is not None else '≥'} {_num(t.le if t.le is not None else t.ge)}"


def _cell_passes(v: float, ts: Sequence[Threshold]) -> bool:
    """One run's value against every bound on its metric. For max/min thresholds this is the
    verdict's own rule; for mean/median/p95 it shows which runs pull the statistic (the
    verdict itself is in the thresholds table)."""
    return all((v <= t.le) if t.le is not None else (v >= t.ge) for t in ts)  # type: ignore[operator]


def _metric_header(m: str, ts: Sequence[Threshold]) -> str:
    unit = unit_of(m)
    bounds = "".join(f'<span class="bound">{e(_bound_text(t))}</span>' for t in ts)
    return (f'<th class="sortable metric" data-metric="{e(m)}" title="click to sort">{e(m)}'
            f'<span class="unit">[{e(unit) if unit else "–"}]</span>{bounds}</th>')


def _metrics_table(view: CampaignView, campaign: Campaign, runs: Sequence[RunView]) -> str:
    metrics = list(campaign.metrics) or sorted({k for r in runs for k in r.metrics})
    by_metric = {m: [t for t in campaign.thresholds if t.metric == m] for m in metrics}
    head = ('<th class="sortable" data-kind="num">#</th><th>seed</th>'
            '<th class="sortable" data-kind="text">status</th>'
            + "".join(_metric_header(m, by_metric[m]) for m in metrics))
    bodies = []
    ncol = 3 + len(metrics)
    for key, group in group_runs(runs, case_overrides(view.spec)).items():
        rows = []
        for r in group:
            cells = []
            for m in metrics:
                v = r.metrics.get(m)
                cls = ""
                if v is not None and by_metric[m] and r.status == "succeeded":
                    cls = "pass" if _cell_passes(v, by_metric[m]) else "fail"
                sort = "" if v is None else f' data-v="{v!r}"'
                cells.append(f'<td class="num {cls}"{sort}>{_num(v)}</td>')
            rows.append(
                f'<tr class="run" data-run="{r.run_index}"><td data-v="{r.run_index}">'
                f'{r.run_index}</td><td>{r.seed}</td>'
                f'<td class="status-{e(r.status)}" data-v="{e(r.status)}">{e(r.status)}</td>'
                + "".join(cells) + "</tr>"
            )
        summary = []
        for m in metrics:
            s = metric_stats(group, m)
            spread = f" ± {_num(s.std, 2)}" if s.std is not None else ""
            summary.append(f'<td class="num">{_num(s.mean)}{spread}</td>')
        bodies.append(
            f'<tbody class="group" data-group="{e(key)}"><tr class="group-head">'
            f'<th colspan="{ncol}">{e(key)} <span class="count">{len(group)} runs</span>'
            f'</th></tr>{"".join(rows)}<tr class="group-summary"><td colspan="3">mean ± σ '
            f'over seeds</td>{"".join(summary)}</tr></tbody>'
        )
    return (f'<table id="metrics-table" class="metrics"><thead><tr>{head}</tr></thead>'
            f'{"".join(bodies)}</table>')


def _checks_table(view: CampaignView) -> str:
    checks = (view.verdict or {}).get("checks", [])
    if not checks:
        return '<p class="hint">This campaign has no thresholds.</p>'
    rows = "".join(
        f'<tr class="{"pass" if c["passed"] else "fail"}"><td>{e(c["metric"])}</td>'
        f'<td>{e(c["stat"])}</td><td class="num">{_num(c.get("value"))}</td>'
        f'<td>{"≤" if c["direction"] == "le" else "≥"} {_num(c["bound"])}</td>'
        f'<td class="num">{_num(c.get("baseline"))}</td><td>{"PASS" if c["passed"] else "FAIL"}'
        f'</td><td class="reason">{e(c["reason"])}</td></tr>'
        for c in checks
    )
    return ('<table id="checks" class="checks"><thead><tr><th>metric</th><th>stat</th>'
            '<th>value</th><th>bound</th><th>baseline</th><th>verdict</th><th>why</th></tr>'
            f'</thead><tbody>{rows}</tbody></table>')


def _run_cards(view: CampaignView, runs: Sequence[RunView]) -> str:
    cards = []
    for r in runs[:MAX_CARDS]:
        base = f"/campaigns/{view.id}/runs/{r.run_index}/artifacts/"
        thumbs = "".join(
            f'<img class="thumb" alt="{e(title)}" title="{e(title)}" '
            f'data-src="{base}{quote(name)}">'
            for name, title in THUMBS if name in r.artifacts
        )
        report = ""
        if "report" in r.artifacts:
            report = (f'<a href="#" class="open" data-open="/pages/campaigns/{view.id}/runs/'
                      f'{r.run_index}/report">report</a>')
        cards.append(
            f'<figure class="run-card" data-run="{r.run_index}"><figcaption>#{r.run_index} '
            f'{e(r.label)} · seed {r.seed} · <span class="status-{e(r.status)}">'
            f'{e(r.status)}</span> {report}</figcaption>{thumbs}'
            + (f'<p class="error">{e(r.error[:300])}</p>' if r.error else "")
            + "</figure>"
        )
    more = (f'<p class="hint">{len(runs) - MAX_CARDS} more runs: see the table and the '
            "campaign report.</p>" if len(runs) > MAX_CARDS else "")
    if not any(name in r.artifacts for r in runs for name, _ in THUMBS):
        more += '<p class="hint">These runs wrote no report figures.</p>'
    return f'<div id="run-cards">{"".join(cards)}</div>{more}'


def _event_text(ev: EventView) -> tuple[str, str]:
    """(css class, sentence) of a campaign event."""
    d = ev.data
    if ev.kind == "run":
        status = str(d.get("status"))
        cls = "failure" if status == "failed" else ("done" if status == "succeeded" else "")
        err = f": {d['error']}" if d.get("error") else ""
        return cls, f"run {d.get('run_index')} {status}{err}"
    if ev.kind == "status":
        status = str(d.get("status"))
        extra = ""
        if "passed" in d and d["passed"] is not None:
            extra = " · verdict " + ("PASS" if d["passed"] else "FAIL")
        if d.get("error"):
            extra += f" · {d['error']}"
        cls = {"failed": "failure", "cancelled": "failure", "completed": "done"}.get(status, "")
        if d.get("passed") is False:
            cls = "failure"
        return cls, f"campaign {status}{extra}"
    if ev.kind == "cancel":
        return "failure", "cancel requested"
    if ev.kind == "interrupted":
        return "failure", f"{d.get('runs')} runs interrupted (service stopped); resumed later"
    if ev.kind == "runs":
        return ("failure" if d.get("status") != "succeeded" else ""), (
            f"{d.get('runs')} runs set {d.get('status')}")
    return "", f"{ev.kind}: {json.dumps(d)[:200]}"


def _seconds(t: datetime | None, t0: datetime) -> float | None:
    return None if t is None else (t - t0).total_seconds()


def _campaign_timeline(view: CampaignView, runs: Sequence[RunView],
                       events: Sequence[EventView]) -> str:
    t0 = view.created_at
    ends = [_seconds(x, t0) for x in (view.finished_at, *[r.finished_at for r in runs],
                                      *[ev.created_at for ev in events])]
    span = max([x for x in ends if x is not None] + [1e-3])
    shown = list(runs[:MAX_TIMELINE_RUNS])
    width, left, row_h = 900, 60, 12
    height = 30 + row_h * len(shown) + 20

    def x(t: float) -> float:
        return left + (width - left - 10) * max(t, 0.0) / span

    parts = [f'<svg id="campaign-timeline" class="timeline" viewBox="0 0 {width} {height}" '
             f'width="{width}" height="{height}" role="img" aria-label="campaign timeline">']
    for ev in events:
        cls, text = _event_text(ev)
        tx = x(_seconds(ev.created_at, t0) or 0.0)
        shape = "marker failure" if cls == "failure" else "marker"
        parts.append(f'<line class="{shape}" x1="{tx:.1f}" x2="{tx:.1f}" y1="8" '
                     f'y2="{height - 18}"><title>{e(text)}</title></line>')
    for i, r in enumerate(shown):
        y = 24 + row_h * i
        parts.append(f'<text x="{left - 6}" y="{y + 9}" class="label">#{r.run_index}</text>')
        a, b = _seconds(r.started_at, t0), _seconds(r.finished_at, t0)
        if a is not None:
            b = b if b is not None else span
            parts.append(f'<rect class="bar status-{e(r.status)}" x="{x(a):.1f}" y="{y}" '
                         f'width="{max(x(b) - x(a), 2):.1f}" height="{row_h - 3}"><title>run '
                         f'{r.run_index} {e(r.status)}</title></rect>')
    parts.append(f'<text x="{left}" y="{height - 4}" class="label">0 s</text>'
                 f'<text x="{width - 10}" y="{height - 4}" class="label end">{span:.1f} s since '
                 "submission</text></svg>")
    items = []
    for ev in events:
        cls, text = _event_text(ev)
        offs = _seconds(ev.created_at, t0) or 0.0
        items.append(f'<li class="event {cls}" data-kind="{e(ev.kind)}"><span class="t">'
                     f'+{offs:.1f} s</span> {e(text)}</li>')
    return "".join(parts) + f'<ol id="event-list" class="events">{"".join(items)}</ol>'


def _flyby_timeline(marks: dict[int, list[TimelineMark]], runs: Sequence[RunView],
                    span: tuple[float, float] | None) -> str:
    shown = [r for r in runs[:MAX_TIMELINE_RUNS] if marks.get(r.run_index)]
    if not shown:
        return ('<p id="flyby-timeline" class="hint">No dust kicks, lock losses, camera '
                "failures or reacquisitions in these runs.</p>")
    ts = [m.t_s for r in shown for m in marks[r.run_index]] + list(span or ())
    lo, hi = min(ts), max(ts)
    lo, hi = (lo - 1.0, hi + 1.0) if hi - lo < 1e-9 else (lo, hi)
    width, left, row_h = 900, 60, 16
    height = 14 + row_h * len(shown) + 18

    def x(t: float) -> float:
        return left + (width - left - 10) * (t - lo) / (hi - lo)

    glyph = {"kick": "|", "failure": "✕", "lock_lost": "▼", "reacquired": "▲", "event": "•"}
    parts = [f'<svg id="flyby-timeline" class="timeline" viewBox="0 0 {width} {height}" '
             f'width="{width}" height="{height}" role="img" aria-label="fly-by events">']
    for i, r in enumerate(shown):
        y = 14 + row_h * i
        parts.append(f'<text x="{left - 6}" y="{y + 4}" class="label">#{r.run_index}</text>'
                     f'<line class="axis" x1="{left}" x2="{width - 10}" y1="{y}" y2="{y}"/>')
        for m in marks[r.run_index]:
            parts.append(f'<text class="mark {m.kind}" x="{x(m.t_s):.1f}" y="{y + 4}">'
                         f'{glyph[m.kind]}<title>t = {m.t_s:.2f} s: {e(m.text)}</title></text>')
    parts.append(f'<text x="{left}" y="{height - 3}" class="label">{lo:.1f} s</text>'
                 f'<text x="{width - 10}" y="{height - 3}" class="label end">{hi:.1f} s from '
                 "closest approach</text></svg>")
    legend = ('<p class="legend"><span class="mark kick">| kick</span> '
              '<span class="mark lock_lost">▼ lock lost</span> '
              '<span class="mark reacquired">▲ reacquired</span> '
              '<span class="mark failure">✕ camera failure / hit</span></p>')
    return "".join(parts) + legend


def campaign_fragment(
    view: CampaignView,
    runs: Sequence[RunView],
    events: Sequence[EventView],
    marks: dict[int, list[TimelineMark]],
    others: Sequence[CampaignView],
    history_count: int,
    span: tuple[float, float] | None = None,
) -> str:
    """The campaign view: summary, thresholds, grouped metrics table, run cards, timelines."""
    campaign = Campaign.model_validate(view.spec)
    links = []
    if (view.report or {}).get("html"):
        links.append(f'<a href="#" class="open" data-open="/campaigns/{view.id}/report">'
                     "campaign report</a>")
    if campaign.baseline is not None:
        links.append(f'<a href="/view/compare/{view.id}/baseline">compare with the baseline</a>')
    if history_count:
        links.append(f'<a href="/view/history/{quote(view.name)}">history of {e(view.name)} '
                     f"({history_count} nights)</a>")
    options = "".join(
        f'<option value="{o.id}">{e(o.name)} · {o.created_at:%Y-%m-%d %H:%M} · {e(o.status)}'
        "</option>"
        for o in others if o.id != view.id
    )
    if options:
        links.append(f'<label>compare with <select id="compare-with" data-id="{view.id}">'
                     f'<option value="">…</option>{options}</select></label>')
    return (
        f'<section id="campaign" data-id="{view.id}" data-status="{e(view.status)}">'
        f'<h2>{e(view.name)} <small>{view.id}</small></h2>'
        f'<p id="campaign-summary"><span class="status-{e(view.status)}">{e(view.status)}'
        f'</span> · <span id="progress-text">{e(progress_text(view))}</span> · '
        f'{_verdict(view.passed)}</p>'
        + (f'<p class="error">{e(view.error)}</p>' if view.error else "")
        + f'<p class="links">{" · ".join(links)}</p>'
        + f"<h3>Thresholds</h3>{_checks_table(view)}"
        + "<h3>Metrics <small>grouped by case and overrides; click a column to sort</small>"
        + f"</h3>{_metrics_table(view, campaign, runs)}"
        + f"<h3>Runs</h3>{_run_cards(view, runs)}"
        + "<h3>Timeline</h3>" + _campaign_timeline(view, runs, events)
        + "<h3>Fly-by events</h3>" + _flyby_timeline(marks, runs, span)
        + "</section>"
    )


def _worse_class(worse: bool | None) -> str:
    return "fail" if worse else ("pass" if worse is False else "")


def _delta_cell(d: dict[str, Any]) -> str:
    if d.get("delta") is None:
        return '<td class="num">–</td>'
    cls = _worse_class(d.get("worse"))
    z = d.get("z")
    zs = f' <span class="z">({z:+.1f}σ)</span>' if z is not None and math.isfinite(z) else ""
    se = f" ± {_num(d['se'], 2)}" if d.get("se") is not None else ""
    return f'<td class="num delta {cls}">{d["delta"]:+.4g}{se}{zs}</td>'


def _stats_cell(s: dict[str, Any]) -> str:
    spread = f" ± {_num(s['std'], 2)}" if s.get("std") is not None else ""
    return f'<td class="num">{_num(s.get("mean"))}{spread} <span class="n">n={s["n"]}</span></td>'


def _campaign_link(s: dict[str, Any]) -> str:
    return (f'<a href="/view/campaign/{s["id"]}">{e(s["name"])}</a> '
            f'<small>{e(s["created_at"][:16])} · {e(s["status"])}</small>')


def compare_fragment(result: dict[str, Any], pngs: dict[str, bytes]) -> str:
    """A comparison (campaign vs campaign, or campaign vs baseline) with overlaid curves."""
    a = result["a"]
    if result["kind"] == "baseline":
        b = result["b"]
        rows = "".join(
            f'<tr data-metric="{e(m["metric"])}"><td>{e(m["metric"])}</td><td>{e(m["stat"])}'
            f'</td><td>{e(m["unit"]) or "–"}</td><td class="num">{_num(m["value"])}</td>'
            f'<td class="num">{_num(m["baseline"])}</td>'
            f'<td class="num delta {_worse_class(m["worse"])}">'
            f'{_signed(m["delta"])}</td>'
            f'<td class="num">{_num(m["allowed"])}</td>{_stats_cell(m["spread"])}</tr>'
            for m in result["metrics"]
        )
        body = (
            f'<p>{_campaign_link(a)} against the stored baseline <code>{e(str(b["baseline"]))}'
            f'</code> (allowed: {b["rel_tol"]:g}·|baseline| + {b["abs_tol"]:g})</p>'
            '<table id="compare-table" class="metrics"><thead><tr><th>metric</th><th>stat</th>'
            '<th>unit</th><th>this campaign</th><th>baseline</th><th>Δ</th><th>allowed</th>'
            f'<th>run-to-run (mean ± σ)</th></tr></thead><tbody>{rows}</tbody></table>'
        )
    else:
        b = result["b"]

        def table(deltas: list[dict[str, Any]], ident: str) -> str:
            rows = "".join(
                f'<tr data-metric="{e(d["metric"])}"><td>{e(d["metric"])}</td>'
                f'<td>{e(d["unit"]) or "–"}</td>{_stats_cell(d["a"])}{_stats_cell(d["b"])}'
                f"{_delta_cell(d)}</tr>"
                for d in deltas
            )
            return (f'<table id="{ident}" class="metrics"><thead><tr><th>metric</th>'
                    '<th>unit</th><th>A (mean ± σ)</th><th>B (mean ± σ)</th>'
                    f'<th>Δ = A − B ± se (z)</th></tr></thead><tbody>{rows}</tbody></table>')

        groups = "".join(
            f'<h4>{e(g["group"])}</h4>{table(g["metrics"], "")}' for g in result["groups"]
        )
        body = (
            f'<p>A: {_campaign_link(a)}<br>B: {_campaign_link(b)}</p>'
            '<p class="hint">Δ is A − B of the means over succeeded runs; ± is its standard '
            "error from the run-to-run spread; red: A is worse by more than 2σ in the "
            "direction of the metric's threshold, green: not worse.</p>"
            + table(result["metrics"], "compare-table")
            + (f"<h3>Per case</h3>{groups}" if groups else "")
        )
    plots = "".join(_png_img(p, f"overlaid {k}", "plot overlay") for k, p in pngs.items())
    if not plots and result["kind"] == "campaigns":
        plots = '<p class="hint">No run telemetry to overlay.</p>'
    return (f'<section id="compare" data-kind="{result["kind"]}"><h2>Compare</h2>{body}'
            f'<h3>Error and PSD, overlaid</h3><div id="overlays">{plots}</div></section>')


def history_fragment(name: str, entries: Sequence[HistoryEntry],
                     pngs: dict[str, bytes]) -> str:
    """A campaign's nightly history: a table of nights, and each metric's plot."""
    if not entries:
        return (f'<section id="history"><h2>History of {e(name)}</h2><p class="hint">No '
                "recorded nights yet: run the campaign with <code>--record-history</code>."
                "</p></section>")
    rows = "".join(
        f'<tr class="night"><td>{x.finished_at:%Y-%m-%d %H:%M}</td><td><code>'
        f'{e(x.commit[:10])}</code>{" (dirty)" if x.dirty else ""}</td>'
        f'<td><a href="/view/campaign/{x.campaign_id}">{e(x.status)}</a></td>'
        f'<td>{x.n_succeeded}/{x.n_runs}</td><td>{_verdict(x.passed)}</td></tr>'
        for x in entries
    )
    plots = "".join(
        f'<figure class="history-plot" data-metric="{e(m)}">{_png_img(p, m)}</figure>'
        for m, p in pngs.items()
    )
    return (f'<section id="history" data-name="{e(name)}"><h2>History of {e(name)} '
            f'<small>{len(entries)} nights</small></h2>'
            '<table id="history-table" class="metrics"><thead><tr><th>finished (UTC)</th>'
            '<th>commit</th><th>status</th><th>runs ok</th><th>verdict</th></tr></thead>'
            f'<tbody>{rows}</tbody></table><div id="history-plots">{plots}</div></section>')
