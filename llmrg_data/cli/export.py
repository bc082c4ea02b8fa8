"""``llmrg-data export ...``: prepared splits and results -> the formats other tools read."""

from __future__ import annotations

from pathlib import Path

import typer

export_app = typer.Typer(help="Export prepared data and results to other tools' formats.", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    """Add the ``export`` group to the main app."""
    app.add_typer(export_app, name="export")


@export_app.command("coco")
def export_coco_command(
    data: Path = typer.Argument(..., help="A prepared split (DATA.parquet)."),
    out: Path = typer.Option(..., "--out", help="COCO/RefCOCO-style JSON file to write."),
    keep_unlabelled: bool = typer.Option(
        False, "--keep-unlabelled", help="Keep expressions without a target box as refs with ann_id null."
    ),
) -> None:
    """Write a split as COCO/RefCOCO JSON: images, annotations (xywh), categories, refs with sentences."""
    from llmrg_data.cli.common import console, warn
    from llmrg_data.export.coco import export_coco

    stats = export_coco(data, out, keep_unlabelled=keep_unlabelled)
    if stats.skipped_unlabelled:
        warn(f"{stats.skipped_unlabelled:,} expressions without a target box skipped (--keep-unlabelled keeps them)")
    console().print(
        f"wrote {out}: {stats.images:,} images, {stats.annotations:,} annotations, "
        f"{stats.categories:,} categories, {stats.refs:,} refs"
    )
