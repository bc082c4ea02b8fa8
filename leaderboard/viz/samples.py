"""The samples frame: the data rows joined with the scorer's per-sample table.

    samples = load_samples("runs/llm-rg.jsonl", "prepared/talk2car/val.parquet", rule="paper")
    samples.frame        # one row per scored sample (see SAMPLE_COLUMNS), with an error_kind per miss
    samples.report       # the scorer's report.to_dict() (rule, accuracy, provenance, ...)

Every figure, selection and gallery works on this frame. The IoU, the hit and the tags are the
scorer's (``evaluators.score_predictions(...).per_sample``); nothing here re-scores a prediction.
:func:`join_samples` builds the frame from tables already in memory (used by the tests and by
callers that scored themselves).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

# Columns of the samples frame: from the data, from the scorer, from the predictions file.
DATA_COLUMNS = (
    "sample_id",
    "dataset",
    "split",
    "expression",
    "frame_id",
    "image_path",
    "image_width",
    "image_height",
    "target_box",
    "target_category",
    "candidates",
)
SCORE_COLUMNS = ("iou", "hit", "pred_box", "error", "object_id", "tags", "category_group")
EXTRA_COLUMNS = ("reasoning", "raw_output", "fallback", "score")
SAMPLE_COLUMNS = (*DATA_COLUMNS, *SCORE_COLUMNS, *EXTRA_COLUMNS, "error_kind")


@dataclass
class SampleSet:
    """A joined samples frame and where it came from."""

    frame: pd.DataFrame
    rule: str
    name: str = ""
    report: dict[str, Any] = field(default_factory=dict)
    predictions_path: Path | None = None
    data_path: Path | None = None
    warnings: list[str] = field(default_factory=list)


def _tag_list(value: Any) -> list[str]:
    if value is None or isinstance(value, float):
        return []
    if isinstance(value, str):
        return [value] if value else []
    return [str(v) for v in value if v is not None and str(v)]


def join_samples(
    data: pd.DataFrame,
    per_sample: pd.DataFrame,
    rule: str,
    extras: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Join the data rows, the scorer's per-sample table and optional prediction extras on ``sample_id``.

    The scored samples (``per_sample``) define the rows, in their order; ``extras`` adds the
    predictions' ``reasoning``, ``raw_output``, ``fallback`` and ``score`` when the per-sample
    table lacks them. Adds ``error_kind`` (see :mod:`leaderboard.viz.kinds`).
    """
    import pandas as pd

    from leaderboard.viz.kinds import classify_errors

    for name, table, needed in (
        ("per-sample table", per_sample, ("sample_id", "iou", "hit", "pred_box")),
        ("data", data, ("sample_id", "expression", "image_path", "image_width", "image_height", "target_box")),
    ):
        missing = [c for c in needed if c not in table.columns]
        if missing:
            raise InputError(None, f"the {name} lacks columns {missing}")
    left = per_sample[[c for c in per_sample.columns if c in SCORE_COLUMNS or c in EXTRA_COLUMNS or c == "sample_id"]]
    right = data[[c for c in DATA_COLUMNS if c in data.columns]]
    frame = left.merge(right, on="sample_id", how="left", validate="one_to_one", indicator=True)
    unknown = frame.loc[frame["_merge"] == "left_only", "sample_id"].tolist()
    if unknown:
        raise InputError(None, f"{len(unknown)} scored samples are not in the data (e.g. {', '.join(unknown[:3])})")
    frame = frame.drop(columns="_merge")
    if extras is not None and "sample_id" in extras.columns:
        wanted = [c for c in EXTRA_COLUMNS if c in extras.columns and c not in frame.columns]
        if wanted:
            frame = frame.merge(extras[["sample_id", *wanted]], on="sample_id", how="left", validate="one_to_one")
    for column in SAMPLE_COLUMNS:
        if column not in frame.columns and column != "error_kind":
            frame[column] = None
    frame["tags"] = [_tag_list(v) for v in frame["tags"]]
    frame["hit"] = frame["hit"].astype(bool)
    frame["iou"] = pd.to_numeric(frame["iou"], errors="coerce").astype(float)
    frame["error_kind"] = classify_errors(frame, rule)
    return frame.reset_index(drop=True)


def load_samples(
    predictions: str | Path,
    data: str | Path,
    rule: str = "paper",
    tags_column: str | None = None,
    name: str | None = None,
    n_boot: int = 200,
    seed: int = 0,
) -> SampleSet:
    """Score ``predictions`` on ``data`` with the scorer and join its per-sample table with the data rows."""
    from evaluators import score_predictions
    from llmrg_data.schema import read_table

    predictions = Path(predictions)
    data = Path(data)
    report = score_predictions(predictions, data, rule=rule, n_boot=n_boot, seed=seed, tags_column=tags_column)
    summary = report.to_dict()
    table, _ = read_table(data, validate=False)
    columns = [c for c in DATA_COLUMNS if c in table.column_names]
    data_frame = table.select(columns).to_pandas()
    per_sample = report.per_sample
    extras = None
    if any(c not in per_sample.columns for c in EXTRA_COLUMNS):
        extras = _prediction_extras(predictions)
    frame = join_samples(data_frame, per_sample, str(summary.get("rule", rule)), extras)
    return SampleSet(
        frame=frame,
        rule=str(summary.get("rule", rule)),
        name=name or predictions.stem,
        report=summary,
        predictions_path=predictions,
        data_path=data,
        warnings=[w for w in report.warnings if w not in report.interval_warnings],  # (figures show no intervals)
    )


def _prediction_extras(predictions: Path) -> pd.DataFrame | None:
    """The predictions' optional fields (reasoning, raw output, ...) through the scorer's reader."""
    import pandas as pd

    from evaluators import load_predictions

    loaded = load_predictions(predictions)
    fields = getattr(loaded, "fields", {}) or {}
    wanted = {name: fields[name].to_pylist() for name in EXTRA_COLUMNS if name in fields}
    if not wanted:
        return None
    return pd.DataFrame({"sample_id": loaded.sample_ids.to_pylist(), **wanted})
