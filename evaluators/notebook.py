"""What a notebook shows of a report or a comparison: one-line reprs, HTML tables, DataFrames.

    report                                  # Report(talk2car test, n=2,447: Acc@0.5 44.05 % [41.87, 46.26] ...)
    report.breakdown("expression_type")     # DataFrame: one row per bucket, acc, ci_low, ci_high, n, frames, ...
    report.dimensions                       # ["expression_type", "category", "distance", ...]
    comparison.pairs()                      # DataFrame: one row per pair, diff, ci_low, ci_high, p_value, ...

Every value is read from the result dict the JSON holds (nothing is recomputed); accuracies stay
fractions 0..1 in the DataFrames and are shown in % in the text. The interval's method is the one
the result names (``bootstrap.metrics["acc@0.5"].method``). HTML text is escaped.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from evaluators.intervals import stored_interval_method
from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

HEADLINE_METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
BREAKDOWN_COLUMNS = ("acc", "ci_low", "ci_high", "n", "hits", "frames", "mean_iou", "small_n")
PAIR_COLUMNS = (
    "a",
    "b",
    "acc_a",
    "acc_b",
    "diff",
    "ci_low",
    "ci_high",
    "p_value",
    "p_holm",
    "tied",
    "n",
    "a_only",
    "b_only",
)
REPR_METHODS = 4  # methods named in a comparison's one-line repr; the rest are counted


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _percent(value: Any, digits: int = 2) -> str:
    return "–" if value is None or not math.isfinite(float(value)) else f"{100 * float(value):.{digits}f}"


def _interval(pair: Sequence[Any] | None) -> str:
    if pair is None or any(v is None for v in pair):
        return "[–]"
    return f"[{_percent(pair[0])}, {_percent(pair[1])}]"


def _where(provenance: dict[str, Any]) -> str:
    return " ".join(str(provenance.get(key) or "?") for key in ("dataset", "split"))


def interval_method(summary: dict[str, Any], metric: str = "acc@0.5") -> str:
    """The name of the method that drew ``metric``'s interval, as the result records it ("?" where it records none)."""
    return stored_interval_method(summary, metric) or "?"


def report_line(summary: dict[str, Any]) -> str:
    """One line for a report: split, n, Acc@0.5 with its interval and the interval's method, rule."""
    return (
        f"Report({_where(summary.get('provenance', {}))}, n={summary['n']:,}: Acc@0.5 {_percent(summary['acc@0.5'])} % "
        f"{_interval(summary['ci95'].get('acc@0.5'))} (95 % {interval_method(summary)}), rule {summary['rule']})"
    )


def comparison_line(summary: dict[str, Any], method: str) -> str:
    """One line for a comparison: split, n, each method's Acc@0.5 with its interval (the first few), rule."""
    methods = summary["methods"]
    shown = [f"{m['name']} {_percent(m['acc@0.5'])} % {_interval(m['ci95'])}" for m in methods[:REPR_METHODS]]
    more = f", +{len(methods) - REPR_METHODS} more" if len(methods) > REPR_METHODS else ""
    return (
        f"Comparison({_where(summary.get('provenance', {}))}, n={summary['n']:,}, {len(methods)} methods, "
        f"Acc@0.5 (95 % {method}): {', '.join(shown)}{more}; rule {summary['rule']})"
    )


def _html_table(caption: str, header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return (
        f"<table><caption>{html.escape(caption)}</caption><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    )


def report_html(summary: dict[str, Any]) -> str:
    """The headline table of a report as HTML (metric, value, 95 % interval, its method): accuracies in %,
    mean IoU as a fraction."""
    rows = []
    for metric in HEADLINE_METRICS:
        if metric not in summary:
            continue
        value, ci = summary[metric], summary["ci95"].get(metric)
        if metric == "mean_iou":
            shown = "–" if value is None else f"{value:.3f}"
            bounds = "[–]" if ci is None or None in ci else f"[{ci[0]:.3f}, {ci[1]:.3f}]"
        else:
            shown, bounds = f"{_percent(value)} %", _interval(ci)
        rows.append([metric, shown, bounds, interval_method(summary, metric)])
    caption = f"{_where(summary.get('provenance', {}))}: n = {summary['n']:,}, rule {summary['rule']}"
    return _html_table(caption, ["metric", "value", "95 % CI", "interval"], rows)


def comparison_html(summary: dict[str, Any], method: str) -> str:
    """The methods table of a comparison as HTML (name, Acc@0.5 in %, 95 % interval, tied group)."""
    rows = [[m["name"], _percent(m["acc@0.5"]), _interval(m["ci95"]), str(m["group"])] for m in summary["methods"]]
    caption = (
        f"{_where(summary.get('provenance', {}))}: n = {summary['n']:,}, rule {summary['rule']}, "
        f"95 % {method}; groups: tied (exact McNemar, Holm, alpha {summary['alpha']})"
    )
    return _html_table(caption, ["method", "Acc@0.5 %", "95 % CI", "group"], rows)


def breakdown_frame(summary: dict[str, Any], dimension: str) -> pd.DataFrame:
    """One row per bucket of ``dimension`` (index ``bucket``): numeric acc, ci_low, ci_high, n, hits,
    frames, mean_iou and the boolean small_n, in the result's order; accuracies are fractions."""
    import pandas as pd

    breakdowns = summary.get("breakdowns", {})
    if dimension not in breakdowns:
        known = ", ".join(breakdowns) or "none"
        raise InputError(None, f"breakdown {dimension!r}: this report has no such breakdown (it has: {known})")
    buckets = breakdowns[dimension]
    ci = {name: bucket.get("ci95") or [None, None] for name, bucket in buckets.items()}
    columns = {
        "acc": [_number(b.get("acc@0.5")) for b in buckets.values()],
        "ci_low": [_number(ci[name][0]) for name in buckets],
        "ci_high": [_number(ci[name][1]) for name in buckets],
        "n": [int(b["n"]) for b in buckets.values()],
        "hits": [int(b["hits"]) for b in buckets.values()],
        "frames": [int(b.get("frames") or 0) for b in buckets.values()],
        "mean_iou": [_number(b.get("mean_iou")) for b in buckets.values()],
        "small_n": [bool(b.get("small_n")) for b in buckets.values()],
    }
    frame = pd.DataFrame(columns, index=pd.Index(list(buckets), name="bucket", dtype=object), columns=BREAKDOWN_COLUMNS)
    return frame.astype({"n": "int64", "hits": "int64", "frames": "int64", "small_n": "bool"})


def pairs_frame(summary: dict[str, Any]) -> pd.DataFrame:
    """One row per compared pair (A, B): names, numeric acc_a, acc_b, diff, ci_low, ci_high, p_value,
    p_holm, the boolean tied, and the counts n, a_only, b_only."""
    import pandas as pd

    rows = []
    for pair in summary["pairs"]:
        low, high = pair.get("ci95") or (None, None)
        rows.append(
            {
                **{key: pair[key] for key in ("a", "b")},
                **{key: _number(pair[key]) for key in ("acc_a", "acc_b", "diff")},
                "ci_low": _number(low),
                "ci_high": _number(high),
                "p_value": _number(pair["p_value"]),
                "p_holm": _number(pair["p_holm"]),
                "tied": bool(pair["tied"]),
                **{key: int(pair[key]) for key in ("n", "a_only", "b_only")},
            }
        )
    return pd.DataFrame(rows, columns=list(PAIR_COLUMNS))
