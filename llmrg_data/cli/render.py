"""Step 3 of 3: renderers. They format a result dict and never recompute anything.

print_report(console, report.to_dict())          # rich tables: headline, breakdowns, failures
print_comparison(console, comparison.to_dict())  # pairs with differences, CIs, p-values, ties
percent(0.43508)                                  # "43.51"
"""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from evaluators.intervals import MIN_CLUSTERS, interval_name, stored_interval_method
from llmrg_data.cli.common import fits

_DIMENSION_TITLES = {
    "expression_type": "expression type",
    "data_tags": "expression tags given by the data",
    "category": "target category",
    "distance": "target distance",
    "size": "target size (COCO)",
    "length": "expression length (words)",
    "same_category_candidates": "same-category candidates",
}


def percent(value: float | None, digits: int = 2) -> str:
    """A fraction as a percentage string ("-" for None)."""
    return "-" if value is None else f"{100 * value:.{digits}f}"


def interval(pair: list[float | None] | None, scale: float = 100.0, digits: int = 1) -> str:
    """``[lo, hi]`` as "lo-hi" in percent ("-" when unknown)."""
    if not pair or pair[0] is None or pair[1] is None:
        return "-"
    return f"{scale * pair[0]:.{digits}f}–{scale * pair[1]:.{digits}f}"


def title_line(console: Console, text: str) -> None:
    """A title on its own line, never wrapped inside a word (a file name stays whole; the terminal folds it)."""
    console.print(Text(text, style="bold"), soft_wrap=True)


def print_report(console: Console, result: dict[str, Any]) -> None:
    """The headline table, one table per breakdown, failures and provenance."""
    prov = result.get("provenance", {})
    where = " ".join(str(v) for v in (prov.get("dataset"), prov.get("split")) if v)
    title_line(console, f"{prov.get('predictions_file', 'predictions')} on {where or prov.get('data_file', 'data')}")
    head = Table(caption=f"rule {result['rule']}; {interval_caption(result)}")
    head.add_column("metric")
    head.add_column("value", justify="right")
    head.add_column("95 % CI", justify="right")
    head.add_row("n", f"{result['n']:,}", "")
    for key in ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]"):
        extra = f" ({result['hits']:,}/{result['n']:,})" if key == "acc@0.5" else ""
        head.add_row(key, percent(result[key]) + " %" + extra, interval(result["ci95"].get(key)))
    mean_iou = result["mean_iou"]
    head.add_row(
        "mean IoU", "-" if mean_iou is None else f"{mean_iou:.3f}", interval(result["ci95"].get("mean_iou"), 1.0, 3)
    )
    console.print(head)
    official = result.get("official")
    if official:
        print_official(console, official)
    for dimension, buckets in result.get("breakdowns", {}).items():
        if not buckets:
            continue
        table = Table(title=_DIMENSION_TITLES.get(dimension, dimension), title_justify="left")
        table.add_column("bucket")
        table.add_column("n", justify="right")
        table.add_column("acc@0.5 %", justify="right")
        table.add_column("95 % CI", justify="right")
        table.add_column("mean IoU", justify="right")
        for bucket, row in buckets.items():
            flag = " [yellow](n<30)[/yellow]" if row.get("small_n") else ""
            if row.get("frames") is not None and row["frames"] < MIN_CLUSTERS:
                flag += f" [yellow]({row['frames']} frames)[/yellow]"
            table.add_row(
                f"{bucket}{flag}",
                f"{row['n']:,}",
                percent(row["acc@0.5"], 1),
                interval(row.get("ci95")),
                "-" if row.get("mean_iou") is None else f"{row['mean_iou']:.3f}",
            )
        console.print(table)
    failures = result.get("failures", {})
    lines = [
        f"{label}: {failures[key]:,}"
        for key, label in (
            ("null_box_with_error", "null boxes (error, scored as misses)"),
            ("missing_scored_as_wrong", "missing predictions (scored as misses)"),
            ("outside_image", "boxes partly outside the image (scored as given)"),
            ("fully_outside_image", "boxes wholly outside the image"),
            ("ignored_not_in_data", "predictions for ids not in the data (ignored)"),
            ("data_rows_without_target", "data rows without a target box (not scored)"),
        )
        if failures.get(key)
    ]
    for key, label in (("errors", "errors"), ("fallbacks", "fallbacks")):
        if failures.get(key):
            lines.append(f"{label}: " + ", ".join(f"{k} {v:,}" for k, v in failures[key].items()))
    if lines:
        console.print("[bold]failures[/bold]  " + "; ".join(lines), highlight=False)
    run = result.get("run") or {}
    if run:
        models = run.get("models")
        model_text = ", ".join(f"{k}={v}" for k, v in models.items()) if isinstance(models, dict) else ""
        parts = [str(run.get(k)) for k in ("method", "method_version") if run.get(k)]
        console.print(f"[bold]run[/bold]  {' '.join(parts)} {model_text}".rstrip(), highlight=False)
    console.print(
        f"[dim]taxonomy {result.get('taxonomy_version')}; buckets {(result.get('buckets') or {}).get('domain')}; "
        f"predictions sha256 "
        f"{str(prov.get('predictions_sha256', ''))[:12]}; data sha256 {str(prov.get('data_sha256', ''))[:12]}; "
        f"scorer {prov.get('scorer_version')}[/dim]",
        highlight=False,
    )


_CAPTION_METRICS = {"acc@0.5": "accuracies", "acc@[0.5:0.95]": "acc@[0.5:0.95]", "mean_iou": "mean IoU"}


def interval_caption(result: dict[str, Any]) -> str:
    """How the report's 95 % intervals were computed, read from the methods it stores:
    ``95 % CI: frame-adjusted Wilson (accuracies), frame bootstrap (acc@[0.5:0.95], mean IoU)``."""
    by_name: dict[str, list[str]] = {}
    for metric, label in _CAPTION_METRICS.items():
        by_name.setdefault(interval_name(stored_interval_method(result, metric)), []).append(label)
    return "95 % CI: " + ", ".join(f"{name} ({', '.join(labels)})" for name, labels in by_name.items())


def print_official(console: Console, official: dict[str, float]) -> None:
    """Talk2Car eval.py's row (AP50 ... AP95, AP50..95 in %, mIoU as a fraction), split into rows that fit."""
    title_line(console, "official Talk2Car eval.py (IoU > t), AP in %")
    cells = [
        (key, f"{value:.3f}" if key.lower() == "miou" else f"{100 * value:.2f}") for key, value in official.items()
    ]
    per_row = len(cells)
    while per_row > 1:
        tables = [_row_table(cells[i : i + per_row]) for i in range(0, len(cells), per_row)]
        if all(fits(console, table) for table in tables):
            break
        per_row -= 1
    for start in range(0, len(cells), per_row):
        console.print(_row_table(cells[start : start + per_row]))


def _row_table(cells: list[tuple[str, str]]) -> Table:
    table = Table()
    for key, _ in cells:
        table.add_column(key, justify="right", no_wrap=True)
    table.add_row(*(value for _, value in cells))
    return table


def print_comparison(console: Console, result: dict[str, Any]) -> None:
    """Methods with their accuracy, then every pair with its paired test (stacked, one pair a line, when the
    table does not fit the terminal: no name, interval or p-value is ever cut)."""
    title_line(console, f"methods on the same {result['n']:,} samples ({result['rule']})")
    intervals = result.get("intervals") or {}
    methods = Table(caption=f"95 % CI {interval_name(intervals.get('accuracy'))}")
    methods.add_column("method")
    methods.add_column("acc@0.5 %", justify="right")
    methods.add_column("95 % CI", justify="right")
    methods.add_column("group", justify="right")
    for row in result["methods"]:
        methods.add_row(row["name"], percent(row["acc@0.5"]), interval(row["ci95"]), str(row["group"]))
    if fits(console, methods):
        console.print(methods)
    else:
        for row in result["methods"]:
            console.print(
                f"{row['name']}: acc@0.5 {percent(row['acc@0.5'])} %, 95 % CI {interval(row['ci95'])}, "
                f"group {row['group']}",
                highlight=False,
                markup=False,
            )
        console.print(str(methods.caption), style="dim", highlight=False, markup=False)
    caption = (
        f"95 % CI {interval_name(intervals.get('difference'))}; {interval_name(intervals.get('test'))} over "
        f"{len(result['pairs'])} pairs, alpha {result['alpha']}"
    )
    title_line(console, "paired differences (A - B)")
    pairs = Table(caption=caption)
    for column in ("A", "B", "diff pp", "95 % CI", "A only", "B only", "p", "p Holm", "verdict"):
        pairs.add_column(column, justify="left" if column in ("A", "B", "verdict") else "right")
    for row in result["pairs"]:
        pairs.add_row(
            row["a"],
            row["b"],
            f"{100 * row['diff']:+.2f}",
            interval(row["ci95"], digits=2),
            f"{row['a_only']:,}",
            f"{row['b_only']:,}",
            f"{row['p_value']:.3g}",
            f"{row['p_holm']:.3g}",
            "tied" if row["tied"] else "[bold]differ[/bold]",
        )
    if fits(console, pairs):
        console.print(pairs)
    else:  # stacked: each pair on its own lines, wrapped between words only
        for row in result["pairs"]:
            verdict = "tied" if row["tied"] else "[bold]differ[/bold]"
            ci = row["ci95"] or [None, None]
            ci_text = "-" if ci[0] is None else f"[{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]"
            console.print(f"{escape(row['a'])} vs {escape(row['b'])}: {verdict}", highlight=False)
            console.print(
                f"  diff {100 * row['diff']:+.2f} pp {ci_text}; A only {row['a_only']:,}, B only "
                f"{row['b_only']:,}; p {row['p_value']:.3g}, p Holm {row['p_holm']:.3g}",
                highlight=False,
                markup=False,
            )
        console.print(caption, style="dim", highlight=False)
    groups = [g for g in result.get("tied_groups", []) if len(g) > 1]
    if groups:
        console.print("[bold]statistically tied:[/bold] " + "; ".join(" ~ ".join(g) for g in groups), highlight=False)
