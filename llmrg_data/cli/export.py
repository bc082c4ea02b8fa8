"""``llmrg-data export ...``: prepared splits and results -> the formats other tools read."""

from __future__ import annotations

from pathlib import Path

import typer

from llmrg_data.cli.common import PlainUsageCommand, examples

export_app = typer.Typer(
    help="Export prepared data and results to other tools' formats.",
    no_args_is_help=True,
    epilog=examples(
        "llmrg-data export coco prepared/talk2car/val.parquet --out val.coco.json",
        "llmrg-data export model-index --board board/ --out model-index/",
    ),
)


def register(app: typer.Typer) -> None:
    """Add the ``export`` group to the main app."""
    app.add_typer(export_app, name="export", rich_help_panel="Publishing")


@export_app.command(
    "coco",
    cls=PlainUsageCommand,
    epilog=examples(
        "llmrg-data export coco prepared/talk2car/val.parquet --out val.coco.json",
        "llmrg-data export coco prepared/robot/test.parquet --out robot-test.coco.json --keep-unlabelled",
    ),
)
def export_coco_command(
    data: Path = typer.Argument(..., metavar="DATA", help="A prepared split (DATA.parquet)."),
    out: Path = typer.Option(..., "--out", help="COCO/RefCOCO-style JSON file to write."),
    keep_unlabelled: bool = typer.Option(
        False, "--keep-unlabelled", help="Keep expressions without a target box as refs with ann_id null."
    ),
) -> None:
    """Write a split as COCO/RefCOCO JSON: images, annotations (xywh), categories, refs with sentences."""
    from llmrg_data.cli.common import console, warn
    from llmrg_data.export.coco import export_coco
    from llmrg_data.fileio import check_outputs_apart

    check_outputs_apart({"--out": out}, [("data file", data)])
    stats = export_coco(data, out, keep_unlabelled=keep_unlabelled)
    if stats.skipped_unlabelled:
        warn(f"{stats.skipped_unlabelled:,} expressions without a target box skipped (--keep-unlabelled keeps them)")
    console().print(
        f"wrote {out}: {stats.images:,} images, {stats.annotations:,} annotations, "
        f"{stats.categories:,} categories, {stats.refs:,} refs",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )


@export_app.command(
    "model-index",
    epilog=examples(
        "llmrg-data export model-index --board board/ --out model-index/",
        "llmrg-data export model-index --board /tmp/talk2car-site/board --out model-index/ --metric acc@0.5",
    ),
)
def export_model_index_command(
    board: Path = typer.Option(..., "--board", help="The board folder (board.json, entries/, comparisons/)."),
    out: Path = typer.Option(..., "--out", help="Folder for model-index/<entry>.yaml and papers-with-code.json."),
    metric: list[str] | None = typer.Option(
        None, "--metric", help="Metric to export (repeatable): acc@0.5, acc@0.25, acc@0.75, acc@[0.5:0.95], mean_iou."
    ),
    dataset_id: list[str] | None = typer.Option(
        None, "--dataset-id", help="Hugging Face dataset id of a board dataset, DATASET=ORG/NAME (repeatable)."
    ),
    task_type: str = typer.Option("referring-expression-comprehension", "--task-type", help="model-index task type."),
    task_name: str = typer.Option("Referring Expression Comprehension", "--task-name", help="Task name."),
    source_url: str | None = typer.Option(None, "--source-url", help="URL of the published leaderboard page."),
) -> None:
    """Write the board's re-scored results as Hugging Face model-index YAML and Papers-with-Code-style JSON rows."""
    from leaderboard.model_index import METRICS, export_model_index
    from llmrg_data.cli.common import console, warn
    from llmrg_data.errors import InputError

    ids: dict[str, str] = {}
    for value in dataset_id or []:
        dataset, sep, repo = value.partition("=")
        if not sep or not dataset.strip() or not repo.strip():
            raise InputError(None, f"--dataset-id {value!r} must be DATASET=ORG/NAME (e.g. talk2car=me/talk2car)")
        ids[dataset.strip()] = repo.strip()
    result = export_model_index(
        board,
        out,
        metrics=metric or list(METRICS),
        dataset_ids=ids,
        task_type=task_type,
        task_name=task_name,
        source_url=source_url,
    )
    if result.skipped_reported:
        shown = ", ".join(result.skipped_reported[:3])
        warn(f"{len(result.skipped_reported)} reported entries skipped (published numbers, not re-scored): {shown}")
    console().print(
        f"wrote {result.entries} model-index block(s) and {result.rows} Papers-with-Code row(s):",
        highlight=False,
        markup=False,
    )
    for path in result.files:
        console().print(f"  {path}", highlight=False, markup=False, soft_wrap=True)
