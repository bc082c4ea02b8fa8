"""``llmrg-data figures`` and ``llmrg-data gallery``: qualitative figures and the error gallery.

llmrg-data figures runs/llm-rg.jsonl --data val.parquet --images Talk2Car-Slim --out figs --select worst --n 8
llmrg-data figures runs/llm-rg.jsonl --data val.parquet --images Talk2Car-Slim --out figs --select ids --ids ID1,ID2
llmrg-data figures A.jsonl --compare B.jsonl --data val.parquet --images nuscenes/ --out figs --select a-right
llmrg-data gallery runs/llm-rg.jsonl --data val.parquet --images Talk2Car-Slim --out gallery/
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

SELECT_HELP = (
    "Which samples: random (seeded), worst or best (by IoU), ids (--ids), by-type or by-category "
    "(--n per expression type / category, --group to pick groups), a-right or b-right (with --compare)."
)
DATA = typer.Option(..., "--data", help="The prepared split the predictions are for (.parquet).")
IMAGES = typer.Option(..., "--images", help="Images: the Talk2Car-Slim root or its images/, or a nuScenes root.")
RULE = typer.Option("paper", "--rule", help="Hit rule: paper (IoU >= 0.5) or official (Talk2Car's IoU > 0.5).")


def register(app: typer.Typer) -> None:
    """Add the ``figures`` and ``gallery`` commands to the main app."""
    from llmrg_data.cli.common import PlainUsageCommand, examples

    app.command(
        "figures",
        cls=PlainUsageCommand,
        rich_help_panel="Publishing",
        epilog=examples(
            "llmrg-data figures runs/cm-val.jsonl --data prepared/talk2car/val.parquet --images Talk2Car/images "
            "--out figures/ --select worst --n 8",
            "llmrg-data figures runs/llm-rg-val.jsonl --data prepared/talk2car/val.parquet --images Talk2Car/images "
            "--out figures/ --compare runs/cm-val.jsonl --select a-right",
        ),
    )(figures_command)
    app.command(
        "gallery",
        cls=PlainUsageCommand,
        rich_help_panel="Publishing",
        epilog=examples(
            "llmrg-data gallery runs/cm-val.jsonl --data prepared/talk2car/val.parquet --images Talk2Car/images "
            "--out gallery/",
            "llmrg-data gallery runs/cm-val.jsonl --data prepared/talk2car/val.parquet --images Talk2Car/images "
            "--out gallery/ --embed",
        ),
    )(gallery_command)


def _split_ids(values: Optional[list[str]]) -> list[str]:
    return [part.strip() for value in values or [] for part in value.split(",") if part.strip()]


def figures_command(
    predictions: Path = typer.Argument(
        ..., metavar="PREDICTIONS", help="Predictions file (JSON Lines, Talk2Car JSON dict, CSV or Parquet)."
    ),
    data: Path = DATA,
    images: Path = IMAGES,
    out: Path = typer.Option(..., "--out", help="Output folder for NAME.png, NAME.pdf and NAME.json."),
    select: str = typer.Option("random", "--select", help=SELECT_HELP),
    n: Optional[int] = typer.Option(
        None, "--n", help="Samples to show (per group for by-type/by-category). Default: rows x cols, or 2 per group."
    ),
    ids: Optional[list[str]] = typer.Option(
        None, "--ids", help="Sample ids for --select ids (comma-separated, repeatable)."
    ),
    group: Optional[list[str]] = typer.Option(None, "--group", help="Only these groups for by-type/by-category."),
    only: str = typer.Option("all", "--only", help="Filter first: all, hits or misses."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the random choices."),
    compare: Optional[Path] = typer.Option(
        None, "--compare", help="Second predictions file (B): its box is drawn dashed blue; needed by a-right/b-right."
    ),
    name_a: Optional[str] = typer.Option(None, "--name-a", help="Name of the first method (default: file stem)."),
    name_b: Optional[str] = typer.Option(None, "--name-b", help="Name of the second method (default: file stem)."),
    rows: Optional[int] = typer.Option(None, "--rows", min=1, help="Rows per page (default: as many as needed)."),
    cols: int = typer.Option(4, "--cols", min=1, help="Columns of the grid."),
    dpi: int = typer.Option(300, "--dpi", help="Resolution of the PNG and of the images in the PDF."),
    fmt: Optional[list[str]] = typer.Option(
        None, "--format", help="png, pdf or svg (repeatable; default png and pdf)."
    ),
    panel_width: float = typer.Option(1.7, "--panel-width", help="Width of one panel in inches."),
    font_size: float = typer.Option(7.0, "--font-size", help="Caption font size in points."),
    candidates: bool = typer.Option(False, "--candidates", help="Draw the candidate boxes with their ids."),
    max_candidates: int = typer.Option(12, "--max-candidates", help="Most candidates drawn per panel."),
    reasoning: bool = typer.Option(False, "--reasoning", help="Show the chosen id and the method's reasoning."),
    letters: bool = typer.Option(False, "--letters", help="Label the panels (a), (b), ..."),
    show_id: bool = typer.Option(False, "--show-id", help="Print each sample id under its panel."),
    crop: Optional[float] = typer.Option(
        None, "--crop", help="Zoom on the boxes: their union grown by this fraction (e.g. 1.5). Default: whole frame."
    ),
    rule: str = RULE,
    name: str = typer.Option("figure", "--name", help="File name stem of the outputs."),
    tags_column: Optional[str] = typer.Option(None, "--tags-column", help="Data column with expression-type tags."),
) -> None:
    """Draw chosen samples (ground truth red, prediction green, the expression as caption) as N x M grids."""
    from leaderboard.viz.drawing import PanelStyle
    from leaderboard.viz.figures import render_grid
    from leaderboard.viz.images import check_images_root
    from leaderboard.viz.samples import load_samples
    from leaderboard.viz.selection import SELECT_MODES, select_samples
    from llmrg_data.cli.common import console, warn
    from llmrg_data.errors import InputError
    from llmrg_data.fileio import sha256_file

    if select not in SELECT_MODES:
        raise InputError(None, f"--select {select!r} must be one of {', '.join(SELECT_MODES)}")
    if select in ("a-right", "b-right") and compare is None:
        raise InputError(None, f"--select {select} needs --compare B (a second predictions file)")
    check_images_root(images)
    id_list = _split_ids(ids)
    if select == "ids" and not id_list:
        raise InputError(None, "--select ids needs --ids ID[,ID...]")
    if n is None:
        n = 2 if select in ("by-type", "by-category") else (rows or 2) * cols
    samples = load_samples(predictions, data, rule=rule, tags_column=tags_column, name=name_a)
    for line in samples.warnings:
        warn(line)
    other = None
    if compare is not None:
        other_set = load_samples(compare, data, rule=rule, tags_column=tags_column, name=name_b)
        other = other_set.frame
    chosen = select_samples(samples.frame, select, n=n, seed=seed, ids=id_list, groups=group, other=other, only=only)
    if chosen.empty:
        raise InputError(None, f"--select {select} (--only {only}) chose no sample")
    style = PanelStyle(
        font_size=font_size,
        candidates=candidates,
        max_candidates=max_candidates,
        reasoning=reasoning,
        letters=letters,
        show_id=show_id,
        crop_margin=crop,
        name_a=name_a or predictions.stem,
        name_b=name_b or (compare.stem if compare is not None else "B"),
    )
    if other is not None and "pred_box_b" not in chosen.columns:
        extra = other[["sample_id", "iou", "hit", "pred_box"]].rename(
            columns={"iou": "iou_b", "hit": "hit_b", "pred_box": "pred_box_b"}
        )
        chosen = chosen.merge(extra, on="sample_id", how="left")
    provenance = {
        "predictions": {"file": str(predictions), "sha256": sha256_file(predictions)},
        "data": {"file": str(data), "sha256": sha256_file(data)},
        "rule": samples.rule,
        "selection": {"mode": select, "n": n, "seed": seed, "only": only, "ids": id_list, "groups": group or []},
    }
    if compare is not None:
        provenance["compare"] = {"file": str(compare), "sha256": sha256_file(compare)}
    result = render_grid(
        chosen,
        images,
        out,
        rows=rows,
        cols=cols,
        dpi=dpi,
        formats=fmt or ["png", "pdf"],
        name=name,
        style=style,
        panel_width=panel_width,
        compare=other is not None,
        manifest_extra=provenance,
    )
    if result.missing.count:
        warn(result.missing.line())
    shown = sum(len(page) for page in result.pages)
    console().print(f"{shown} panels on {len(result.pages)} page(s), {dpi} dpi:", highlight=False, markup=False)
    for path in result.files:
        console().print(f"  {path}", highlight=False, markup=False, soft_wrap=True)


def gallery_command(
    predictions: Path = typer.Argument(
        ..., metavar="PREDICTIONS", help="Predictions file (JSON Lines, Talk2Car JSON dict, CSV or Parquet)."
    ),
    data: Path = DATA,
    images: Path = IMAGES,
    out: Path = typer.Option(..., "--out", help="Output folder: index.html, thumbs/, frames/."),
    embed: bool = typer.Option(False, "--embed", help="Inline the thumbnails: one self-contained index.html."),
    max_per_group: int = typer.Option(60, "--max-per-group", help="Most cards per error kind and per expression type."),
    thumb_width: int = typer.Option(320, "--thumb-width", help="Thumbnail width in pixels."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the choice of cards in large groups."),
    rule: str = RULE,
    name: Optional[str] = typer.Option(None, "--name", help="Method name in the title (default: file stem)."),
    home: Optional[str] = typer.Option(None, "--home", help="Relative link shown as 'back' (e.g. ../index.html)."),
    tags_column: Optional[str] = typer.Option(None, "--tags-column", help="Data column with expression-type tags."),
) -> None:
    """Write the error gallery: misses grouped by error kind and by expression type, with counts."""
    from leaderboard.viz.gallery import render_gallery
    from leaderboard.viz.images import check_images_root
    from leaderboard.viz.kinds import ERROR_KINDS
    from leaderboard.viz.samples import load_samples
    from llmrg_data.cli.common import console, warn

    check_images_root(images)
    samples = load_samples(predictions, data, rule=rule, tags_column=tags_column, name=name)
    for line in samples.warnings:
        warn(line)
    result = render_gallery(samples, images, out, embed, max_per_group, thumb_width, seed, home)
    if result.missing.count:
        warn(result.missing.line())
    counts = ", ".join(f"{ERROR_KINDS[k].lower()}: {v}" for k, v in result.counts.items())
    console().print(f"misses by kind: {counts}", highlight=False, markup=False)
    console().print(f"wrote {result.index}", highlight=False, markup=False, soft_wrap=True)
