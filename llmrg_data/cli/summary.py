"""The summary printed at the end of ``prepare``: counts per split, then each written file in full."""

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
