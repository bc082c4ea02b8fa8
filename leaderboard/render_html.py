"""The static leaderboard page: one self-contained HTML file (inline CSS, JS and SVG).

    text = render_html(view, versions)   # versions: {"toolkit_version", "scorer_version", "taxonomy_version"}

The page makes no network request and works from ``file://``: a Content-Security-Policy meta tag
allows only its own inline style and the one inline script (by hash), and every piece of entry
text is escaped with :func:`leaderboard.escape.html_text`; links are emitted only for http(s) URLs.
"""

from __future__ import annotations

import base64
import hashlib
import re
from collections.abc import Iterable, Sequence
from functools import partial

from evaluators.intervals import MIN_CLUSTERS, names_of, paired_test_phrase, stored_interval_method
from leaderboard.escape import html_text as h
from leaderboard.escape import safe_url
from leaderboard.formatting import (
    BREAKDOWN_DIMENSIONS,
    DIMENSION_LABELS,
    METRIC_LABELS,
    dataset_name,
    format_value,
    short_rule,
)
from leaderboard.html_tables import anchor, breakdown_table, split_tables
from leaderboard.records import Entry
from leaderboard.render_charts import PALETTE, breakdown_chart, charts, split_chart
from leaderboard.tables import BoardView

CSS = """
:root { --fg: #1b1f24; --muted: #59636e; --line: #d0d7de; --bg: #ffffff; --soft: #f6f8fa; --accent: #0550ae;
  --rep: #fff8e6; --rep-line: #d4a72c; --stale: #cf222e; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
  color: var(--fg); background: var(--bg); }
main { max-width: 1360px; margin: 0 auto; padding: 24px 16px 64px; }
h1 { font-size: 1.7em; margin: 0 0 6px; } h2 { margin-top: 40px; border-bottom: 1px solid var(--line); }
h3 { margin-top: 28px; } h4 { margin: 22px 0 6px; }
p.lead { color: var(--muted); margin-top: 0; } .meta { color: var(--muted); font-size: 0.86em; }
nav a { margin-right: 14px; } a { color: var(--accent); }
.scroll { overflow-x: auto; max-width: 100%; -webkit-overflow-scrolling: touch; }
.scroll-box { position: relative; }
.scroll-box.overflows::before { content: "\\2194  wider than the window: scroll the table sideways"; display: block;
  height: 1.5em; line-height: 1.5em; font-size: 0.8em; color: var(--muted); }
.scroll-box.overflows:not(.at-end)::after { content: ""; position: absolute; top: 1.2em; right: 0; bottom: 0;
  width: 28px; pointer-events: none; background: linear-gradient(to right, rgba(27, 31, 36, 0), rgba(27, 31, 36, 0.2)); }
.scroll-box.overflows:not(.at-start) > .scroll { box-shadow: inset 10px 0 8px -8px rgba(27, 31, 36, 0.25); }
p.block { color: var(--muted); font-size: 0.86em; margin: 14px 0 0; }
table { border-collapse: collapse; margin: 8px 0 4px; font-variant-numeric: tabular-nums; }
th, td { padding: 5px 10px; border-bottom: 1px solid var(--line); text-align: right; white-space: nowrap; }
th { background: var(--soft); font-weight: 600; cursor: pointer; user-select: none; position: relative; }
th:focus { outline: 2px solid var(--accent); outline-offset: -2px; }
th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 0.7em; }
th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 0.7em; }
td.text, th.text { text-align: left; white-space: normal; max-width: 420px; overflow-wrap: anywhere; }
tbody.reported tr { background: var(--rep); }
tbody.reported tr:first-child td { border-top: 2px solid var(--rep-line); }
td.rule { white-space: nowrap; } td.kind { min-width: 10em; max-width: 22em; overflow-wrap: normal; font-size: 0.88em;
  color: var(--muted); }
td.method { min-width: 10em; max-width: 18em; } th, td { padding: 5px 5px; }
.best { font-weight: 700; } .tied { text-decoration: underline; text-underline-offset: 3px; }
.ci { color: var(--muted); font-size: 0.86em; }
.badge { display: inline-block; font-size: 0.72em; padding: 1px 6px; border-radius: 9px; margin-left: 6px;
  border: 1px solid var(--line); color: var(--muted); vertical-align: 1px; white-space: nowrap; }
.badge.reported { border-color: var(--rep-line); color: #7d4e00; background: var(--rep); }
.badge.baseline { border-color: #8c959f; } .badge.stale { border-color: var(--stale); color: var(--stale); }
.small { color: var(--muted); font-style: italic; }
.warnings { border: 1px solid var(--stale); border-radius: 6px; padding: 8px 14px; background: #fff5f5; }
.warnings li { overflow-wrap: anywhere; }
.legend { color: var(--muted); font-size: 0.86em; max-width: 900px; }
.entries { display: grid; grid-template-columns: repeat(auto-fill, minmax(340px, 1fr)); gap: 12px; }
.card { border: 1px solid var(--line); border-radius: 6px; padding: 10px 14px; overflow-wrap: anywhere; }
.card.reported { background: var(--rep); border-color: var(--rep-line); }
.card h3 { margin: 0 0 6px; font-size: 1em; } .card dl { margin: 0; display: grid; grid-template-columns: max-content 1fr; gap: 2px 10px; }
.card dt { color: var(--muted); } .card dd { margin: 0; } code { font-size: 0.85em; }
svg { max-width: 100%; height: auto; } svg text { font: 12px system-ui, sans-serif; fill: var(--fg); }
svg .axis { stroke: var(--line); } svg .tick { fill: var(--muted); font-size: 11px; }
.chart.narrow { display: none; }
@media (max-width: 900px) { .chart.wide { display: none; } .chart.narrow { display: block; } }
"""

SCRIPT = """(function () {
  "use strict";
  function key(cell, type) {
    if (!cell) { return null; }
    var raw = cell.getAttribute("data-sort");
    if (raw === null) { raw = cell.textContent; }
    if (type === "num") { var x = parseFloat(raw); return isNaN(x) ? null : x; }
    return raw.toLowerCase();
  }
  function sortBy(table, column, th) {
    var type = th.getAttribute("data-type") || "text";
    var current = th.getAttribute("aria-sort");
    var dir = current ? (current === "ascending" ? "descending" : "ascending")
                      : (type === "num" && th.getAttribute("data-first") !== "asc" ? "descending" : "ascending");
    var heads = table.tHead.rows[0].cells;
    for (var i = 0; i < heads.length; i++) { heads[i].removeAttribute("aria-sort"); }
    th.setAttribute("aria-sort", dir);
    for (var b = 0; b < table.tBodies.length; b++) {
      var body = table.tBodies[b];
      var rows = Array.prototype.slice.call(body.rows).map(function (row, index) { return [row, index]; });
      rows.sort(function (p, q) {
        var a = key(p[0].cells[column], type), c = key(q[0].cells[column], type);
        if (a === null && c === null) { return p[1] - q[1]; }
        if (a === null) { return 1; }
        if (c === null) { return -1; }
        var order = a < c ? -1 : (a > c ? 1 : 0);
        if (dir === "descending") { order = -order; }
        return order || p[1] - q[1];
      });
      rows.forEach(function (pair) { body.appendChild(pair[0]); });
    }
  }
  function cue(box) {  // the scroll cue: the box's table is wider than the box (and where it is scrolled to)
    var inner = box.firstElementChild;
    var over = inner.scrollWidth > inner.clientWidth + 1;
    box.classList.toggle("overflows", over);
    box.classList.toggle("at-start", inner.scrollLeft <= 1);
    box.classList.toggle("at-end", inner.scrollLeft + inner.clientWidth >= inner.scrollWidth - 1);
  }
  var boxes = document.querySelectorAll(".scroll-box");
  Array.prototype.forEach.call(boxes, function (box) {
    cue(box);
    box.firstElementChild.addEventListener("scroll", function () { cue(box); }, {passive: true});
  });
  window.addEventListener("resize", function () { Array.prototype.forEach.call(boxes, cue); });
  var tables = document.querySelectorAll("table.sortable");
  Array.prototype.forEach.call(tables, function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, column) {
      th.tabIndex = 0;
      th.addEventListener("click", function () { sortBy(table, column, th); });
      th.addEventListener("keydown", function (event) {
        if (event.key === "Enter" || event.key === " ") { event.preventDefault(); sortBy(table, column, th); }
      });
    });
  });
})();
"""


def _script_hash(script: str) -> str:
    return base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()


def _colors(view: BoardView) -> dict[str, str]:
    return {entry.id: PALETTE[index % len(PALETTE)] for index, entry in enumerate(view.board.entries)}


def _badges(entry: Entry, stale: list[str] | None = None, same: list[str] | None = None) -> str:
    out = []
    if entry.is_reported:
        out.append('<span class="badge reported" title="published number, not re-scored">reported</span>')
    if entry.meta.get("baseline"):
        out.append('<span class="badge baseline">baseline</span>')
    if stale:
        out.append(f'<span class="badge stale" title="{h("; ".join(stale))}">stale</span>')
    if same:
        names = ", ".join(same)
        out.append(f'<span class="badge stale" title="same predictions file (sha256) as {h(names)}">same file</span>')
    return "".join(out)


def same_predictions(view: BoardView) -> dict[str, list[str]]:
    """Entry id -> the names of the other entries with the same predictions file (same sha256)."""
    by_sha: dict[str, list[Entry]] = {}
    for entry in view.board.entries:
        if not entry.is_reported and entry.predictions_sha256:
            by_sha.setdefault(entry.predictions_sha256, []).append(entry)
    out: dict[str, list[str]] = {}
    for group in by_sha.values():
        for entry in group if len(group) > 1 else []:
            out[entry.id] = [other.name for other in group if other.id != entry.id]
    return out


def _link(label: str, url: object) -> str:
    if not url:
        return ""
    safe = safe_url(url)
    if safe is None:
        return f"<dt>{label}</dt><dd>{h(url)}</dd>"
    return f'<dt>{label}</dt><dd><a href="{h(safe)}" rel="noopener noreferrer">{h(safe)}</a></dd>'


def _entry_card(entry: Entry, stale: list[str], same: list[str] | None = None) -> str:
    meta = entry.meta
    classes = "card reported" if entry.is_reported else "card"
    out = [
        f'<article class="{classes}" id="{anchor("e", entry.id)}">',
        f"<h3>{h(entry.name)}{_badges(entry, stale, same)}</h3>",  # under the h2 "Entries" (axe: heading-order)
    ]
    if meta.get("description"):
        out.append(f"<p>{h(meta['description'])}</p>")
    out.append("<dl>")
    for key, label in (("authors", "Authors"), ("team", "Team"), ("date", "Date")):
        if meta.get(key):
            out.append(f"<dt>{label}</dt><dd>{h(meta[key])}</dd>")
    out.append(_link("Paper", meta.get("paper_url")))
    out.append(_link("Code", meta.get("code_url")))
    for role, model in sorted((meta.get("models") or {}).items()):
        out.append(f"<dt>Model ({h(role)})</dt><dd>{h(model)}</dd>")
    if meta.get("method_version"):
        out.append(f"<dt>Version</dt><dd>{h(meta['method_version'])}</dd>")
    if entry.is_reported:
        for item in entry.reported:
            source = f" — {item.source}" if item.source else ""
            note = f" ({item.note})" if item.note else ""
            out.append(
                f"<dt>{h(item.dataset)} {h(item.split)}</dt><dd>{h(METRIC_LABELS.get(item.metric, item.metric))} "
                f"{format_value(item.value, True)} ({h(short_rule(item.rule))}){h(source)}{h(note)}</dd>"
            )
    else:
        info = meta.get("predictions") or {}
        out.append(
            f"<dt>Predictions</dt><dd><code>{h(entry.predictions_source)}</code> sha256 "
            f"<code>{h(str(info.get('sha256', ''))[:16])}…</code></dd>"
        )
        for (dataset, split), result in sorted(entry.results.items()):
            prov = result.get("provenance") or {}
            out.append(
                f"<dt>{h(dataset)} {h(split)}</dt><dd>scorer {h(prov.get('scorer_version', '?'))}, taxonomy "
                f"{h(result.get('taxonomy_version', '?'))}, data <code>{h(str(prov.get('data_sha256', ''))[:16])}…</code></dd>"
            )
    if stale:
        out.append(f'<dt>Stale</dt><dd class="small">{h("; ".join(stale))}</dd>')
    if same:
        out.append(f'<dt>Same file</dt><dd class="small">the same predictions (sha256) as {h(", ".join(same))}</dd>')
    out.append("</dl></article>")
    return "\n".join(out)


def _test_methods(view: BoardView) -> list[str | None]:
    """The stored paired tests behind the page's underlines (split tables and breakdowns)."""
    tests = [table.test_method for table in view.splits.values() if table.compared]
    return tests + [item.test_method for item in view.breakdowns.values() if item.significance]


def _legend(view: BoardView) -> str:
    """What the page's marks mean: only the marks the page shows."""
    rows = [row for table in view.splits.values() for row in table.rows]
    cells = [cell for item in view.breakdowns.values() for _, by_bucket in item.rows for cell in by_bucket.values()]
    parts = []
    if any(r.bold for r in rows if not r.reported) or any(c.bold for c in cells):
        parts.append("<b>Bold</b>: best re-scored value.")
    if any(r.underline for r in rows) or any(c.underline for c in cells):
        parts.append(
            '<span class="tied">Underlined</span>: not significantly worse than it '
            f"({h(paired_test_phrase(_test_methods(view)))}, 5 % level)."
        )
    if sum(1 for r in rows if not r.reported) > len(view.splits):
        parts.append("Methods with the same rank are statistically tied with each other.")
    if any(r.reported for r in rows):
        parts.append(
            "Rows on a yellow ground are <b>reported</b>: numbers as published, not re-scored from predictions, so "
            "they have no confidence interval, rank or significance test, and they may use another rule than the "
            "re-scored rows (see the Rule column)."
        )
        if any(r.bold for r in rows if r.reported):
            parts.append("Bold in their block marks the best reported value among rows counted under the same rule.")
    if any(c.small_n and c.value is not None for c in cells):
        parts.append("* marks buckets with few samples.")
    if any(c.few_frames for c in cells):
        parts.append(f"† marks buckets whose interval comes from fewer than {MIN_CLUSTERS} frames: treat it as rough.")
    return f'<p class="legend">{" ".join(parts)}</p>' if parts else ""


def relative_href(href: str) -> str:
    """``href`` if it is a relative path inside the site (no scheme, not absolute), else a ValueError."""
    if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", href) or href.startswith(("/", "\\\\")) or ".." in href.split("/"):
        raise ValueError(f"link {href!r} must be a relative path inside the site")
    return href


def render_html(view: BoardView, versions: dict[str, str], extra_links: Sequence[tuple[str, str]] = ()) -> str:
    """The whole page as a string; ``extra_links`` are (label, relative href) pairs for the nav bar."""
    board = view.board
    config = board.config
    colors = _colors(view)
    same = same_predictions(view)
    stale_by_entry: dict[str, list[str]] = {}
    for table in view.splits.values():
        for row in table.rows:
            if row.stale:
                stale_by_entry[row.entry.id] = row.stale
    csp = (
        "default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
        f"script-src 'sha256-{_script_hash(SCRIPT)}'; base-uri 'none'; form-action 'none'"
    )
    body: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{csp}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        '<link rel="icon" href="data:,">',
        f"<title>{h(config.title)}</title>",
        f"<style>{CSS}</style></head><body><main>",
        f"<header><h1>{h(config.title)}</h1>",
    ]
    if config.description:
        body.append(f'<p class="lead">{h(config.description)}</p>')
    rescore_rule = "official: IoU > 0.5" if config.rule == "official" else "paper: IoU >= 0.5"
    results = [result for e in board.entries if not e.is_reported for result in e.results.values()]
    accuracy_ci = names_of(stored_interval_method(r) for r in results)
    mean_iou_ci = names_of(stored_interval_method(r, "mean_iou") for r in results)
    intervals = (
        f", 95 % intervals of accuracies {h(accuracy_ci)}, of mean IoU {h(mean_iou_ci)} "
        f"({config.n_boot} resamples, seed {config.seed})"
        if results
        else ""
    )
    body.append(
        f'<p class="meta">Re-scored entries: llmrg-data {h(versions.get("toolkit_version", "?"))}, scorer '
        f"{h(versions.get('scorer_version', '?'))}, taxonomy {h(versions.get('taxonomy_version', '?'))}, rule "
        f"{h(rescore_rule)}{intervals}. "
        f"{sum(1 for e in board.entries if not e.is_reported)} re-scored and "
        f"{sum(1 for e in board.entries if e.is_reported)} reported entries.</p></header>"
    )
    if view.stale:
        body.append(
            '<section class="warnings" id="stale"><b>Stale results</b> (run <code>llmrg-data leaderboard '
            "rescore</code>):<ul>"
        )
        body.extend(f"<li>{h(line)}</li>" for line in view.stale)
        body.append("</ul></section>")
    links = [f'<a href="#{anchor("s", d, s)}">{h(dataset_name(d))} {h(s)}</a>' for d, s in view.splits]
    links.append('<a href="#entries">entries</a>')
    links.extend(f'<a href="{h(relative_href(href))}">{h(label)}</a>' for label, href in extra_links)
    body.append(f"<nav>{' '.join(links)}</nav>")
    if not view.splits:
        body.append("<p>This board has no entries yet.</p>")
    body.append(_legend(view))
    for dataset in board.datasets():
        body.append(f"<h2>{h(dataset_name(dataset))}</h2>")
        for (ds, split), table in view.splits.items():
            if ds != dataset:
                continue
            body.append(f'<section id="{anchor("s", ds, split)}"><h3>{h(dataset_name(ds))} · {h(split)}</h3>')
            body.extend(f'<p class="small">{h(note)}</p>' for note in table.notes)
            body.append(split_tables(table, lambda row: _badges(row.entry, row.stale, same.get(row.entry.id))))
            body.append(charts(partial(split_chart, table, colors)))
            for dimension in BREAKDOWN_DIMENSIONS:
                item = view.breakdowns.get((ds, split, dimension))
                if item is None:
                    continue
                label = DIMENSION_LABELS.get(dimension, dimension)
                note = ""
                if not item.significance and len(item.rows) > 1:
                    note = " Underline needs per-bucket paired comparisons: none stored (run rescore)."
                body.append(f"<h4>Acc@0.5 by {h(label)}</h4>")
                if table.reported:
                    body.append(
                        f'<p class="small">Re-scored entries only: reported rows have no breakdown.{h(note)}</p>'
                    )
                body.append(breakdown_table(item))
                if dimension == "expression_type":
                    body.append(charts(partial(breakdown_chart, item, colors)))
            body.append("</section>")
    body.append('<h2 id="entries">Entries</h2><div class="entries">')
    body.extend(
        _entry_card(entry, stale_by_entry.get(entry.id, []), same.get(entry.id)) for entry in _entry_order(view)
    )
    body.append("</div>")
    body.append(f"</main><script>{SCRIPT}</script></body></html>")
    return "\n".join(body) + "\n"


def _entry_order(view: BoardView) -> Iterable[Entry]:
    return sorted(view.board.entries, key=lambda e: (e.is_reported, e.name.lower(), e.id))
