"""``llmrg-data prepare ...``: dataset files -> the shared Parquet schema."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, cast

import typer

from llmrg_data.cli.common import examples

prepare_app = typer.Typer(
    help="Normalise a dataset into the shared Parquet schema.",
    no_args_is_help=True,
    epilog=examples(
        "llmrg-data prepare talk2car --root Talk2Car --out prepared",
        "llmrg-data prepare robot --root captures/lab-01 --out prepared",
    ),
)


def register(app: typer.Typer) -> None:
    """Add the ``prepare`` group to the main app."""
    app.add_typer(prepare_app, name="prepare", rich_help_panel="Data")


@prepare_app.command(
    "talk2car",
    epilog=examples(
        "llmrg-data prepare talk2car --root Talk2Car --out prepared --split val --split test",
        "llmrg-data prepare talk2car --root Talk2Car --out prepared --proposals "
        "Talk2Car/talk2car_w_rpn_no_duplicates.json --expr Talk2Car-Expr",
    ),
)
def prepare_talk2car_command(
    root: Path = typer.Option(
        ...,
        "--root",
        help="Talk2Car root: holds commands/ (or data/commands/, or the {split}_commands.json files themselves), optionally images/.",
    ),
    out: Path = typer.Option(..., "--out", help="Output folder; files go to OUT/talk2car/{split}.parquet."),
    split: Optional[list[str]] = typer.Option(
        None, "--split", help="Split to prepare (repeatable). Default: all present."
    ),
    proposals: Optional[Path] = typer.Option(
        None, "--proposals", help="C4AV CenterNet proposals file talk2car_w_rpn_no_duplicates.json -> candidates."
    ),
    expr: Optional[Path] = typer.Option(
        None, "--expr", help="Folder with Talk2Car-Expr talk2car_expr_{split}.json -> target_attributes."
    ),
) -> None:
    """Prepare Talk2Car commands (every released variant) into the shared schema."""
    from llmrg_data.cli.common import console, progress_by_name, warn
    from llmrg_data.cli.summary import print_prepare_summary
    from llmrg_data.loaders.talk2car import prepare_talk2car

    with progress_by_name("talk2car ") as on_progress:
        result = prepare_talk2car(root, out, splits=split, proposals=proposals, expr_dir=expr, on_progress=on_progress)
    for summary in result.summaries.values():
        if summary.missing_images and summary.images_found:
            examples = ", ".join(summary.missing_image_examples)
            warn(f"{summary.split}: {summary.missing_images} images missing (e.g. {examples}); recorded as 1600x900")
    print_prepare_summary(console(), "talk2car", result)


@prepare_app.command(
    "nuscenes",
    epilog=examples(
        "llmrg-data prepare nuscenes --root /data/nuscenes --version v1.0-trainval --commands Talk2Car/data/commands "
        "--out prepared",
        "llmrg-data prepare nuscenes --root /data/nuscenes --version v1.0-mini --commands Talk2Car --out prepared "
        "--lidar",
    ),
)
def prepare_nuscenes_command(
    root: Path = typer.Option(..., "--root", help="nuScenes dataroot: holds VERSION/*.json, samples/, sweeps/, maps/."),
    version: str = typer.Option("v1.0-trainval", "--version", help="nuScenes tables version (folder under ROOT)."),
    commands: Path = typer.Option(
        ..., "--commands", help="Folder with Talk2Car {split}_commands.json (or a Talk2Car root with commands/)."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder; files go to OUT/talk2car-nuscenes/{split}.parquet."),
    split: Optional[list[str]] = typer.Option(
        None, "--split", help="Split to prepare (repeatable). Default: all present."
    ),
    lidar: bool = typer.Option(
        False, "--lidar", help="Add each candidate box's LiDAR centroid (median) and point count."
    ),
    proposals: Optional[Path] = typer.Option(
        None, "--proposals", help="C4AV CenterNet proposals file: candidates are these instead of the GT objects."
    ),
) -> None:
    """Prepare Talk2Car on the full nuScenes: GT candidates with 3D boxes, optional LiDAR cues."""
    from llmrg_data.cli.common import console, progress_by_name, warn
    from llmrg_data.cli.summary import print_prepare_summary
    from llmrg_data.loaders.nuscenes import AGREEMENT_IOU, NuScenesSplitSummary, prepare_nuscenes

    with progress_by_name("nuscenes ") as on_progress:
        result = prepare_nuscenes(
            root,
            out,
            commands,
            version=version,
            splits=split,
            lidar=lidar,
            proposals=proposals,
            on_progress=on_progress,
        )
    summaries = cast("dict[str, NuScenesSplitSummary]", result.summaries)  # (prepare_nuscenes makes these)
    for summary in summaries.values():
        if summary.missing_images:
            examples = ", ".join(summary.missing_image_examples)
            warn(f"{summary.split}: {summary.missing_images} camera images missing under {root} (e.g. {examples})")
        if summary.disagreements:
            examples = ", ".join(summary.disagreement_examples)
            warn(
                f"{summary.split}: {summary.disagreements} referred objects project to a box with IoU < "
                f"{AGREEMENT_IOU} against the command's 2d_box (e.g. {examples})"
            )
        if summary.target_not_visible:
            warn(f"{summary.split}: {summary.target_not_visible} referred objects have no 2D projection in the image")
        if lidar and summary.candidates:
            console().print(
                f"{summary.split}: {summary.lidar_points / summary.candidates:.1f} LiDAR points per candidate box, "
                f"{summary.boxes_without_points:,} boxes without points"
            )
    print_prepare_summary(console(), "talk2car-nuscenes", result)


@prepare_app.command("robot", epilog=examples("llmrg-data prepare robot --root captures/lab-01 --out prepared"))
def prepare_robot_command(
    root: Path = typer.Option(
        ..., "--root", help="Capture folder: annotations.json (COCO), expressions.jsonl, images/, optional depth/."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder; files go to OUT/robot/{split}.parquet."),
) -> None:
    """Prepare a robot capture folder (COCO boxes + JSONL expressions, optional depth) into the shared schema."""
    from llmrg_data.cli.common import console, progress_by_name
    from llmrg_data.cli.summary import print_prepare_summary
    from llmrg_data.loaders.robot import RobotSplitSummary, prepare_robot

    with progress_by_name("robot ") as on_progress:
        result = prepare_robot(root, out, on_progress=on_progress)
    for summary in cast("dict[str, RobotSplitSummary]", result.summaries).values():  # (prepare_robot makes these)
        if summary.with_depth or summary.without_depth_reading:
            console().print(
                f"{summary.split}: {summary.with_depth:,} candidates with a 3D centre from depth, "
                f"{summary.without_depth_reading:,} without a depth reading in their box"
            )
    print_prepare_summary(console(), "robot", result)
