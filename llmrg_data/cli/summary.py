"""The summary table printed at the end of ``prepare``."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table


def print_prepare_summary(console: Console, dataset: str, result: Any) -> None:
    """One line per split: rows, null targets, missing images, candidates per row, output path."""
    table = Table(title=f"prepared {dataset}", title_justify="left")
    for column in (
        "split",
        "variant",
        "rows",
        "null targets",
        "missing images",
        "candidates/row",
        "attributes",
        "file",
    ):
        table.add_column(column, justify="right" if column not in ("split", "variant", "file") else "left")
    for split, summary in result.summaries.items():
        table.add_row(
            split,
            summary.variant,
            f"{summary.rows:,}",
            f"{summary.null_targets:,}",
            f"{summary.missing_images:,}",
            f"{summary.candidates_per_row:.1f}",
            f"{summary.attributes:,}",
            str(result.paths[split]),
        )
    console.print(table)
