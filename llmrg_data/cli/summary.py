"""The summaries printed at the end of ``prepare`` and ``run``: counts in a table, then each written file in full.

Paths are the one thing one needs from a summary, so they never sit in a table cell or title that could
cut or break them at 80 columns (a pipe, a CI log): each is printed whole on its own line.
"""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

COLUMNS = ("split", "variant", "rows", "null targets", "missing images", "candidates per row", "with attributes")


def print_prepare_summary(console: Console, dataset: str, result: Any) -> None:
    """One row per split (rows, null targets, missing images, candidates per row, attributes), then one line
    per written file. A path is the one thing one needs, so it never sits in a cell that could cut it; where
    the table is wider than the terminal (80 columns, a CI log) each split is stacked on its own line."""
    from llmrg_data.cli.common import fits

    rows = []
    for split, summary in result.summaries.items():
        rows.append(
            (
                split,
                summary.variant,
                f"{summary.rows:,}",
                f"{summary.null_targets:,}",
                f"{summary.missing_images:,}",
                f"{summary.candidates_per_row:.1f}",
                f"{summary.attributes:,}",
            )
        )
    table = Table(title=f"prepared {dataset}", title_justify="left")
    for column in COLUMNS:
        table.add_column(column, justify="left" if column in ("split", "variant") else "right")
    for row in rows:
        table.add_row(*row)
    if fits(console, table):
        console.print(table)
    else:
        console.print(Text(f"prepared {dataset}", style="italic"))
        for row in rows:
            counts = ", ".join(f"{value} {name}" for name, value in zip(COLUMNS[2:], row[2:]))
            console.print(f"{row[0]} ({row[1]}): {counts}", highlight=False, markup=False)
    for split in result.summaries:
        console.print(Text.assemble(("wrote ", "dim"), f"{split}: ", str(result.paths[split])), soft_wrap=True)


def engine_text(engine: dict[str, Any]) -> str:
    """``local``, or ``ray: 4 workers on 2 hosts (10.0.0.1:6379)``: where a run's batches ran."""
    if engine.get("name", "local") == "local":
        return "local"
    workers = int(engine.get("workers") or 0)
    hosts = engine.get("hosts") or []
    where = f" on {len(hosts)} host{'s' if len(hosts) != 1 else ''}" if hosts else ""
    address = f" ({engine['address']})" if engine.get("address") else ""
    return f"{engine['name']}: {workers:,} worker{'s' if workers != 1 else ''}{where}{address}"


def print_run_summary(console: Console, summary: Any) -> None:
    """The closing table of ``run`` (rows, failures, how answers were read, fallbacks, cache, engine, calls,
    tokens, time), then the predictions file, its metadata and each role's model, whole on their own lines."""
    table = Table(title=f"run {summary.method}", title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    status = "complete" if summary.complete else f"incomplete ({summary.rows:,} of {summary.total:,})"
    table.add_row("rows", f"{summary.rows:,} ({status})")
    table.add_row("  new / resumed", f"{summary.new_rows:,} / {summary.resumed_rows:,}")
    table.add_row("failed rows", f"{summary.failed_rows:,}")
    table.add_row("  parse failures", f"{summary.parse_failures:,}")
    table.add_row("  echoes", f"{summary.echoes:,}")
    for error, count in summary.errors.items():
        if error not in ("parse_failure", "echo"):
            table.add_row(f"  error {error}", f"{count:,}")
    for how, count in summary.parses.items():
        table.add_row(f"answers read as {how}", f"{count:,}")
    table.add_row("fallbacks", f"{sum(summary.fallbacks.values()):,}")
    for name, count in summary.fallbacks.items():
        table.add_row(f"  {name}", f"{count:,}")
    table.add_row("null boxes", f"{summary.null_boxes:,}")
    for kind, counts in summary.cache.items():
        table.add_row(f"cache {kind}", f"{counts['hits']:,} hits / {counts['misses']:,} misses")
    table.add_row("engine", engine_text(summary.engine))
    for role, calls in summary.calls.items():
        failed = summary.call_failures.get(role, 0)
        table.add_row(f"calls {role}", f"{calls:,}" + (f" ({failed:,} failed)" if failed else ""))
    for role, tokens in summary.tokens.items():
        table.add_row(f"tokens {role}", f"{tokens['prompt']:,} prompt / {tokens['completion']:,} completion")
    rate = summary.new_rows / summary.seconds if summary.seconds > 0 else 0.0
    table.add_row("time", f"{summary.seconds:,.1f} s ({rate:,.1f} rows/s)")
    console.print(table)
    for role, model in summary.models.items():  # a model may be a long local folder
        console.print(Text.assemble((f"model {role}: ", "dim"), str(model)), soft_wrap=True)
    console.print(Text.assemble(("wrote ", "dim"), str(summary.out)), soft_wrap=True)
    console.print(Text.assemble(("meta ", "dim"), str(summary.meta)), soft_wrap=True)
