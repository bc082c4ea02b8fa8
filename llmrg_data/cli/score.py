"""``llmrg-data score`` and ``llmrg-data compare``: thin wrappers over :mod:`evaluators`."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer


def register(app: typer.Typer) -> None:
    """Add the ``score`` and ``compare`` commands to the main app."""
    from llmrg_data.cli.common import PlainUsageCommand, examples

    app.command(
        "score",
        cls=PlainUsageCommand,
        rich_help_panel="Scoring",
        epilog=examples(
            "llmrg-data score runs/cm-val.jsonl --data prepared/talk2car/val.parquet",
            "llmrg-data score predictions.json --data prepared --split test --official --json test.json",
        ),
    )(score_command)
    app.command(
        "compare",
        cls=PlainUsageCommand,
        rich_help_panel="Scoring",
        epilog=examples(
            "llmrg-data compare runs/llm-rg-val.jsonl runs/cm-val.jsonl --data prepared/talk2car/val.parquet",
            "llmrg-data compare a.jsonl b.jsonl c.jsonl --data prepared --split val --label A --label B --label C",
        ),
    )(compare_command)


_DATA_HELP = "Prepared split: a .parquet file, or a prepare output folder with --split."


_TAXONOMY_HELP = (
    "Expression-type vocabulary: driving-v2, tabletop-v1, or driving-v1 (= taxonomy 1.0, for published breakdowns). "
    "Default: by the data's dataset (robot: tabletop-v1, else driving-v2)."
)


# The library's messages name its Python arguments; this command's users type these flags.
FLAGS = {
    "split=": "--split",
    "tags_column=": "--tags-column",
    "taxonomy=": "--taxonomy",
    "missing_as_wrong=True": "--missing-as-wrong",
    "data_path=": "--data ",
    'box_format="xyxy"': "--box-format xyxy",
}


def score_command(
    predictions: Path = typer.Argument(
        ..., metavar="PREDICTIONS", help="Predictions: .jsonl, .json (Talk2Car dict), .csv or .parquet."
    ),
    data: Path = typer.Option(..., "--data", help=_DATA_HELP),
    split: Optional[str] = typer.Option(None, "--split", help="Split to score when --data is a folder."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Dataset folder when --data holds several."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the full result as JSON here."),
    per_sample_out: Optional[Path] = typer.Option(
        None, "--per-sample", help="Write per-sample rows (iou, hit, tags, buckets) as Parquet here."
    ),
    official: bool = typer.Option(False, "--official", help="Talk2Car eval.py exactly: IoU > t, AP50..AP95."),
    box_format: str = typer.Option("xywh", "--box-format", help="Box format of the predictions: xywh or xyxy."),
    missing_as_wrong: bool = typer.Option(
        False, "--missing-as-wrong", help="Score data ids without a prediction as misses instead of failing."
    ),
    tags_column: Optional[str] = typer.Option(
        None, "--tags-column", help="Take expression-type tags from this data column instead of the taxonomy."
    ),
    taxonomy: Optional[str] = typer.Option(None, "--taxonomy", help=_TAXONOMY_HELP),
    n_boot: int = typer.Option(1000, "--n-boot", help="Bootstrap resamples for the 95 % intervals (0: none)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Bootstrap seed."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print only the headline line."),
) -> None:
    """Score a predictions file: Acc@0.5 with 95 % CIs and breakdowns by expression type, category, distance, ..."""
    from evaluators.report import score_predictions
    from llmrg_data.api import resolve_split_path
    from llmrg_data.cli.common import as_flags, cli_flags, console, warn
    from llmrg_data.fileio import check_output_path, check_outputs_apart

    check_output_path(json_out, "--json")
    check_output_path(per_sample_out, "--per-sample")
    with cli_flags(FLAGS):
        data_file = resolve_split_path(data, split, dataset)  # (once: scoring is given the file)
    outputs = {"--json": json_out, "--per-sample": per_sample_out}
    check_outputs_apart(outputs, [("predictions file", predictions), ("data file", data_file)])
    with cli_flags(FLAGS):
        report = score_predictions(
            predictions,
            data_file,
            rule="official" if official else "paper",
            box_format=box_format,
            missing_as_wrong=missing_as_wrong,
            n_boot=n_boot,
            seed=seed,
            tags_column=tags_column,
            taxonomy=taxonomy,
        )
    from llmrg_data.cli.render import print_report

    report.write(json_path=json_out, per_sample_path=per_sample_out)
    for message in report.warnings:
        warn(as_flags(message, FLAGS))
    result: dict[str, Any] = report.to_dict()  # (the JSON result, read by its documented keys)
    if quiet:
        console().print(
            f"acc@0.5 {100 * result['acc@0.5']:.2f} % ({result['hits']}/{result['n']}), "
            f"mean IoU {result['mean_iou']:.3f} ({result['rule']})",
            highlight=False,
        )
    else:
        print_report(console(), result)


def compare_command(
    predictions: list[Path] = typer.Argument(..., metavar="PREDICTIONS...", help="Two or more predictions files."),
    data: Path = typer.Option(..., "--data", help=_DATA_HELP),
    split: Optional[str] = typer.Option(None, "--split", help="Split to score when --data is a folder."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Dataset folder when --data holds several."),
    label: Optional[list[str]] = typer.Option(
        None, "--label", help="Name of each file, in order (repeat). Default: the file names."
    ),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the comparison as JSON here."),
    official: bool = typer.Option(False, "--official", help="Hits by Talk2Car eval.py's rule (IoU > 0.5)."),
    box_format: str = typer.Option("xywh", "--box-format", help="Box format of the predictions: xywh or xyxy."),
    missing_as_wrong: bool = typer.Option(False, "--missing-as-wrong", help="Score missing ids as misses."),
    alpha: float = typer.Option(0.05, "--alpha", help="Level for the Holm-corrected McNemar tests."),
    n_boot: int = typer.Option(1000, "--n-boot", help="Bootstrap resamples for the paired 95 % intervals."),
    seed: int = typer.Option(0, "--seed", min=0, help="Bootstrap seed."),
) -> None:
    """Compare predictions files pairwise: paired differences, exact McNemar with Holm, tied groups."""
    from evaluators.compare import compare_predictions
    from llmrg_data.api import resolve_split_path
    from llmrg_data.cli.common import as_flags, cli_flags, console, warn
    from llmrg_data.cli.render import print_comparison
    from llmrg_data.errors import InputError
    from llmrg_data.fileio import check_output_path, check_outputs_apart, write_json_atomic

    check_output_path(json_out, "--json")
    with cli_flags(FLAGS):
        data_file = resolve_split_path(data, split, dataset)  # (once: the comparison is given the file)
    inputs = [("predictions file", path) for path in predictions] + [("data file", data_file)]
    check_outputs_apart({"--json": json_out}, inputs)
    if label:
        if len(label) != len(predictions):
            raise InputError(
                None,
                f"--label was given {len(label)} time{'s' if len(label) != 1 else ''} for {len(predictions)} files",
            )
        named: dict[str, Path] | list[Path] = dict(zip(label, predictions))
        if len(named) != len(label):
            raise InputError(None, "--label names must be distinct")
    else:
        named = list(predictions)
    with cli_flags(FLAGS):
        comparison = compare_predictions(
            named,
            data_file,
            n_boot=n_boot,
            seed=seed,
            rule="official" if official else "paper",
            box_format=box_format,
            missing_as_wrong=missing_as_wrong,
            alpha=alpha,
        )
    if json_out is not None:
        write_json_atomic(json_out, comparison.to_dict())
    for message in comparison.warnings:
        warn(as_flags(message, FLAGS))
    print_comparison(console(), comparison.to_dict())
